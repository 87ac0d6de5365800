//! `run.json`: everything that changes an evaluation's answers, stored with its results so
//! that resuming with other settings is an error rather than a silent mix, and so that
//! shards can be checked to be parts of one evaluation before they are merged.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_core::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::shard::Shard;
use crate::pipeline::open::Pipeline;
use crate::pipeline::scheduler::Scheduler;

pub const RUN_FILE: &str = "run.json";

/// The settings of one run, as `run.json` holds them (keys in name order).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunConfig {
    pub model_fingerprint: String,
    /// As given on the command line (`None` without retrieval).
    pub memory: Option<String>,
    pub memory_generation: Option<u64>,
    pub k: usize,
    pub key: String,
    pub turns: String,
    pub video_budget: String,
    pub max_new_tokens: usize,
    pub context: usize,
    /// The test manifest, canonical.
    pub data: String,
    /// Absent for a run of the whole test set, so that such a `run.json` is the same as
    /// before shards existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

/// The name of the shard field, the one setting in which the parts of one evaluation differ.
const SHARD_FIELD: &str = "shard";

impl RunConfig {
    /// The settings of `scheduler` over `pipeline`, on the manifest `data` (or one shard of it).
    pub fn of(pipeline: &Pipeline, scheduler: &Scheduler, data: &Path, shard: Option<Shard>) -> Self {
        let memory = scheduler.retrieval.as_ref().map(|r| r.memory);
        let o = &pipeline.options;
        RunConfig {
            model_fingerprint: scheduler.model.vision.fingerprint.clone(),
            memory: memory.map(|m| m.dir().display().to_string()),
            memory_generation: memory.map(|m| m.generation()),
            k: scheduler.options.k,
            key: if scheduler.options.k == 0 { "none".into() } else { o.key.to_string() },
            turns: format!("{:?}", scheduler.options.turn_mode),
            video_budget: format!("{:?}", o.budget),
            max_new_tokens: scheduler.options.max_new_tokens,
            context: scheduler.context,
            data: std::fs::canonicalize(data).unwrap_or(data.to_path_buf()).display().to_string(),
            shard,
        }
    }

    fn to_value(&self) -> Value {
        serde_json::to_value(self).expect("plain data serialises")
    }

    /// Creates `out` with these settings in `run.json`, or checks that the `run.json` there
    /// holds exactly these.
    pub fn create_or_check(&self, out: &Path) -> Result<()> {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let config = self.to_value();
        match read_value(out)? {
            Some(stored) => match first_difference(&stored, &config) {
                Some(d) => bail!(
                    "{} holds results of other settings: `{}` is {} there and {} here; use another --out or delete it",
                    out.display(),
                    d.field,
                    d.a,
                    d.b
                ),
                None => Ok(()),
            },
            None => Ok(write_atomic(
                &out.join(RUN_FILE),
                format!("{}\n", serde_json::to_string_pretty(&config)?).as_bytes(),
            )?),
        }
    }
}

/// The `run.json` of an output directory, as stored.
pub struct StoredSettings {
    pub dir: PathBuf,
    /// The JSON as stored (compared field by field).
    pub value: Value,
    pub config: RunConfig,
}

impl StoredSettings {
    /// Reads `dir/run.json`; an error if there is none.
    pub fn read(dir: &Path) -> Result<Self> {
        let value = read_value(dir)?.with_context(|| {
            format!("{} has no {RUN_FILE}: not an output directory of `ragdrive eval`", dir.display())
        })?;
        let config = serde_json::from_value(value.clone())
            .with_context(|| format!("parsing {}", dir.join(RUN_FILE).display()))?;
        Ok(Self { dir: dir.to_path_buf(), value, config })
    }

    /// The settings without the shard: what every part of one evaluation shares, and the
    /// `run.json` of the whole evaluation.
    pub fn without_shard(&self) -> Value {
        let mut value = self.value.clone();
        if let Value::Object(fields) = &mut value {
            fields.remove(SHARD_FIELD);
        }
        value
    }
}

/// `dir/run.json` as JSON, if there is one.
fn read_value(dir: &Path) -> Result<Option<Value>> {
    let path = dir.join(RUN_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Some(serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?))
}

/// A field whose value differs between two settings objects, each value as JSON text
/// (`absent` where one has no such field).
pub struct Difference {
    pub field: String,
    pub a: String,
    pub b: String,
}

/// The first field, in name order, in which `a` and `b` differ (`None` if they are equal).
pub fn first_difference(a: &Value, b: &Value) -> Option<Difference> {
    let empty = serde_json::Map::new();
    let fields = |v: &Value| v.as_object().unwrap_or(&empty).clone();
    let (fa, fb) = (fields(a), fields(b));
    let mut names: Vec<&String> = fa.keys().chain(fb.keys()).collect();
    names.sort();
    names.dedup();
    let text = |v: Option<&Value>| v.map_or("absent".to_string(), Value::to_string);
    let field = names.into_iter().find(|n| fa.get(*n) != fb.get(*n))?;
    Some(Difference { field: field.clone(), a: text(fa.get(field)), b: text(fb.get(field)) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_differing_field_is_named_with_both_values() {
        let a = json!({"k": 2, "max_new_tokens": 4, "turns": "KvCache"});
        assert!(first_difference(&a, &a).is_none());
        let d = first_difference(&a, &json!({"k": 2, "max_new_tokens": 5, "turns": "Recompute"})).unwrap();
        assert_eq!((d.field.as_str(), d.a.as_str(), d.b.as_str()), ("max_new_tokens", "4", "5"));
        let d =
            first_difference(&a, &json!({"k": 2, "max_new_tokens": 4, "turns": "KvCache", "shard": "0/2"})).unwrap();
        assert_eq!((d.field.as_str(), d.a.as_str(), d.b.as_str()), ("shard", "absent", "\"0/2\""));
    }
}

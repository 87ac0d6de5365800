//! `ragdrive eval merge`: the output directories of the shards of one evaluation
//! (`--shard i/n`, [`super::shard`]) combined into the directory one unsharded run would
//! have made: the same `run.json`, a `results.jsonl` holding each clip's line as its shard
//! wrote it, in manifest order, and the scores written from them ([`EvalDir::score`]).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::PreprocessConfig;
use ragdrive_data::manifest::Clip;
use ragdrive_memory::Memory;

use super::results::EvalDir;
use super::settings::{first_difference, RunConfig, StoredSettings};
use super::shard::Shard;
use crate::models::model_dir::ModelDir;
use crate::pipeline::sources::MemorySources;

/// The shard directories of one evaluation, checked to share every setting but the shard.
pub struct ShardDirs {
    dirs: Vec<StoredSettings>,
    /// The settings of the whole evaluation (no shard).
    config: RunConfig,
}

/// Items of an error message (clip ids, ...): the first few, then how many more.
fn listed(items: &[String]) -> String {
    const SHOWN: usize = 10;
    let mut text = items[..items.len().min(SHOWN)].join(", ");
    if items.len() > SHOWN {
        text.push_str(&format!(" and {} more", items.len() - SHOWN));
    }
    text
}

/// Clip ids quoted, for [`listed`].
fn quoted(ids: &[&str]) -> Vec<String> {
    ids.iter().map(|id| format!("{id:?}")).collect()
}

impl ShardDirs {
    /// Reads the `run.json` of every directory and checks that they ran with the same
    /// settings and model (every field but the shard); an error names the first field that
    /// differs and the two directories.
    pub fn read(dirs: &[PathBuf]) -> Result<Self> {
        let dirs = dirs.iter().map(|d| StoredSettings::read(d)).collect::<Result<Vec<_>>>()?;
        let first = dirs.first().context("no shard directories given")?;
        let settings = first.without_shard();
        for other in &dirs[1..] {
            if let Some(d) = first_difference(&settings, &other.without_shard()) {
                bail!(
                    "{} and {} are not shards of one evaluation: `{}` is {} in {} and {} in {}",
                    first.dir.display(),
                    other.dir.display(),
                    d.field,
                    d.a,
                    first.dir.display(),
                    d.b,
                    other.dir.display()
                );
            }
        }
        let config = RunConfig { shard: None, ..first.config.clone() };
        Ok(Self { dirs, config })
    }

    /// The test manifest the shards evaluated (canonical, as `run.json` records it).
    pub fn data(&self) -> PathBuf {
        PathBuf::from(&self.config.data)
    }

    /// Checks that every directory finished each clip of its shard and that together they
    /// hold each of `clips` (the test set, in manifest order) exactly once (errors name the
    /// clips and directories), then writes `out/run.json` and `out/results.jsonl` of the
    /// whole evaluation and returns that directory, ready to score. `out` may be an earlier
    /// merge of these settings, not one of the shard directories.
    pub fn merge<'a>(&self, clips: Vec<&'a Clip>, out: &Path) -> Result<EvalDir<'a>> {
        let same_dir = |a: &Path, b: &Path| match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if let Some(shard) = self.dirs.iter().find(|s| same_dir(&s.dir, out)) {
            bail!("--out {} is one of the shard directories; merge into another", shard.dir.display());
        }
        let mut opened = Vec::new();
        for stored in &self.dirs {
            let shard = stored.config.shard.unwrap_or(Shard::new(0, 1)?);
            let own: Vec<&Clip> = clips.iter().copied().filter(|c| shard.holds(&c.id)).collect();
            let (dir, torn) = EvalDir::open(&stored.dir, own)?;
            let todo: Vec<&str> = dir.todo().iter().map(|c| c.id.as_str()).collect();
            if !todo.is_empty() {
                bail!(
                    "{} (shard {shard}) is not finished: its clips without a result ({} of {}): {}{}; resume it with its `ragdrive eval` command (or, if the shards ran with --limit N, merge with the same --limit)",
                    stored.dir.display(),
                    todo.len(),
                    dir.clips().len(),
                    listed(&quoted(&todo)),
                    torn.map_or(String::new(), |t| format!("; {t}"))
                );
            }
            opened.push((stored, dir));
        }
        let finished: Vec<_> = opened.iter().map(|(stored, dir)| (stored, dir.finished_by_id())).collect();
        let mut lines = Vec::with_capacity(clips.len());
        let (mut missing, mut duplicated) = (Vec::new(), Vec::new());
        for clip in &clips {
            let holders: Vec<_> =
                finished.iter().filter_map(|(stored, by_id)| Some((stored, by_id.get(clip.id.as_str())?))).collect();
            match holders.as_slice() {
                [] => missing.push(clip.id.as_str()),
                [(_, (line, inference))] => lines.push((line.to_string(), (*inference).clone())),
                more => {
                    let dirs: Vec<String> = more.iter().map(|(s, _)| s.dir.display().to_string()).collect();
                    duplicated.push(format!("{:?} (in {})", clip.id, dirs.join(", ")));
                }
            }
        }
        if !duplicated.is_empty() {
            bail!(
                "clips with results in more than one shard directory ({}): {}",
                duplicated.len(),
                listed(&duplicated)
            );
        }
        if !missing.is_empty() {
            bail!(
                "clips of {} in none of the shard directories ({} of {}): {}{}",
                self.config.data,
                missing.len(),
                clips.len(),
                listed(&quoted(&missing)),
                self.missing_shards(&missing)
            );
        }
        self.config.create_or_check(out)?;
        let merged = EvalDir::with_lines(out, clips, lines);
        merged.save()?;
        Ok(merged)
    }

    /// Which shards the `missing` clips belong to, when every directory is a shard of the
    /// same count (else nothing).
    fn missing_shards(&self, missing: &[&str]) -> String {
        let counts: Vec<Option<usize>> = self.dirs.iter().map(|s| s.config.shard.map(|s| s.count())).collect();
        let Some(Some(count)) = counts.first().copied().filter(|_| counts.iter().all(|c| *c == counts[0])) else {
            return String::new();
        };
        let mut shards: Vec<usize> = missing.iter().map(|id| Shard::of(id, count).index()).collect();
        shards.sort();
        shards.dedup();
        let names: Vec<String> = shards.iter().map(|i| format!("{i}/{count}")).collect();
        format!(
            "; they belong to shard {}, whose directory was not given (or ran with a smaller --limit)",
            names.join(", ")
        )
    }

    /// What a report of the merged results reads frames with: the model's preprocessing and,
    /// where the run retrieved examples, the memory (whose stored frames show them), checked
    /// to be the model (fingerprint) and memory (generation) the shards ran with. `memory`
    /// defaults to the run's (`run.json`), the model to `sources` or that memory's.
    pub fn report_sources(
        &self,
        memory: Option<&Path>,
        sources: &MemorySources,
    ) -> Result<(PreprocessConfig, Option<Memory>)> {
        let config = &self.config;
        let memory_dir = memory.map(Path::to_path_buf).or(config.memory.as_ref().map(PathBuf::from));
        let (model_dir, video_tower) = match (&memory_dir, &sources.model) {
            (Some(dir), _) => sources.model_dirs(dir)?,
            (None, Some(dir)) => (dir.clone(), sources.video_tower.clone()),
            (None, None) => {
                bail!("the report shows the clips' frames as the model prepares them: give --model DIR (the run had no memory)")
            }
        };
        let model = ModelDir::open(&model_dir, video_tower.as_deref())
            .with_context(|| format!("opening model {}", model_dir.display()))?;
        let fingerprint = model.fingerprint()?;
        if fingerprint != config.model_fingerprint {
            bail!(
                "model {} has fingerprint {fingerprint}, but the shards ran the model {}; give the model they ran with --model",
                model_dir.display(),
                config.model_fingerprint
            );
        }
        let preprocess = model.vision()?.preprocess();
        let memory = match (memory_dir, config.memory_generation) {
            (Some(dir), Some(generation)) => {
                let memory = Memory::open(&dir)?;
                if memory.generation() != generation {
                    bail!(
                        "memory {} is at generation {}, but the shards ran on generation {generation}",
                        dir.display(),
                        memory.generation()
                    );
                }
                Some(memory)
            }
            _ => None,
        };
        Ok((preprocess, memory))
    }
}

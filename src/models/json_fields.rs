//! Typed access to fields of a JSON config object, with errors that name the file and the
//! field path (e.g. `model/config.json: vision_config.hidden_act`).

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use serde_json::{Map, Value};

/// Reads and parses a JSON file that must hold an object.
pub fn read_object(path: &Path) -> Result<Map<String, Value>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))? {
        Value::Object(map) => Ok(map),
        _ => bail!("{}: expected a JSON object", path.display()),
    }
}

/// One JSON object and where it came from (`file: outer.inner`), for error messages.
pub struct Fields<'a> {
    obj: &'a Map<String, Value>,
    place: String,
}

impl<'a> Fields<'a> {
    pub fn new(obj: &'a Map<String, Value>, file: &Path) -> Self {
        Self { obj, place: format!("{}: ", file.display()) }
    }

    /// The name under which `field` is reported: `file: outer.field`.
    pub fn name(&self, field: &str) -> String {
        format!("{}{field}", self.place)
    }

    /// A nested object, or `None` when the field is absent.
    pub fn object(&self, field: &str) -> Result<Option<Fields<'a>>> {
        match self.obj.get(field) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Object(obj)) => Ok(Some(Fields { obj, place: format!("{}.", self.name(field)) })),
            Some(other) => bail!("{}: expected an object, found {other}", self.name(field)),
        }
    }

    pub fn has(&self, field: &str) -> bool {
        !matches!(self.obj.get(field), None | Some(Value::Null))
    }

    fn get(&self, field: &str) -> Option<&'a Value> {
        self.obj.get(field).filter(|v| !v.is_null())
    }

    pub fn opt_str(&self, field: &str) -> Result<Option<&'a str>> {
        self.get(field)
            .map(|v| v.as_str().ok_or_else(|| anyhow!("{}: expected a string, found {v}", self.name(field))))
            .transpose()
    }

    pub fn opt_i64(&self, field: &str) -> Result<Option<i64>> {
        self.get(field)
            .map(|v| v.as_i64().ok_or_else(|| anyhow!("{}: expected an integer, found {v}", self.name(field))))
            .transpose()
    }

    pub fn opt_f64(&self, field: &str) -> Result<Option<f64>> {
        self.get(field)
            .map(|v| v.as_f64().ok_or_else(|| anyhow!("{}: expected a number, found {v}", self.name(field))))
            .transpose()
    }

    pub fn opt_bool(&self, field: &str) -> Result<Option<bool>> {
        self.get(field)
            .map(|v| v.as_bool().ok_or_else(|| anyhow!("{}: expected true or false, found {v}", self.name(field))))
            .transpose()
    }

    /// A positive integer; `default` when absent (`None`: the field is required).
    pub fn positive(&self, field: &str, default: Option<usize>) -> Result<usize> {
        match self.opt_i64(field)? {
            Some(v) if v > 0 => Ok(v as usize),
            Some(v) => bail!("{}: must be positive, found {v}", self.name(field)),
            None => default.ok_or_else(|| anyhow!("{}: required field is missing", self.name(field))),
        }
    }
}

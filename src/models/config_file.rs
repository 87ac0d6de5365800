//! Reading JSON config files into serde structs, with errors that name the file and the
//! field (`model/config.json: text_config.hidden_act: ...`), both for a value of the wrong
//! type (serde, with the field's path) and for an unsupported setting (the structs'
//! validation, through [`Place::field`]). A file may start with a UTF-8 byte order mark
//! (editors on Windows write one); every config value read here must be a JSON object.

use std::fmt::Display;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use serde::de::DeserializeOwned;
use serde_json::Value;

/// An object in a config file: the file and the object's path inside it (empty for the
/// top level), for error messages.
#[derive(Clone, Debug)]
pub struct Place {
    file: PathBuf,
    path: String,
}

impl Place {
    /// The top level of `file`.
    pub fn file(file: &Path) -> Self {
        Self { file: file.to_path_buf(), path: String::new() }
    }

    /// The object `key` inside this one.
    pub fn object(&self, key: &str) -> Self {
        Self { file: self.file.clone(), path: self.join(key) }
    }

    /// How `field` of this object is named in errors: `file: outer.field`.
    pub fn field(&self, field: impl Display) -> String {
        format!("{}: {}", self.file.display(), self.join(field))
    }

    /// The positive size `value` of `field` of this object: `default` when absent (`None`:
    /// the field is required).
    pub fn positive(&self, field: &str, value: Option<usize>, default: Option<usize>) -> Result<usize> {
        match value.or(default) {
            Some(0) => bail!("{}: must be positive, found 0", self.field(field)),
            Some(v) => Ok(v),
            None => bail!("{}: required field is missing", self.field(field)),
        }
    }

    /// The finite, positive number `value` of `field` of this object, `default` when absent,
    /// that must stay finite and positive in f32 (where the engine uses it).
    pub fn positive_f32(&self, field: &str, value: Option<f64>, default: f64) -> Result<f64> {
        let v = value.unwrap_or(default);
        let single = v as f32;
        if !(v.is_finite() && v > 0.0 && single.is_finite() && single > 0.0) {
            bail!("{}: must be a finite positive number (in f32), found {v}", self.field(field));
        }
        Ok(v)
    }

    fn join(&self, key: impl Display) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }
}

impl Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.file.display())
        } else {
            write!(f, "{}: {}", self.file.display(), self.path)
        }
    }
}

/// Reads and parses a JSON file (a leading byte order mark is skipped).
pub fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    serde_json::from_str(text).with_context(|| format!("parsing {}", path.display()))
}

/// The JSON kind of `value`, for errors.
fn kind(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Deserializes the object `value` found at `place`; a value that is not an object, a field
/// of the wrong type or a missing required one is an error naming it.
pub fn parse<T: DeserializeOwned>(value: &Value, place: &Place) -> Result<T> {
    if !value.is_object() {
        bail!("{place}: must be a JSON object, found {}", kind(value));
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let at = match e.path().to_string().as_str() {
            "." => place.to_string(),
            path => place.field(path),
        };
        anyhow!("{at}: {}", e.inner())
    })
}

/// Reads a JSON file into `T` (see [`parse`]).
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T> {
    parse(&read_json(path)?, &Place::file(path))
}

//! A model directory, opened once for every model built from it: `config.json` read once
//! into serde structs and validated (errors name the file and the field), the layout
//! detected, each weight store opened once, and the fingerprint computed from the files
//! that were opened. The layouts (docs/checkpoints.md):
//! - HF `video_llava` (`model_type: video_llava`): the decoder's settings in `text_config`,
//!   the tower's in `vision_config` with the top-level `vision_feature_*` selection; tower
//!   tensors `video_tower.vision_model.*` (published `-hf` files) or `video_tower.*`
//!   (transformers 5 `save_pretrained`), a plain CLIP tower; projector
//!   `multi_modal_projector.linear_1/linear_2`;
//! - original Video-LLaVA (`mm_video_tower` or `mm_projector_type` in the config): the
//!   decoder's settings at the top level, projector `model.mm_projector.0/.2`, the
//!   LanguageBind tower in its own directory (`--video-tower DIR`, else the config's
//!   `mm_video_tower` as a path relative to the model directory; tensors `vision_model.*`)
//!   with the top-level `mm_vision_select_*` selection. Without that directory the decoder
//!   still opens; the tower is an error when asked for;
//! - a LLaMA / Vicuna decoder alone (`model_type` `llama`, `llava`, `llava_llama` or none;
//!   `llava_next_video` with its `text_config`);
//! - a bare tower directory (LanguageBind `config.json` with `vision_config`, or a flat
//!   `clip_vision_model` config): tensors `vision_model.*`, no projector.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use serde_json::Value;

use crate::gpu::{GpuContext, WeightFormat};
use crate::models::config_file::{parse, read_json, Place};
use crate::models::fingerprint::files_fingerprint;
use crate::models::llama::config::{LlamaConfig, TextConfigJson};
use crate::models::llama::defaulted;
use crate::models::projector::ProjectorConfig;
use crate::models::var_builder::VarBuilder;
use crate::models::vision::config::{VisionConfig, VisionConfigJson};
use crate::models::vision::LoraMerge;
use crate::weights::WeightStore;

/// The name of a model directory's configuration file.
pub const CONFIG_FILE: &str = "config.json";

/// Which kind of directory `config.json` describes (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    HfVideoLlava,
    OriginalVideoLlava,
    Llama,
    Tower,
}

/// The top level of a model directory's `config.json`, as written: what decides the
/// layout, and the Video-LLaVA fields outside the decoder's and the tower's objects. (The
/// decoder's fields at the top level are read as a [`TextConfigJson`].)
#[derive(Debug, Default, Deserialize)]
pub struct ConfigJson {
    pub model_type: Option<String>,
    /// HF `video_llava` (and a LanguageBind tower's own text tower): the decoder's object.
    pub text_config: Option<Value>,
    /// HF `video_llava`, LanguageBind: the tower's object.
    pub vision_config: Option<Value>,
    pub vision_feature_layer: Option<i64>,
    pub vision_feature_select_strategy: Option<String>,
    pub projector_hidden_act: Option<String>,
    pub multimodal_projector_bias: Option<bool>,
    /// HF port: the id whose runs receive video rows.
    pub video_token_index: Option<u32>,
    pub tie_word_embeddings: Option<bool>,
    /// Original Video-LLaVA: the tower (a path, or a hub name this engine cannot fetch).
    pub mm_video_tower: Option<String>,
    pub mm_projector_type: Option<String>,
    /// Original Video-LLaVA: the tower's width, the projector's input.
    pub mm_hidden_size: Option<usize>,
    pub mm_vision_select_layer: Option<i64>,
    pub mm_vision_select_feature: Option<String>,
}

/// A part of a directory, or the reason it has none (reported when the part is asked for).
type Part<T> = std::result::Result<T, String>;

/// Where the tower's tensors are.
enum TowerWeights {
    /// In the directory's own checkpoint (HF `video_llava`, a bare tower).
    Own,
    /// In the original layout's tower directory.
    Dir { path: PathBuf, weights: WeightStore },
}

/// The tower's side of a directory.
struct Tower {
    /// With the config's feature selection.
    config: VisionConfig,
    weights: TowerWeights,
    /// The checkpoint's LoRA adapters, merged as the tower is read (see `vision::lora`).
    lora: Option<LoraMerge>,
}

/// Where a directory's tower tensors are ([`ModelDir::tower_tensors`]).
pub struct TowerTensors<'a> {
    pub store: &'a WeightStore,
    pub dir: &'a Path,
    /// The tensors are `{scope}.*`.
    pub scope: &'static str,
    /// Whether `store` is the directory's own checkpoint (not an original layout's tower
    /// directory).
    pub own: bool,
}

pub struct ModelDir {
    pub path: PathBuf,
    pub layout: Layout,
    /// The decoder's settings, or why the directory has none.
    text: Part<LlamaConfig>,
    /// The tower, or why the directory has none (a decoder alone, or an original layout
    /// whose tower directory is not here).
    tower: Part<Tower>,
    projector: Option<ProjectorConfig>,
    /// HF port: the id whose runs receive video rows.
    pub video_token_index: Option<u32>,
    weights: WeightStore,
    /// What opening found worth saying (LoRA adapters merged, LoRA settings unused).
    notes: Vec<String>,
}

/// The layout `json` describes.
fn detect(json: &ConfigJson, place: &Place) -> Result<Layout> {
    let model_type = json.model_type.as_deref();
    Ok(match model_type {
        Some("video_llava") => Layout::HfVideoLlava,
        _ if json.mm_video_tower.is_some() || json.mm_projector_type.is_some() => Layout::OriginalVideoLlava,
        Some("llama" | "llava" | "llava_llama" | "llava_next_video") => Layout::Llama,
        _ if json.vision_config.is_some() || model_type == Some("clip_vision_model") => Layout::Tower,
        None => Layout::Llama,
        Some(other) => bail!(
            "{}: `{other}` is not supported (llama, video_llava, llava, or a LanguageBind / clip_vision_model tower)",
            place.field("model_type")
        ),
    })
}

/// The object `key` of `json`, which must be present.
fn object<'v>(json: &'v Option<Value>, key: &str, top: &Place) -> Result<(&'v Value, Place)> {
    let value = json.as_ref().with_context(|| format!("{}: required object is missing", top.field(key)))?;
    Ok((value, top.object(key)))
}

/// A tower config: LanguageBind's (`vision_config` inside) or a flat `clip_vision_model`.
fn tower_config(value: &Value, json: &ConfigJson, top: &Place) -> Result<VisionConfig> {
    match (&json.vision_config, json.model_type.as_deref()) {
        (Some(vision), _) => {
            let place = top.object("vision_config");
            parse::<VisionConfigJson>(vision, &place)?.validate(&place)
        }
        (None, Some("clip_vision_model")) => parse::<VisionConfigJson>(value, top)?.validate(top),
        (None, other) => bail!(
            "{top}: not a video tower config (no `vision_config`, model_type {other:?}; expected LanguageBind or clip_vision_model)"
        ),
    }
}

/// The decoder's settings of the object at `place` (`outer_tie`: the top level's
/// `tie_word_embeddings`, where the object is nested).
fn text_config(value: &Value, place: &Place, outer_tie: Option<bool>) -> Result<LlamaConfig> {
    parse::<TextConfigJson>(value, place)?.validate(place, outer_tie)
}

/// The validated parts of a directory, before its own weights are opened.
struct Contents {
    text: Part<LlamaConfig>,
    tower: Part<Tower>,
    projector: Option<ProjectorConfig>,
}

/// HF `video_llava`: everything in one `config.json` and one checkpoint.
fn hf_contents(json: &ConfigJson, top: &Place) -> Result<Contents> {
    let (text_value, text_place) = object(&json.text_config, "text_config", top)?;
    let text = text_config(text_value, &text_place, json.tie_word_embeddings)?;
    let (vision_value, vision_place) = object(&json.vision_config, "vision_config", top)?;
    let vision = parse::<VisionConfigJson>(vision_value, &vision_place)?.validate(&vision_place)?;
    let config = vision.with_hf_selection(json, top)?;
    let projector = ProjectorConfig::from_hf(json, config.hidden_size, text.hidden_size, top)?;
    Ok(Contents {
        text: Ok(text),
        tower: Ok(Tower { config, weights: TowerWeights::Own, lora: None }),
        projector: Some(projector),
    })
}

/// Original Video-LLaVA: the decoder and projector here, the tower in its own directory
/// (`override_dir`, else `mm_video_tower` as a path relative to `dir`), opened when it is
/// there.
fn original_contents(
    dir: &Path,
    value: &Value,
    json: &ConfigJson,
    top: &Place,
    override_dir: Option<&Path>,
) -> Result<Contents> {
    let text = text_config(value, top, None)?;
    let projector = ProjectorConfig::from_llava(json, text.hidden_size, top)?;
    let tower = match original_tower_dir(dir, json, top, override_dir) {
        Ok(tower_dir) => {
            let path = tower_dir.join(CONFIG_FILE);
            let tower_top = Place::file(&path);
            let tower_value = read_json(&path)?;
            let tower_json: ConfigJson = parse(&tower_value, &tower_top)?;
            let config = tower_config(&tower_value, &tower_json, &tower_top)?.with_llava_selection(json, top)?;
            if projector.in_width != config.hidden_size {
                bail!(
                    "{}: {} but the tower in {} is {} wide",
                    top.field("mm_hidden_size"),
                    projector.in_width,
                    tower_dir.display(),
                    config.hidden_size
                );
            }
            let weights = TowerWeights::Dir { weights: WeightStore::open_dir(&tower_dir)?, path: tower_dir };
            Ok(Tower { config, weights, lora: None })
        }
        Err(reason) => Err(reason),
    };
    Ok(Contents { text: Ok(text), tower, projector: Some(projector) })
}

/// The original layout's tower directory: `override_dir`, else `mm_video_tower` as a path
/// relative to `dir`; `Err` with the reason when it is not there.
fn original_tower_dir(dir: &Path, json: &ConfigJson, top: &Place, override_dir: Option<&Path>) -> Part<PathBuf> {
    if let Some(d) = override_dir {
        return Ok(d.to_path_buf());
    }
    let field = top.field("mm_video_tower");
    let named = json.mm_video_tower.as_deref().ok_or_else(|| format!("{field}: null; pass --video-tower DIR"))?;
    let candidate = dir.join(named);
    if !candidate.join(CONFIG_FILE).is_file() {
        return Err(format!(
            "{field}: `{named}` is not a tower directory ({} has no {CONFIG_FILE}); pass --video-tower DIR",
            candidate.display()
        ));
    }
    Ok(candidate)
}

/// `config.json` and the weight files of a directory, in path order.
fn opened_files(dir: &Path, weights: &WeightStore) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> =
        std::iter::once(dir.join(CONFIG_FILE)).chain(weights.files().iter().cloned()).collect();
    files.sort();
    files
}

impl ModelDir {
    /// Opens `dir` (see the module doc for the layouts). `video_tower` overrides the tower
    /// directory of an original Video-LLaVA model and is an error for other layouts.
    pub fn open(dir: &Path, video_tower: Option<&Path>) -> Result<Self> {
        let path = dir.join(CONFIG_FILE);
        let top = Place::file(&path);
        let value = read_json(&path)?;
        let json: ConfigJson = parse(&value, &top)?;
        let layout = detect(&json, &top)?;
        if video_tower.is_some() && layout != Layout::OriginalVideoLlava {
            bail!(
                "--video-tower applies to original Video-LLaVA directories only; {} is not one (no `mm_video_tower`)",
                dir.display()
            );
        }
        let contents = match layout {
            Layout::HfVideoLlava => hf_contents(&json, &top)?,
            Layout::OriginalVideoLlava => original_contents(dir, &value, &json, &top, video_tower)?,
            Layout::Llama => {
                let text = match json.model_type.as_deref() {
                    Some("llava_next_video") => {
                        let (text_value, text_place) = object(&json.text_config, "text_config", &top)?;
                        text_config(text_value, &text_place, json.tie_word_embeddings)?
                    }
                    _ => text_config(&value, &top, None)?,
                };
                Contents {
                    text: Ok(text),
                    tower: Err(format!("{top}: no video tower (a language model alone)")),
                    projector: None,
                }
            }
            Layout::Tower => {
                let config = tower_config(&value, &json, &top)?;
                Contents {
                    text: Err(format!("{top}: a video tower alone, with no language model")),
                    tower: Ok(Tower { config, weights: TowerWeights::Own, lora: None }),
                    projector: None,
                }
            }
        };
        let mut opened = Self {
            path: dir.to_path_buf(),
            layout,
            text: contents.text,
            tower: contents.tower,
            projector: contents.projector,
            video_token_index: json.video_token_index,
            weights: WeightStore::open_dir(dir)?,
            notes: Vec::new(),
        };
        if let Ok(text) = &mut opened.text {
            defaulted::check(text, &opened.weights)?;
        }
        opened.scan_tower_lora()?;
        Ok(opened)
    }

    /// Finds the LoRA adapters among the tower's tensors (see `vision::lora`), with a note
    /// when they are merged or when the config's LoRA settings find none. A tower without
    /// weights is left for loading to report.
    fn scan_tower_lora(&mut self) -> Result<()> {
        let (Ok(tower), Ok(tensors)) = (self.tower(), self.tower_tensors()) else {
            return Ok(());
        };
        let config = tower.config.lora;
        let field = Place::file(&tensors.dir.join(CONFIG_FILE)).object("vision_config").field("lora_r");
        let merge = LoraMerge::scan(tensors.store, &format!("{}.", tensors.scope), config, &field)?;
        match (&merge, config) {
            (Some(m), _) => self.notes.push(format!(
                "{}: merged {} LoRA adapters into the tower's weights (W + alpha/r B A, alpha/r = {})",
                tensors.dir.display(),
                m.adapters(),
                m.scale()
            )),
            (None, Some(lora)) => self.notes.push(format!(
                "{field}: {} but the checkpoint holds no LoRA tensors; the weights are used as stored",
                lora.r
            )),
            (None, None) => {}
        }
        if let Ok(tower) = &mut self.tower {
            tower.lora = merge;
        }
        Ok(())
    }

    /// The decoder's settings.
    pub fn text(&self) -> Result<&LlamaConfig> {
        self.text.as_ref().map_err(|e| anyhow!("{e}"))
    }

    /// What opening found worth saying (e.g. LoRA adapters merged into the tower).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// The tower's settings, with the config's feature selection.
    pub fn vision(&self) -> Result<&VisionConfig> {
        Ok(&self.tower()?.config)
    }

    fn tower(&self) -> Result<&Tower> {
        self.tower.as_ref().map_err(|e| anyhow!("{e}"))
    }

    /// The projector's settings (Video-LLaVA layouts only).
    pub fn projector(&self) -> Option<&ProjectorConfig> {
        self.projector.as_ref()
    }

    /// The directory's own checkpoint, at its root.
    pub fn vars<'a>(&'a self, ctx: &'a GpuContext, format: WeightFormat) -> VarBuilder<'a> {
        VarBuilder::new(ctx, &self.weights, format)
    }

    /// The tower's checkpoint, scoped to the tower's tensors.
    pub fn tower_vars<'a>(&'a self, ctx: &'a GpuContext, format: WeightFormat) -> Result<VarBuilder<'a>> {
        let tensors = self.tower_tensors()?;
        let root = VarBuilder::new(ctx, tensors.store, format).with_lora(self.tower()?.lora.as_ref());
        Ok(root.pp(tensors.scope))
    }

    /// Where the tower's tensors are: the checkpoint, its directory and the scope.
    pub fn tower_tensors(&self) -> Result<TowerTensors<'_>> {
        let (store, dir, scopes): (_, _, &[&'static str]) = match &self.tower()?.weights {
            TowerWeights::Dir { path, weights } => (weights, path.as_path(), &["vision_model"]),
            TowerWeights::Own if self.layout == Layout::HfVideoLlava => {
                (&self.weights, self.path.as_path(), &["video_tower.vision_model", "video_tower"])
            }
            TowerWeights::Own => (&self.weights, self.path.as_path(), &["vision_model"]),
        };
        let scope =
            scopes.iter().find(|s| store.contains(&format!("{s}.embeddings.class_embedding"))).with_context(|| {
                let looked: Vec<String> = scopes.iter().map(|s| format!("`{s}.embeddings.class_embedding`")).collect();
                format!("{}: no video tower weights (looked for {})", dir.display(), looked.join(", "))
            })?;
        Ok(TowerTensors { store, dir, scope, own: matches!(self.tower()?.weights, TowerWeights::Own) })
    }

    /// The directory's own checkpoint.
    pub fn weights(&self) -> &WeightStore {
        &self.weights
    }

    /// The fingerprint of the tower and projector (what a memory built with this model
    /// records as `model_fingerprint`; see `models::fingerprint`): `config.json` and the
    /// weight files opened, of this directory and, in the original layout, of the tower's.
    pub fn fingerprint(&self) -> Result<String> {
        let mut files = opened_files(&self.path, &self.weights);
        if let TowerWeights::Dir { path, weights } = &self.tower()?.weights {
            files.extend(opened_files(path, weights));
        }
        files_fingerprint(&files)
    }
}

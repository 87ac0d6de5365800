//! Opening the video tower (and the projector, where there is one) from a model directory,
//! whichever of the layouts of REFERENCE.md section 7 it has:
//! - HF `video_llava` (`model_type: video_llava`): tower tensors `video_tower.vision_model.*`
//!   (published `-hf` files) or `video_tower.*` (transformers 5 `save_pretrained`), a plain
//!   CLIP tower; projector `multi_modal_projector.linear_1/linear_2`;
//! - original Video-LLaVA (`mm_video_tower` in the config): projector `model.mm_projector.0/.2`,
//!   the LanguageBind tower from its own directory (`--video-tower DIR`, else the config's
//!   `mm_video_tower` as a path, relative to the model directory), tensors `vision_model.*`;
//! - a bare tower directory (LanguageBind `config.json` with `vision_config`, or a flat
//!   `clip_vision_model` config): tensors `vision_model.*`, no projector.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::{VisionConfig, VisionTower};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::json_fields::{read_object, Fields};
use crate::models::projector::{Projector, ProjectorConfig, ProjectorNames};
use crate::weights::WeightStore;

/// Which layout a directory was read as.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Layout {
    HfVideoLlava,
    OriginalVideoLlava { tower_dir: PathBuf },
    Tower,
}

pub struct VisionModel {
    pub layout: Layout,
    pub tower: VisionTower,
    pub projector: Option<Projector>,
}

/// The first prefix under which the tower's class embedding is stored.
fn tower_prefix(store: &WeightStore, candidates: &[&'static str], dir: &Path) -> Result<&'static str> {
    candidates.iter().copied().find(|p| store.contains(&format!("{p}embeddings.class_embedding"))).with_context(|| {
        format!(
            "{}: no video tower weights (looked for {})",
            dir.display(),
            candidates.iter().map(|p| format!("`{p}embeddings.class_embedding`")).collect::<Vec<_>>().join(", ")
        )
    })
}

/// The original layout's tower directory: `override_dir`, else `mm_video_tower` as a path.
fn original_tower_dir(dir: &Path, top: &Fields, override_dir: Option<&Path>) -> Result<PathBuf> {
    if let Some(d) = override_dir {
        return Ok(d.to_path_buf());
    }
    let named = top
        .opt_str("mm_video_tower")?
        .with_context(|| format!("{}: null; pass --video-tower DIR", top.name("mm_video_tower")))?;
    let candidate = dir.join(named);
    if !candidate.join("config.json").is_file() {
        bail!(
            "{}: `{named}` is not a tower directory ({} has no config.json); pass --video-tower DIR",
            top.name("mm_video_tower"),
            candidate.display()
        );
    }
    Ok(candidate)
}

impl VisionModel {
    /// Opens `dir` (see the module doc for the layouts). `video_tower` overrides the tower
    /// directory of an original Video-LLaVA model and is an error for other layouts.
    pub fn open(ctx: &GpuContext, dir: &Path, video_tower: Option<&Path>, format: WeightFormat) -> Result<Self> {
        let path = dir.join("config.json");
        let obj = read_object(&path)?;
        let top = Fields::new(&obj, &path);
        let is_hf = top.opt_str("model_type")? == Some("video_llava");
        let is_original = top.has("mm_video_tower") || top.has("mm_projector_type");
        if video_tower.is_some() && !is_original {
            bail!(
                "--video-tower applies to original Video-LLaVA directories only; {} is not one (no `mm_video_tower`)",
                dir.display()
            );
        }
        if is_hf {
            let vision = top
                .object("vision_config")?
                .with_context(|| format!("{}: required object is missing", top.name("vision_config")))?;
            let cfg = VisionConfig::from_tower_fields(&vision)?.with_hf_selection(&top)?;
            let store = WeightStore::open_dir(dir)?;
            let prefix = tower_prefix(&store, &["video_tower.vision_model.", "video_tower."], dir)?;
            let projector_cfg = ProjectorConfig::from_hf(&top, cfg.hidden_size)?;
            let tower = VisionTower::load(ctx, &store, prefix, cfg, format)?;
            let projector = Projector::load(ctx, &store, ProjectorNames::HfPort, projector_cfg, format)?;
            Ok(Self { layout: Layout::HfVideoLlava, tower, projector: Some(projector) })
        } else if is_original {
            let tower_dir = original_tower_dir(dir, &top, video_tower)?;
            let cfg = VisionConfig::from_tower_dir(&tower_dir)?.with_llava_selection(&top)?;
            let projector_cfg = ProjectorConfig::from_llava(&top)?;
            if projector_cfg.in_width != cfg.hidden_size {
                bail!(
                    "{}: {} but the tower in {} is {} wide",
                    top.name("mm_hidden_size"),
                    projector_cfg.in_width,
                    tower_dir.display(),
                    cfg.hidden_size
                );
            }
            let tower_store = WeightStore::open_dir(&tower_dir)?;
            let prefix = tower_prefix(&tower_store, &["vision_model."], &tower_dir)?;
            let tower = VisionTower::load(ctx, &tower_store, prefix, cfg, format)?;
            let store = WeightStore::open_dir(dir)?;
            let projector = Projector::load(ctx, &store, ProjectorNames::Original, projector_cfg, format)?;
            Ok(Self { layout: Layout::OriginalVideoLlava { tower_dir }, tower, projector: Some(projector) })
        } else {
            let cfg = VisionConfig::from_tower_dir(dir)?;
            let store = WeightStore::open_dir(dir)?;
            let prefix = tower_prefix(&store, &["vision_model."], dir)?;
            let tower = VisionTower::load(ctx, &store, prefix, cfg, format)?;
            Ok(Self { layout: Layout::Tower, tower, projector: None })
        }
    }
}

//! The video tower's settings, read from the three config layouts met in practice:
//! - LanguageBind `config.json` (`LanguageBindVideoConfig`): the tower under `vision_config`;
//! - a flat `CLIPVisionConfig` (`model_type: clip_vision_model`, e.g. a tower directory);
//! - HF `video_llava` `config.json`: `vision_config` plus top-level `vision_feature_layer` /
//!   `vision_feature_select_strategy`;
//! - original Video-LLaVA (`LlavaConfig`): `mm_vision_select_layer` / `mm_vision_select_feature`
//!   applied on top of the tower directory's own config.
//!
//! Absent tower fields take transformers' `CLIPVisionConfig` defaults (HF writes configs as
//! a diff against them); `num_frames` is required when `add_time_attn` is set.

use std::path::Path;

use anyhow::{bail, Result};
use ragdrive_data::frames::PreprocessConfig;

use crate::kernels::Activation;
use crate::models::json_fields::{read_object, Fields};

/// Which tokens the *config* asks for as features. Video-LLaVA applies this to images only:
/// for videos both the HF port and the original keep CLS whatever the config says
/// (`fixtures/video_llava/*/reference.json`, "behaviour"); `video_features::ClsPolicy`
/// decides for videos and can defer to this value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigSelect {
    /// All tokens, CLS first (`full`, `cls_patch`).
    ClsAndPatches,
    /// Patch tokens only (`default`, `patch`).
    Patches,
}

#[derive(Clone, Debug, PartialEq)]
pub struct VisionConfig {
    pub hidden_size: usize,
    pub intermediate_size: usize,
    pub num_heads: usize,
    pub num_layers: usize,
    pub num_channels: usize,
    pub image_size: usize,
    pub patch_size: usize,
    pub layer_norm_eps: f32,
    /// MLP activation (`hidden_act`): `gelu` (erf) in LanguageBind, `quick_gelu` in HF CLIP.
    pub activation: Activation,
    /// LanguageBind `add_time_attn`: `Some(num_frames)` adds the temporal embedding and
    /// temporal attention over that many frames to every layer.
    pub temporal_frames: Option<usize>,
    /// `vision_feature_layer` / `mm_vision_select_layer`: an index into `hidden_states`
    /// (L + 1 entries: pre_layrnorm output, then each layer's output); negative counts from
    /// the end, so -2 is the output of the second-to-last layer. Default -2.
    pub feature_layer: i64,
    pub select: ConfigSelect,
}

impl VisionConfig {
    /// A tower directory's `config.json`: LanguageBind (`vision_config` inside) or a flat
    /// `clip_vision_model` config.
    pub fn from_tower_dir(dir: &Path) -> Result<Self> {
        let path = dir.join("config.json");
        let obj = read_object(&path)?;
        let top = Fields::new(&obj, &path);
        match top.object("vision_config")? {
            Some(vision) => Self::from_tower_fields(&vision),
            None => match top.opt_str("model_type")? {
                Some("clip_vision_model") => Self::from_tower_fields(&top),
                other => bail!(
                    "{}: not a video tower config (no `vision_config`, model_type {other:?}; expected LanguageBind or clip_vision_model)",
                    path.display()
                ),
            },
        }
    }

    /// Reads a tower config object (`vision_config`, or a flat `CLIPVisionConfig`).
    /// Feature selection starts at the Video-LLaVA defaults (layer -2, CLS kept).
    pub fn from_tower_fields(f: &Fields) -> Result<Self> {
        let hidden_size = f.positive("hidden_size", Some(768))?;
        let num_heads = f.positive("num_attention_heads", Some(12))?;
        if !hidden_size.is_multiple_of(num_heads) {
            bail!("{}: {hidden_size} is not a multiple of num_attention_heads {num_heads}", f.name("hidden_size"));
        }
        let image_size = f.positive("image_size", Some(224))?;
        let patch_size = f.positive("patch_size", Some(32))?;
        if !image_size.is_multiple_of(patch_size) {
            bail!("{}: {image_size} is not a multiple of patch_size {patch_size}", f.name("image_size"));
        }
        let act = f.opt_str("hidden_act")?.unwrap_or("quick_gelu");
        let activation = Activation::from_config(act).map_err(|e| anyhow::anyhow!("{}: {e}", f.name("hidden_act")))?;
        let temporal_frames = match f.opt_bool("add_time_attn")? {
            Some(true) => Some(f.positive("num_frames", None)?),
            _ => None,
        };
        if let Some(r) = f.opt_i64("lora_r")? {
            if r != 0 {
                bail!("{}: {r}: LoRA adapters are not supported; merge them into the weights first", f.name("lora_r"));
            }
        }
        let eps = f.opt_f64("layer_norm_eps")?.unwrap_or(1e-5);
        if eps.is_nan() || eps <= 0.0 {
            bail!("{}: must be positive, found {eps}", f.name("layer_norm_eps"));
        }
        Ok(Self {
            hidden_size,
            intermediate_size: f.positive("intermediate_size", Some(3072))?,
            num_heads,
            num_layers: f.positive("num_hidden_layers", Some(12))?,
            num_channels: f.positive("num_channels", Some(3))?,
            image_size,
            patch_size,
            layer_norm_eps: eps as f32,
            activation,
            temporal_frames,
            feature_layer: -2,
            select: ConfigSelect::ClsAndPatches,
        })
    }

    /// HF `video_llava` top-level fields: `vision_feature_layer` (an integer; a list of
    /// layers is not supported) and `vision_feature_select_strategy` (`default` | `full`).
    pub fn with_hf_selection(mut self, top: &Fields) -> Result<Self> {
        if let Some(layer) = top.opt_i64("vision_feature_layer")? {
            self.feature_layer = layer;
        }
        self.select = match top.opt_str("vision_feature_select_strategy")?.unwrap_or("default") {
            "default" => ConfigSelect::Patches,
            "full" => ConfigSelect::ClsAndPatches,
            other => bail!(
                "{}: unsupported value `{other}` (supported: default, full)",
                top.name("vision_feature_select_strategy")
            ),
        };
        self.check_feature_layer(&top.name("vision_feature_layer"))?;
        Ok(self)
    }

    /// Original Video-LLaVA fields: `mm_vision_select_layer` (default -2) and
    /// `mm_vision_select_feature` (`patch` | `cls_patch`, default `patch`).
    pub fn with_llava_selection(mut self, top: &Fields) -> Result<Self> {
        self.feature_layer = top.opt_i64("mm_vision_select_layer")?.unwrap_or(-2);
        self.select = match top.opt_str("mm_vision_select_feature")?.unwrap_or("patch") {
            "patch" => ConfigSelect::Patches,
            "cls_patch" => ConfigSelect::ClsAndPatches,
            other => bail!(
                "{}: unsupported value `{other}` (supported: patch, cls_patch)",
                top.name("mm_vision_select_feature")
            ),
        };
        self.check_feature_layer(&top.name("mm_vision_select_layer"))?;
        Ok(self)
    }

    fn check_feature_layer(&self, field: &str) -> Result<()> {
        let n = self.num_layers as i64 + 1;
        if self.feature_layer >= n || self.feature_layer < -n {
            bail!(
                "{field}: {} is outside the {n} hidden states of a {}-layer tower",
                self.feature_layer,
                self.num_layers
            );
        }
        Ok(())
    }

    /// The selected entry of `hidden_states`, as an index 0..=num_layers (0 = the
    /// pre_layrnorm output, i = the output of layer i - 1).
    pub fn feature_index(&self) -> Result<usize> {
        self.check_feature_layer("feature layer")?;
        let n = self.num_layers as i64 + 1;
        Ok(if self.feature_layer < 0 { n + self.feature_layer } else { self.feature_layer } as usize)
    }

    /// Patches per side of the square patch grid.
    pub fn grid(&self) -> usize {
        self.image_size / self.patch_size
    }

    /// Tokens per frame: CLS + grid^2 patches.
    pub fn tokens(&self) -> usize {
        1 + self.grid() * self.grid()
    }

    pub fn head_dim(&self) -> usize {
        self.hidden_size / self.num_heads
    }

    /// Frames per video: the temporal tower's `num_frames`, else the 8 frames Video-LLaVA
    /// samples.
    pub fn frames_per_video(&self) -> usize {
        self.temporal_frames.unwrap_or(VIDEO_LLAVA_FRAMES)
    }

    /// How a clip's frames are prepared for this tower: `frames_per_video` frames picked
    /// with floor(linspace), short side scaled to `image_size`, centre crop, CLIP mean/std
    /// (LanguageBind's and Video-LLaVA's processors; the configs carry no other values).
    pub fn preprocess(&self) -> PreprocessConfig {
        PreprocessConfig { num_frames: self.frames_per_video(), size: self.image_size, ..Default::default() }
    }
}

/// Frames per video Video-LLaVA samples when the tower does not fix a number.
const VIDEO_LLAVA_FRAMES: usize = 8;

//! The video tower's settings, read from the config layouts met in practice (by
//! `models::model_dir`):
//! - LanguageBind `config.json` (`LanguageBindVideoConfig`): the tower under `vision_config`;
//! - a flat `CLIPVisionConfig` (`model_type: clip_vision_model`, e.g. a tower directory);
//! - HF `video_llava` `config.json`: `vision_config` plus top-level `vision_feature_layer` /
//!   `vision_feature_select_strategy`;
//! - original Video-LLaVA (`LlavaConfig`): `mm_vision_select_layer` / `mm_vision_select_feature`
//!   applied on top of the tower directory's own config.
//!
//! Absent tower fields take transformers' `CLIPVisionConfig` defaults (HF writes configs as
//! a diff against them); `num_frames` is required when `add_time_attn` is set.

use anyhow::{bail, Result};
use ragdrive_data::frames::PreprocessConfig;
use serde::Deserialize;

use super::lora::LoraConfig;
use crate::kernels::Activation;
use crate::models::config_file::Place;
use crate::models::model_dir::ConfigJson;

/// The largest size field accepted (16 Mi): far beyond any tower, and small enough that the
/// products of two sizes cannot overflow.
const MAX_SIZE: usize = 1 << 24;

/// The largest `image_size` accepted: a frame's patch grid and its pixels stay countable.
/// The checkpoint's position embedding then says whether the size is the tower's.
const MAX_IMAGE_SIZE: usize = 1 << 16;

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

/// A tower config object (`vision_config`, or a flat `CLIPVisionConfig`), as written.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct VisionConfigJson {
    pub hidden_size: Option<usize>,
    pub intermediate_size: Option<usize>,
    pub num_attention_heads: Option<usize>,
    pub num_hidden_layers: Option<usize>,
    pub num_channels: Option<usize>,
    pub image_size: Option<usize>,
    pub patch_size: Option<usize>,
    pub layer_norm_eps: Option<f64>,
    pub hidden_act: Option<String>,
    pub add_time_attn: Option<bool>,
    pub num_frames: Option<usize>,
    /// LanguageBind's LoRA settings (see `vision::lora`); `lora_dropout` does not apply at
    /// inference.
    pub lora_r: Option<i64>,
    pub lora_alpha: Option<f64>,
    pub lora_dropout: Option<f64>,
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
    /// `lora_r` > 0 with `lora_alpha` (default `lora_r`): what LoRA tensors in the
    /// checkpoint are merged with. Without such tensors the weights are used as stored.
    pub lora: Option<LoraConfig>,
}

impl VisionConfigJson {
    /// The tower settings of the object at `place`, with Video-LLaVA's default feature
    /// selection (layer -2, CLS kept).
    pub fn validate(&self, place: &Place) -> Result<VisionConfig> {
        let size = |value, default, field| {
            let v = place.positive(field, value, Some(default))?;
            if v > MAX_SIZE {
                bail!("{}: {v} is beyond any video tower (at most {MAX_SIZE})", place.field(field));
            }
            Ok(v)
        };
        let hidden_size = size(self.hidden_size, 768, "hidden_size")?;
        let num_heads = size(self.num_attention_heads, 12, "num_attention_heads")?;
        if !hidden_size.is_multiple_of(num_heads) {
            bail!("{}: {hidden_size} is not a multiple of num_attention_heads {num_heads}", place.field("hidden_size"));
        }
        let image_size = size(self.image_size, 224, "image_size")?;
        if image_size > MAX_IMAGE_SIZE {
            bail!(
                "{}: {image_size} pixels is beyond any video tower (at most {MAX_IMAGE_SIZE})",
                place.field("image_size")
            );
        }
        let patch_size = size(self.patch_size, 32, "patch_size")?;
        if !image_size.is_multiple_of(patch_size) {
            bail!("{}: {image_size} is not a multiple of patch_size {patch_size}", place.field("image_size"));
        }
        let act = self.hidden_act.as_deref().unwrap_or("quick_gelu");
        let activation =
            Activation::from_config(act).map_err(|e| anyhow::anyhow!("{}: {e}", place.field("hidden_act")))?;
        let temporal_frames = match self.add_time_attn {
            Some(true) => Some(place.positive("num_frames", self.num_frames, None)?),
            _ => None,
        };
        let lora = match self.lora_r.unwrap_or(0) {
            0 => None,
            r if r < 0 || r as usize > MAX_SIZE => bail!("{}: {r} is not a LoRA rank", place.field("lora_r")),
            r => {
                let alpha = self.lora_alpha.unwrap_or(r as f64);
                if !alpha.is_finite() {
                    bail!("{}: {alpha} is not a number", place.field("lora_alpha"));
                }
                Some(LoraConfig { r: r as usize, alpha: alpha as f32 })
            }
        };
        let eps = place.positive_f32("layer_norm_eps", self.layer_norm_eps, 1e-5)?;
        Ok(VisionConfig {
            hidden_size,
            intermediate_size: size(self.intermediate_size, 3072, "intermediate_size")?,
            num_heads,
            num_layers: size(self.num_hidden_layers, 12, "num_hidden_layers")?,
            num_channels: size(self.num_channels, 3, "num_channels")?,
            image_size,
            patch_size,
            layer_norm_eps: eps as f32,
            activation,
            temporal_frames,
            feature_layer: -2,
            select: ConfigSelect::ClsAndPatches,
            lora,
        })
    }
}

impl VisionConfig {
    /// HF `video_llava` top-level fields (at `top`): `vision_feature_layer` (an integer; a
    /// list of layers is not supported) and `vision_feature_select_strategy` (`default` |
    /// `full`).
    pub fn with_hf_selection(mut self, json: &ConfigJson, top: &Place) -> Result<Self> {
        if let Some(layer) = json.vision_feature_layer {
            self.feature_layer = layer;
        }
        self.select = match json.vision_feature_select_strategy.as_deref().unwrap_or("default") {
            "default" => ConfigSelect::Patches,
            "full" => ConfigSelect::ClsAndPatches,
            other => bail!(
                "{}: unsupported value `{other}` (supported: default, full)",
                top.field("vision_feature_select_strategy")
            ),
        };
        self.check_feature_layer(&top.field("vision_feature_layer"))?;
        Ok(self)
    }

    /// Original Video-LLaVA fields (at `top`): `mm_vision_select_layer` (default -2) and
    /// `mm_vision_select_feature` (`patch` | `cls_patch`, default `patch`).
    pub fn with_llava_selection(mut self, json: &ConfigJson, top: &Place) -> Result<Self> {
        self.feature_layer = json.mm_vision_select_layer.unwrap_or(-2);
        self.select = match json.mm_vision_select_feature.as_deref().unwrap_or("patch") {
            "patch" => ConfigSelect::Patches,
            "cls_patch" => ConfigSelect::ClsAndPatches,
            other => bail!(
                "{}: unsupported value `{other}` (supported: patch, cls_patch)",
                top.field("mm_vision_select_feature")
            ),
        };
        self.check_feature_layer(&top.field("mm_vision_select_layer"))?;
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

    /// Errors unless the tower takes RGB frames (what [`VisionConfig::preprocess`] gives).
    pub fn check_rgb(&self) -> Result<()> {
        if self.num_channels != 3 {
            bail!("frame preprocessing gives RGB, but the tower expects {} channels", self.num_channels);
        }
        Ok(())
    }
}

/// Frames per video Video-LLaVA samples when the tower does not fix a number.
const VIDEO_LLAVA_FRAMES: usize = 8;

//! The cross-modal projector `mlp2x_gelu`: Linear(vision width -> LLM width) -> GELU (erf)
//! -> Linear(LLM width -> LLM width), as Video-LLaVA's `build_vision_projector` and HF's
//! `VideoLlavaMultiModalProjector`. Two tensor-name layouts:
//! - HF port: `multi_modal_projector.linear_1.*`, `multi_modal_projector.linear_2.*`;
//! - original Video-LLaVA: `model.mm_projector.0.*`, `model.mm_projector.2.*` (index 1 is
//!   the GELU, which has no tensors).

use anyhow::{bail, Result};

use crate::gpu::{GpuBuffer, GpuContext, Recorder};
use crate::kernels::elementwise::unary;
use crate::kernels::{Activation, Rows, Span};
use crate::models::config_file::Place;
use crate::models::layers::Linear;
use crate::models::model_dir::ConfigJson;
use crate::models::var_builder::VarBuilder;

/// Which tensor names the projector uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProjectorNames {
    HfPort,
    Original,
}

impl ProjectorNames {
    /// The projector's scope and its two Linear layers in it.
    fn scope(self) -> (&'static str, [&'static str; 2]) {
        match self {
            Self::HfPort => ("multi_modal_projector", ["linear_1", "linear_2"]),
            Self::Original => ("model.mm_projector", ["0", "2"]),
        }
    }
}

/// Projector settings read from a model config.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProjectorConfig {
    pub in_width: usize,
    pub out_width: usize,
    pub bias: bool,
    pub names: ProjectorNames,
}

impl ProjectorConfig {
    /// HF `video_llava` config (top level at `top`): `projector_hidden_act` must be `gelu`,
    /// `multimodal_projector_bias` (default true), widths from `vision_config.hidden_size`
    /// (`vision_width`) and the decoder's `hidden_size` (`text_width`).
    pub fn from_hf(json: &ConfigJson, vision_width: usize, text_width: usize, top: &Place) -> Result<Self> {
        match json.projector_hidden_act.as_deref().unwrap_or("gelu") {
            "gelu" => {}
            other => bail!(
                "{}: unsupported projector activation `{other}` (supported: gelu)",
                top.field("projector_hidden_act")
            ),
        }
        Ok(Self {
            in_width: vision_width,
            out_width: text_width,
            bias: json.multimodal_projector_bias.unwrap_or(true),
            names: ProjectorNames::HfPort,
        })
    }

    /// Original Video-LLaVA config (top level at `top`): `mm_projector_type` must be
    /// `mlp2x_gelu`; widths `mm_hidden_size` (required) -> the decoder's `hidden_size`
    /// (`text_width`); biases always present.
    pub fn from_llava(json: &ConfigJson, text_width: usize, top: &Place) -> Result<Self> {
        match json.mm_projector_type.as_deref().unwrap_or("linear") {
            "mlp2x_gelu" => {}
            other => {
                bail!(
                    "{}: unsupported projector type `{other}` (supported: mlp2x_gelu)",
                    top.field("mm_projector_type")
                )
            }
        }
        Ok(Self {
            in_width: top.positive("mm_hidden_size", json.mm_hidden_size, None)?,
            out_width: text_width,
            bias: true,
            names: ProjectorNames::Original,
        })
    }
}

/// Intermediate activations of one projection.
pub struct ProjectorScratch {
    hidden: GpuBuffer,
    activated: GpuBuffer,
}

pub struct Projector {
    linear_1: Linear,
    linear_2: Linear,
}

impl Projector {
    /// Loads the projector from the root of its checkpoint.
    pub fn load(vb: &VarBuilder, cfg: ProjectorConfig) -> Result<Self> {
        let (scope, [first, second]) = cfg.names.scope();
        let vb = vb.pp(scope);
        Ok(Self {
            linear_1: vb.linear(first, cfg.out_width, cfg.in_width, cfg.bias)?,
            linear_2: vb.linear(second, cfg.out_width, cfg.out_width, cfg.bias)?,
        })
    }

    pub fn in_width(&self) -> usize {
        self.linear_1.in_width()
    }

    pub fn out_width(&self) -> usize {
        self.linear_2.out_width()
    }

    /// Scratch for projecting `rows` rows: [rows, out_width] twice.
    pub fn scratch(&self, ctx: &GpuContext, rows: usize) -> Result<ProjectorScratch> {
        let n = rows * self.out_width();
        Ok(ProjectorScratch { hidden: ctx.scratch(n)?, activated: ctx.scratch(n)? })
    }

    /// Records out [rows, out_width] = linear_2(gelu(linear_1(x [rows, in_width]))). `out`
    /// may be a view into a larger buffer (e.g. the rows of an LLM input sequence).
    pub fn record(&self, rec: &mut Recorder, x: Rows, tmp: &ProjectorScratch, out: Rows) -> Result<()> {
        let (rows, width) = (x.rows, self.out_width());
        if tmp.hidden.len < rows * width || tmp.activated.len < rows * width {
            bail!("projector: scratch too small for {rows} rows of {width}");
        }
        self.linear_1.record(rec, x, Rows::dense(&tmp.hidden, rows, width))?;
        unary(rec, Activation::Gelu, rows * width, Span::of(&tmp.hidden), Span::of(&tmp.activated))?;
        self.linear_2.record(rec, Rows::dense(&tmp.activated, rows, width), out)
    }
}

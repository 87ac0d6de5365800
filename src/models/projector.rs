//! The cross-modal projector `mlp2x_gelu`: Linear(vision width -> LLM width) -> GELU (erf)
//! -> Linear(LLM width -> LLM width), as Video-LLaVA's `build_vision_projector` and HF's
//! `VideoLlavaMultiModalProjector`. Two tensor-name layouts:
//! - HF port: `multi_modal_projector.linear_1.*`, `multi_modal_projector.linear_2.*`;
//! - original Video-LLaVA: `model.mm_projector.0.*`, `model.mm_projector.2.*` (index 1 is
//!   the GELU, which has no tensors).

use anyhow::{bail, Result};

use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat};
use crate::kernels::elementwise::unary;
use crate::kernels::{Activation, Rows, Span};
use crate::models::json_fields::Fields;
use crate::models::layers::Linear;
use crate::weights::WeightStore;

/// Which tensor names the projector uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProjectorNames {
    HfPort,
    Original,
}

impl ProjectorNames {
    fn prefixes(self) -> [&'static str; 2] {
        match self {
            Self::HfPort => ["multi_modal_projector.linear_1", "multi_modal_projector.linear_2"],
            Self::Original => ["model.mm_projector.0", "model.mm_projector.2"],
        }
    }
}

/// Projector settings read from a model config.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProjectorConfig {
    pub in_width: usize,
    pub out_width: usize,
    pub bias: bool,
}

impl ProjectorConfig {
    /// HF `video_llava` config: `projector_hidden_act` must be `gelu`,
    /// `multimodal_projector_bias` (default true), widths from `vision_config.hidden_size`
    /// and `text_config.hidden_size`.
    pub fn from_hf(top: &Fields, vision_width: usize) -> Result<Self> {
        match top.opt_str("projector_hidden_act")?.unwrap_or("gelu") {
            "gelu" => {}
            other => bail!(
                "{}: unsupported projector activation `{other}` (supported: gelu)",
                top.name("projector_hidden_act")
            ),
        }
        let text = top
            .object("text_config")?
            .ok_or_else(|| anyhow::anyhow!("{}: required object is missing", top.name("text_config")))?;
        Ok(Self {
            in_width: vision_width,
            out_width: text.positive("hidden_size", None)?,
            bias: top.opt_bool("multimodal_projector_bias")?.unwrap_or(true),
        })
    }

    /// Original Video-LLaVA config: `mm_projector_type` must be `mlp2x_gelu`; widths
    /// `mm_hidden_size` -> `hidden_size`; biases always present.
    pub fn from_llava(top: &Fields) -> Result<Self> {
        match top.opt_str("mm_projector_type")?.unwrap_or("linear") {
            "mlp2x_gelu" => {}
            other => {
                bail!("{}: unsupported projector type `{other}` (supported: mlp2x_gelu)", top.name("mm_projector_type"))
            }
        }
        Ok(Self {
            in_width: top.positive("mm_hidden_size", None)?,
            out_width: top.positive("hidden_size", None)?,
            bias: true,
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
    pub fn load(
        ctx: &GpuContext,
        store: &WeightStore,
        names: ProjectorNames,
        cfg: ProjectorConfig,
        format: WeightFormat,
    ) -> Result<Self> {
        let [first, second] = names.prefixes();
        Ok(Self {
            linear_1: Linear::load(ctx, store, first, cfg.out_width, cfg.in_width, cfg.bias, format)?,
            linear_2: Linear::load(ctx, store, second, cfg.out_width, cfg.out_width, cfg.bias, format)?,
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
    /// may be a view into a larger buffer (e.g. the rows of an LLM input sequence); the
    /// scratch must stay alive until the recorder is submitted.
    pub fn record(&self, rec: &mut Recorder, x: Rows, tmp: &ProjectorScratch, out: Rows) -> Result<()> {
        let (rows, width) = (x.rows, self.out_width());
        if tmp.hidden.len < rows * width || tmp.activated.len < rows * width {
            bail!("projector: scratch too small for {rows} rows of {width}");
        }
        self.linear_1.forward(rec, x, Rows::dense(&tmp.hidden, rows, width))?;
        unary(rec, Activation::Gelu, rows * width, Span::of(&tmp.hidden), Span::of(&tmp.activated))?;
        self.linear_2.forward(rec, Rows::dense(&tmp.activated, rows, width), out)
    }

    /// Projects host rows [rows, in_width] and reads back [rows, out_width].
    pub fn forward(&self, ctx: &GpuContext, x: &[f32], rows: usize) -> Result<Vec<f32>> {
        if rows == 0 || x.len() != rows * self.in_width() {
            bail!("projector: {} values are not {rows} rows of {}", x.len(), self.in_width());
        }
        let input = ctx.upload(x)?;
        let tmp = self.scratch(ctx, rows)?;
        let out = ctx.scratch(rows * self.out_width())?;
        let mut rec = Recorder::new(ctx);
        self.record(
            &mut rec,
            Rows::dense(&input, rows, self.in_width()),
            &tmp,
            Rows::dense(&out, rows, self.out_width()),
        )?;
        rec.submit()?;
        ctx.read(&out, 0, rows * self.out_width())
    }
}

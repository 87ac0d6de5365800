//! The video tower of a model directory with the projector that follows it in Video-LLaVA
//! layouts: from a video's pixels to its LLM input rows, in one submit that leaves the rows
//! on the GPU (tower, then the `video_rows` kernel of the video-token budget, then the
//! projector).

use std::path::Path;

use anyhow::{Context, Result};

use super::tower::{TowerStates, VisionOutput, VisionTower};
use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat};
use crate::kernels::Rows;
use crate::models::model_dir::{Layout, ModelDir};
use crate::models::projector::Projector;
use crate::models::video_features::VideoTokens;

pub struct VisionModel {
    pub layout: Layout,
    pub tower: VisionTower,
    pub projector: Option<Projector>,
    /// [`ModelDir::fingerprint`]: what a memory built with this model records.
    pub fingerprint: String,
}

/// What [`VisionModel::forward`] reads back.
pub struct VideoFeatures {
    pub tower: VisionOutput,
    /// [rows_per_video, llm_hidden]: the video's projected rows, when asked for.
    pub projected: Option<Vec<f32>>,
}

impl VisionModel {
    /// Opens `dir` ([`ModelDir::open`]) and loads its tower and projector.
    pub fn open(ctx: &GpuContext, dir: &Path, video_tower: Option<&Path>, format: WeightFormat) -> Result<Self> {
        Self::load(ctx, &ModelDir::open(dir, video_tower)?, format)
    }

    /// Loads the tower and the projector (where there is one) of an opened directory, their
    /// weight matrices in `format`.
    pub fn load(ctx: &GpuContext, dir: &ModelDir, format: WeightFormat) -> Result<Self> {
        let tower = VisionTower::load(&dir.tower_vars(ctx, format)?, dir.vision()?.clone())?;
        let projector = dir.projector().map(|cfg| Projector::load(&dir.vars(ctx, format), *cfg)).transpose()?;
        Ok(Self { layout: dir.layout, tower, projector, fingerprint: dir.fingerprint()? })
    }

    fn projector(&self) -> Result<&Projector> {
        self.projector.as_ref().context("a video tower alone has no projector to make LLM rows with")
    }

    /// Records, after the tower's forward that gave `states`, the videos' rows under `tokens`
    /// and their projection: [clips * rows_per_video, llm_hidden] on the GPU.
    pub fn record_projected(
        &self,
        ctx: &GpuContext,
        rec: &mut Recorder,
        states: &TowerStates,
        tokens: &VideoTokens,
    ) -> Result<GpuBuffer> {
        let projector = self.projector()?;
        let rows = states.clips * tokens.rows_per_video();
        let selected = ctx.scratch(rows * projector.in_width())?;
        tokens.record(rec, &states.hidden, states.clips, &selected)?;
        let tmp = projector.scratch(ctx, rows)?;
        let projected = ctx.scratch(rows * projector.out_width())?;
        projector.record(
            rec,
            Rows::dense(&selected, rows, projector.in_width()),
            &tmp,
            Rows::dense(&projected, rows, projector.out_width()),
        )?;
        Ok(projected)
    }

    /// One video of `frames` frames, host in and host out, in one submit: the tower's
    /// outputs and, given `tokens`, the video's projected rows (for probes and parity
    /// checks; inference keeps the rows on the GPU, `MultimodalModel::encode_videos`).
    pub fn forward(
        &self,
        ctx: &GpuContext,
        pixels: &[f32],
        frames: usize,
        tokens: Option<&VideoTokens>,
    ) -> Result<VideoFeatures> {
        let pixels = self.tower.upload_pixels(ctx, pixels, 1, frames)?;
        let mut rec = Recorder::new(ctx);
        let states = self.tower.record(ctx, &mut rec, &pixels, 1, frames)?;
        let projected = tokens.map(|t| self.record_projected(ctx, &mut rec, &states, t)).transpose()?;
        rec.submit()?;
        let projected = projected.map(|p| ctx.read::<f32>(&p, 0, p.len)).transpose()?;
        Ok(VideoFeatures { tower: states.read(ctx)?, projected })
    }
}

//! A video's LLM input rows from the tower's selected hidden state: frame selection, the
//! CLS policy and average pooling of the patch grid (the video-token budget of
//! `models::video_features`), recorded between the tower and the projector so that the
//! rows never leave the GPU.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        total: u32,
        width: u32,
        rows_per_frame: u32,
        kept: u32,
        frames_per_video: u32,
        grid: u32,
        pool: u32,
        keep_cls: u32,
        /// 1 / pool^2, computed on the host.
        scale: f32,
        _pad0: u32,
        _pad1: u32,
        _pad2: u32,
    }
}

/// One invocation per output value, 64 per workgroup.
pub const VIDEO_ROWS: Kernel = Kernel {
    name: "video_rows",
    sources: &[wgsl!("video_rows.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("hidden", 1), Binding::read("frame_ids", 2), Binding::read_write("rows", 3)],
    entries: &[Entry::linear("video_rows", [64, 1, 1], [64, 1], &["hidden", "frame_ids", "rows"])],
    variants: Variant::ONLY,
};

/// Which rows of tower features [videos * frames_per_video, 1 + grid^2, width] (CLS first,
/// patches row-major) form the videos' rows.
#[derive(Clone, Copy, Debug)]
pub struct VideoRowsLayout<'a> {
    pub videos: usize,
    pub frames_per_video: usize,
    /// The frames kept, as indices into a video's frames, in output order.
    pub frame_ids: &'a [usize],
    /// Patches per side of the square grid.
    pub grid: usize,
    /// Side of the averaging window over the patch grid (1 = none); divides `grid`.
    pub pool: usize,
    pub keep_cls: bool,
    pub width: usize,
}

impl VideoRowsLayout<'_> {
    /// Rows per kept frame: CLS (if kept) + (grid / pool)^2 windows.
    pub fn rows_per_frame(&self) -> usize {
        let side = self.grid / self.pool.max(1);
        self.keep_cls as usize + side * side
    }

    /// Output rows of all videos.
    pub fn rows(&self) -> usize {
        self.videos * self.frame_ids.len() * self.rows_per_frame()
    }
}

/// Records out [videos * kept * rows_per_frame, width] from `hidden`: per video, the kept
/// frames in order; per frame, CLS (if kept) then the pooled patches row-major.
pub fn video_rows(rec: &mut Recorder, layout: &VideoRowsLayout, hidden: &GpuBuffer, out: &GpuBuffer) -> Result<()> {
    let l = layout;
    if l.videos == 0 || l.width == 0 || l.grid == 0 || l.frame_ids.is_empty() {
        bail!(
            "video rows: empty layout ({} videos, {} frames kept, grid {}, width {})",
            l.videos,
            l.frame_ids.len(),
            l.grid,
            l.width
        );
    }
    if l.pool == 0 || !l.grid.is_multiple_of(l.pool) {
        bail!("video rows: the {0} x {0} patch grid is not a whole number of {1} x {1} windows", l.grid, l.pool);
    }
    if let Some(bad) = l.frame_ids.iter().find(|&&f| f >= l.frames_per_video) {
        bail!("video rows: frame {bad} of a video of {} frames", l.frames_per_video);
    }
    let features = l.videos * l.frames_per_video * (1 + l.grid * l.grid) * l.width;
    if hidden.len < features {
        bail!("video rows: the hidden state holds {} values, {features} needed", hidden.len);
    }
    let total = l.rows() * l.width;
    if out.len < total {
        bail!("video rows: the output holds {} values, {total} needed", out.len);
    }
    u32_of(features, "video rows: feature values")?;
    let frame_ids: Vec<u32> = l.frame_ids.iter().map(|&f| f as u32).collect();
    let frame_ids = rec.ctx().upload(&frame_ids)?;
    let params = Params {
        total: u32_of(total, "video rows: output values")?,
        width: u32_of(l.width, "width")?,
        rows_per_frame: u32_of(l.rows_per_frame(), "rows per frame")?,
        kept: u32_of(l.frame_ids.len(), "frames kept")?,
        frames_per_video: u32_of(l.frames_per_video, "frames per video")?,
        grid: u32_of(l.grid, "grid")?,
        pool: u32_of(l.pool, "pool")?,
        keep_cls: l.keep_cls as u32,
        scale: 1.0 / (l.pool * l.pool) as f32,
        ..Default::default()
    };
    rec.dispatch(
        &VIDEO_ROWS,
        "video_rows",
        &params,
        &[("hidden", hidden), ("frame_ids", &frame_ids), ("rows", out)],
        total,
    )
}

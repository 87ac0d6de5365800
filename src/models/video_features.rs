//! From the tower's selected hidden state to the rows that stand for one video in the LLM
//! input, under a video-token budget.
//!
//! Upstream Video-LLaVA feeds every token of every frame (CLS kept): for the 7B model
//! 8 frames x 257 tokens = 2056 rows per video, and RAG-Driver's prompt holds three videos
//! (two retrieved examples and the query), 6168 rows: more than Vicuna's 4096-token context
//! (docs/prompt.md). The budget reduces the rows per video by
//! - dropping CLS (`cls`),
//! - averaging `pool` x `pool` windows of the patch grid (16 x 16 -> 8 x 8 for pool 2, like
//!   `avg_pool2d` with kernel = stride = pool; CLS is never pooled),
//! - keeping fewer frames (`frames`), picked as `floor(linspace(0, T - 1, k))` like the
//!   clip's frame sampling (the tower always sees all T frames: LanguageBind's temporal
//!   attention is built for `num_frames`).
//!
//! Default ([`VideoTokenBudget::default`]): drop CLS, pool 2, all 8 frames = 8 x 64 = 512
//! rows per video for the 7B geometry, 1536 for three videos, which leaves about 2500
//! tokens of RAG-Driver's 4096 for the text (the prompt text of two examples and a query
//! is a few hundred tokens). [`VideoTokenBudget::upstream`] reproduces Video-LLaVA exactly
//! (CLS kept, no pooling, all frames) and is what the reference fixtures use.
//!
//! The rows are made on the GPU, between the tower and the projector
//! ([`VideoTokens::record`], the `video_rows` kernel).

use anyhow::{bail, Result};
use ragdrive_core::sampling::linspace_indices;

use crate::gpu::{GpuBuffer, Recorder};
use crate::kernels::video_rows::{video_rows, VideoRowsLayout};
use crate::models::vision::{ConfigSelect, VisionConfig};

/// Whether a video's rows start with each frame's CLS token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClsPolicy {
    Keep,
    Drop,
    /// As the config's feature selection says (`vision_feature_select_strategy`,
    /// `mm_vision_select_feature`), which upstream applies to images only.
    Config,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VideoTokenBudget {
    pub cls: ClsPolicy,
    /// Side of the average-pooling window over the patch grid (1 = no pooling).
    pub pool: usize,
    /// Frames kept per video (`None` = all).
    pub frames: Option<usize>,
}

impl Default for VideoTokenBudget {
    /// Fits three 7B videos into a 4096 context: drop CLS, pool 2x2, all frames.
    fn default() -> Self {
        Self { cls: ClsPolicy::Drop, pool: 2, frames: None }
    }
}

impl VideoTokenBudget {
    /// Video-LLaVA's own video features: every token of every frame, CLS included.
    pub fn upstream() -> Self {
        Self { cls: ClsPolicy::Keep, pool: 1, frames: None }
    }

    /// Resolves the budget for a tower and a video length.
    pub fn layout(&self, cfg: &VisionConfig, frames_per_video: usize) -> Result<VideoTokens> {
        let grid = cfg.grid();
        if self.pool == 0 || !grid.is_multiple_of(self.pool) {
            bail!(
                "video pooling {}: the {grid} x {grid} patch grid is not a whole number of {0} x {0} windows",
                self.pool
            );
        }
        let kept = self.frames.unwrap_or(frames_per_video);
        if kept == 0 || kept > frames_per_video {
            bail!("video frames {kept}: must be between 1 and the {frames_per_video} frames of a video");
        }
        let keep_cls = match self.cls {
            ClsPolicy::Keep => true,
            ClsPolicy::Drop => false,
            ClsPolicy::Config => cfg.select == ConfigSelect::ClsAndPatches,
        };
        Ok(VideoTokens {
            keep_cls,
            grid,
            pool: self.pool,
            frame_ids: linspace_indices(frames_per_video, kept),
            frames_per_video,
            width: cfg.hidden_size,
        })
    }
}

/// A resolved budget: which rows of [frames, 1 + grid^2, width] features form a video.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VideoTokens {
    keep_cls: bool,
    grid: usize,
    pool: usize,
    frame_ids: Vec<usize>,
    frames_per_video: usize,
    width: usize,
}

impl VideoTokens {
    /// The kernel's view of the budget for `videos` videos.
    fn kernel_layout(&self, videos: usize) -> VideoRowsLayout<'_> {
        VideoRowsLayout {
            videos,
            frames_per_video: self.frames_per_video,
            frame_ids: &self.frame_ids,
            grid: self.grid,
            pool: self.pool,
            keep_cls: self.keep_cls,
            width: self.width,
        }
    }

    /// Rows per kept frame: CLS (if kept) + (grid / pool)^2 pooled patches.
    pub fn rows_per_frame(&self) -> usize {
        self.kernel_layout(1).rows_per_frame()
    }

    /// LLM input rows one video takes.
    pub fn rows_per_video(&self) -> usize {
        self.kernel_layout(1).rows()
    }

    /// The frames kept, as indices into a video's frames.
    pub fn frame_ids(&self) -> &[usize] {
        &self.frame_ids
    }

    /// Records hidden [videos * frames, 1 + grid^2, width] -> out [videos * rows_per_video,
    /// width]: per video, kept frames in order; per frame, CLS (if kept) then the pooled
    /// patches row-major.
    pub fn record(&self, rec: &mut Recorder, hidden: &GpuBuffer, videos: usize, out: &GpuBuffer) -> Result<()> {
        video_rows(rec, &self.kernel_layout(videos), hidden, out)
    }

    /// Fails unless `videos` videos and `text_tokens` text tokens fit a context of
    /// `context` positions.
    pub fn check_context(&self, videos: usize, text_tokens: usize, context: usize) -> Result<()> {
        let video_rows = videos * self.rows_per_video();
        if video_rows + text_tokens > context {
            bail!(
                "the prompt needs {text_tokens} text tokens + {videos} videos x {} rows = {} positions, more than the context of {context}; \
                 shrink the video-token budget (drop CLS, pool 2, fewer frames)",
                self.rows_per_video(),
                video_rows + text_tokens
            );
        }
        Ok(())
    }
}

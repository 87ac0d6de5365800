//! From the tower's selected hidden state to the rows that stand for one video in the LLM
//! input, under a video-token budget.
//!
//! Upstream Video-LLaVA feeds every token of every frame (CLS kept): for the 7B model
//! 8 frames x 257 tokens = 2056 rows per video, and RAG-Driver's prompt holds three videos
//! (two retrieved examples and the query), 6168 rows: more than Vicuna's 4096-token context
//! (REFERENCE.md section 5). The budget reduces the rows per video by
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

use anyhow::{bail, Result};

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
            frame_ids: linspace_floor(frames_per_video, kept),
            frames_per_video,
            width: cfg.hidden_size,
        })
    }
}

/// `floor(linspace(0, n - 1, k))`, computed as numpy does for these sizes.
fn linspace_floor(n: usize, k: usize) -> Vec<usize> {
    if k == 1 {
        return vec![0];
    }
    (0..k).map(|i| ((i as f64) * (n - 1) as f64 / (k - 1) as f64).floor() as usize).collect()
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
    /// Rows per kept frame: CLS (if kept) + (grid / pool)^2 pooled patches.
    pub fn rows_per_frame(&self) -> usize {
        let side = self.grid / self.pool;
        self.keep_cls as usize + side * side
    }

    /// LLM input rows one video takes.
    pub fn rows_per_video(&self) -> usize {
        self.frame_ids.len() * self.rows_per_frame()
    }

    /// The frames kept, as indices into a video's frames.
    pub fn frame_ids(&self) -> &[usize] {
        &self.frame_ids
    }

    /// hidden [videos * frames, 1 + grid^2, width] -> [videos * rows_per_video, width]:
    /// per video, kept frames in order; per frame, CLS (if kept) then the pooled patches
    /// row-major.
    pub fn select(&self, hidden: &[f32], videos: usize) -> Result<Vec<f32>> {
        let (g, p, d) = (self.grid, self.pool, self.width);
        let tokens = 1 + g * g;
        let frame_len = tokens * d;
        if hidden.len() != videos * self.frames_per_video * frame_len {
            bail!(
                "video features: {} values, expected {videos} videos x {} frames x {tokens} tokens x {d}",
                hidden.len(),
                self.frames_per_video
            );
        }
        let mut out = Vec::with_capacity(videos * self.rows_per_video() * d);
        let scale = 1.0 / (p * p) as f32;
        for video in hidden.chunks_exact(self.frames_per_video * frame_len) {
            for &f in &self.frame_ids {
                let frame = &video[f * frame_len..(f + 1) * frame_len];
                if self.keep_cls {
                    out.extend_from_slice(&frame[..d]);
                }
                let patch = |y: usize, x: usize| &frame[(1 + y * g + x) * d..(2 + y * g + x) * d];
                for wy in 0..g / p {
                    for wx in 0..g / p {
                        let mut acc = vec![0.0f32; d];
                        for y in wy * p..(wy + 1) * p {
                            for x in wx * p..(wx + 1) * p {
                                for (a, v) in acc.iter_mut().zip(patch(y, x)) {
                                    *a += v;
                                }
                            }
                        }
                        out.extend(acc.iter().map(|a| a * scale));
                    }
                }
            }
        }
        Ok(out)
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

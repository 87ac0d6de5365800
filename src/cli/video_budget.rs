//! `--video-cls`, `--video-pool`, `--video-frames`: the video-token budget on the command
//! line (see `models::video_features` for what each does and why the defaults fit
//! RAG-Driver's 4096-token context).

use crate::models::video_features::{ClsPolicy, VideoTokenBudget};

#[derive(clap::Args, Debug, Clone)]
pub struct VideoBudgetArgs {
    /// Each frame's CLS row in a video's LLM rows: keep, drop, or as the config's feature
    /// selection says. `--video-cls keep --video-pool 1` is upstream Video-LLaVA.
    #[arg(long, value_enum, default_value_t = VideoTokenBudget::default().cls)]
    pub video_cls: ClsPolicy,
    /// Average-pool the patch grid in N x N windows (1 = no pooling); N must divide the grid.
    #[arg(long, default_value_t = VideoTokenBudget::default().pool)]
    pub video_pool: usize,
    /// Keep this many frames per video, picked as floor(linspace(0, T - 1, N)) [default: all].
    #[arg(long)]
    pub video_frames: Option<usize>,
}

impl Default for VideoBudgetArgs {
    /// The flags' defaults: [`VideoTokenBudget::default`].
    fn default() -> Self {
        let b = VideoTokenBudget::default();
        Self { video_cls: b.cls, video_pool: b.pool, video_frames: b.frames }
    }
}

impl VideoBudgetArgs {
    pub fn budget(&self) -> VideoTokenBudget {
        VideoTokenBudget { cls: self.video_cls, pool: self.video_pool, frames: self.video_frames }
    }
}

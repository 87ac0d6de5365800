//! Command-line front ends of the library modules, wired into the binary by `src/main.rs`:
//! - `ragdrive probe vision` = [`probe_vision::run`] with [`probe_vision::ProbeVisionArgs`]
//!   (`--model DIR`, one of `--pixels FILE` / `--frames DIR|FILE...` / `--video MP4`,
//!   `--out FILE`, `--video-tower DIR`, `--weights f32|f16`, and the video-token budget
//!   flags of [`video_budget::VideoBudgetArgs`]: `--video-cls keep|drop|config`,
//!   `--video-pool N`, `--video-frames N`, which any command that builds prompts with
//!   videos should flatten in too).

pub mod probe_vision;
pub mod video_budget;

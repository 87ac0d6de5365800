//! The retriever's input row of a clip: its pooled video embedding followed by the 28
//! observed signal values (docs/retrieval.md).

use anyhow::{bail, Result};
use ragdrive_core::signals::{Signals, KEY_LEN};
use ragdrive_data::frames::PreprocessedClip;

use crate::gpu::GpuContext;
use crate::models::vision::VisionTower;

/// Values of the signal half of a retrieval input (4 series x 7 observed values).
pub const SIGNAL_KEY_LEN: usize = KEY_LEN;

/// Most clips [`pooled_embeddings`] puts into one tower forward by default.
const DEFAULT_CLIPS_PER_FORWARD: usize = 8;

/// The retriever's input row for one clip: the pooled video embedding, then the 28 key
/// values of docs/retrieval.md (speed x7, curvature x7, acceleration x7, course x7).
pub fn retrieval_input(pooled: &[f32], signals: &Signals) -> Vec<f32> {
    let mut row = Vec::with_capacity(pooled.len() + SIGNAL_KEY_LEN);
    row.extend_from_slice(pooled);
    row.extend_from_slice(&signals.key28());
    row
}

/// Clips one tower forward takes: `limit` (default [`DEFAULT_CLIPS_PER_FORWARD`]), fewer
/// when the largest activation buffer of that many clips (the MLP hidden
/// [frames x tokens, intermediate]) would exceed the adapter's binding limit.
pub fn clips_per_forward(ctx: &GpuContext, tower: &VisionTower, limit: Option<usize>) -> usize {
    let cfg = &tower.cfg;
    let frames = cfg.frames_per_video();
    let widest = cfg.intermediate_size.max(cfg.hidden_size).max(cfg.num_channels * cfg.patch_size * cfg.patch_size);
    let per_clip = (frames * cfg.tokens() * widest * 4) as u64;
    let fit = (ctx.max_binding_bytes() / per_clip.max(1)) as usize;
    limit.unwrap_or(DEFAULT_CLIPS_PER_FORWARD).clamp(1, fit.max(1))
}

/// Pooled video embeddings [clips.len(), width] of preprocessed clips (all with the
/// tower's frame count), `per_forward` clips per tower forward.
pub fn pooled_embeddings(
    ctx: &GpuContext,
    tower: &VisionTower,
    clips: &[&PreprocessedClip],
    per_forward: usize,
) -> Result<Vec<f32>> {
    tower.cfg.check_rgb()?;
    let width = tower.cfg.hidden_size;
    let mut out = Vec::with_capacity(clips.len() * width);
    for batch in clips.chunks(per_forward.max(1)) {
        let frames = batch[0].num_frames();
        if let Some(bad) = batch.iter().find(|c| c.num_frames() != frames || c.size() != tower.cfg.image_size) {
            bail!(
                "clip of {} frames of {} px given to a tower batch of {frames} frames of {} px",
                bad.num_frames(),
                bad.size(),
                tower.cfg.image_size
            );
        }
        let mut pixels = Vec::with_capacity(batch.len() * frames * 3 * tower.cfg.image_size * tower.cfg.image_size);
        for clip in batch {
            pixels.extend(clip.normalised());
        }
        out.extend(tower.pooled_clips(ctx, &pixels, batch.len(), frames)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retrieval_input_is_pooled_then_key28() {
        let signals = Signals {
            speed: [1., 2., 3., 4., 5., 6., 7., 8.],
            curvature: [0.1; 8],
            acceleration: [-1.; 8],
            course: [0., 1., 2., 3., 4., 5., 6., 99.],
        };
        let row = retrieval_input(&[0.5, -0.5], &signals);
        assert_eq!(row.len(), 2 + 28);
        assert_eq!(&row[..2], &[0.5, -0.5]);
        assert_eq!(&row[2..9], &[1., 2., 3., 4., 5., 6., 7.]);
        assert_eq!(row[9], 0.1);
        assert_eq!(row[16], -1.);
        assert_eq!(&row[23..], &[0., 1., 2., 3., 4., 5., 6.]);
    }
}

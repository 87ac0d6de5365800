//! Retriever training on the GPU: triplet margin loss with Adam, triplets mined by TF-IDF
//! similarity of `action + " " + justification` (docs/retrieval.md).
//!
//! - [`network::TrainableRetriever`]: one step = forward (keeping activations), loss,
//!   backward and Adam in one submission; [`network::LossOn`] chooses whether the loss
//!   sees the normalised embedding (default) or the raw MLP output (RAG-Driver's code).
//! - [`train`]: the loop. Deterministic for a seed: the held-out split, the initial
//!   weights (PyTorch's default `nn.Linear` init: weight and bias uniform in
//!   +-1/sqrt(fan_in); LayerNorm 1 and 0), the anchor order and the positive/negative
//!   picks all come from one [`SplitMix64`]; the GPU kernels use no atomics.
//! - `epochs: 0` returns the initial weights unchanged: exactly the weights a run with
//!   the same data, seed and options starts from (the untrained baseline).
//! - Held-out loss: triplets mined inside the held-out part (its own TF-IDF fit), with a
//!   positive and negative drawn once, evaluated after every epoch.

pub mod data;
pub mod network;
pub mod triplets;

use anyhow::{bail, Result};

use super::config::RetrieverConfig;
use super::params::RetrieverParams;
use crate::gpu::GpuContext;
use crate::kernels::train::adam::Adam;
use crate::progress::Progress;
use data::TrainingSet;
use network::{Objective, TrainableRetriever};
use ragdrive_core::rng::SplitMix64;
use triplets::{gather, mine_subset, sample_epoch, split, Candidates, Triplet};

/// Everything a training run needs besides the data.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub epochs: usize,
    /// Triplets per step (RAG-Driver: 128).
    pub batch: usize,
    pub adam: Adam,
    pub objective: Objective,
    /// Output widths of the Linear layers.
    pub dims: Vec<usize>,
    pub layer_norm: bool,
    /// Trailing signal values of each input row (28: speed, curvature, acceleration,
    /// course x 7); the rest is the video embedding.
    pub signal_dim: usize,
    /// Fraction of samples held out for the held-out loss (0: none).
    pub holdout: f64,
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch: 128,
            adam: Adam::default(),
            objective: Objective::default(),
            dims: vec![2048, 4096, 2048, 4096, 8192],
            layer_norm: true,
            signal_dim: 28,
            holdout: 0.1,
            seed: 0,
        }
    }
}

/// Mean losses of one epoch.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpochReport {
    pub epoch: usize,
    pub train_loss: f64,
    pub held_out_loss: Option<f64>,
}

pub struct TrainOutcome {
    pub params: RetrieverParams,
    pub epochs: Vec<EpochReport>,
    /// Anchors with at least one positive and one negative, per part.
    pub train_anchors: usize,
    pub held_out_anchors: usize,
}

/// PyTorch's default initialisation of the layout (see the module doc).
pub fn init_params(config: &RetrieverConfig, rng: &mut SplitMix64) -> Result<RetrieverParams> {
    RetrieverParams::from_fn(config, |spec| {
        Ok(if spec.name == "norm.weight" {
            vec![1.0; spec.len()]
        } else if spec.name == "norm.bias" {
            vec![0.0; spec.len()]
        } else {
            let layer: usize = spec.name.split('.').nth(1).and_then(|i| i.parse().ok()).expect("layers.{i}.* names");
            let bound = 1.0 / (config.layer_input_dim(layer) as f64).sqrt();
            (0..spec.len()).map(|_| ((rng.uniform() * 2.0 - 1.0) * bound) as f32).collect()
        })
    })
}

fn options_config(set: &TrainingSet, options: &TrainOptions) -> Result<RetrieverConfig> {
    if set.input_dim <= options.signal_dim {
        bail!("input rows have {} values, not more than the {} signal values", set.input_dim, options.signal_dim);
    }
    if options.batch == 0 {
        bail!("--batch must be positive");
    }
    if !(0.0..1.0).contains(&options.holdout) {
        bail!("--holdout must be in [0, 1), got {}", options.holdout);
    }
    if !(options.adam.lr.is_finite() && options.adam.lr > 0.0) {
        bail!("--lr must be a positive number, got {}", options.adam.lr);
    }
    if !(options.objective.margin.is_finite() && options.objective.margin >= 0.0) {
        bail!("--margin must be a non-negative number, got {}", options.objective.margin);
    }
    let config = RetrieverConfig::with_dims(
        set.input_dim - options.signal_dim,
        options.signal_dim,
        options.dims.clone(),
        options.layer_norm,
    );
    config.validate()?;
    Ok(config)
}

fn held_out_loss(
    net: &TrainableRetriever,
    set: &TrainingSet,
    triplets: &[Triplet],
    batch: usize,
) -> Result<Option<f64>> {
    if triplets.is_empty() {
        return Ok(None);
    }
    let mut total = 0.0;
    for chunk in triplets.chunks(batch) {
        total += net.loss(&gather(set, chunk))? * chunk.len() as f64;
    }
    Ok(Some(total / triplets.len() as f64))
}

/// Trains a new retriever on `set`, reporting two jobs to `progress`: `mining` (samples
/// mined) and `training` (steps, with the epoch and the running loss), and a note per epoch
/// with its losses.
pub fn train(
    ctx: &GpuContext,
    set: &TrainingSet,
    options: &TrainOptions,
    progress: &dyn Progress,
) -> Result<TrainOutcome> {
    let config = options_config(set, options)?;
    let mut rng = SplitMix64::new(options.seed);
    let (train_ids, held_ids) = split(set.len(), options.holdout, &mut rng);
    progress.start("mining", set.len() as u64);
    let train_candidates = mine_subset(set, &train_ids, progress);
    let held_candidates: Vec<Candidates> =
        if held_ids.is_empty() { Vec::new() } else { mine_subset(set, &held_ids, progress) };
    progress.finish();
    let untrained = options.epochs == 0;
    if train_candidates.is_empty() && !untrained {
        bail!("no training anchor has both a positive and a negative among {} training samples (TF-IDF bands of RAG-Driver need more, or more varied, texts)", train_ids.len());
    }
    if !held_ids.is_empty() && held_candidates.is_empty() && !untrained {
        bail!("no held-out anchor has both a positive and a negative among {} held-out samples; use more data, a larger --holdout, or --holdout 0", held_ids.len());
    }
    let held_triplets = sample_epoch(&held_candidates, &mut rng);
    let initial = init_params(&config, &mut rng)?;
    if untrained {
        // The weights a run with this seed and data starts from (the "before training"
        // baseline).
        return Ok(TrainOutcome {
            params: initial,
            epochs: Vec::new(),
            train_anchors: train_candidates.len(),
            held_out_anchors: held_candidates.len(),
        });
    }
    let mut net = TrainableRetriever::new(ctx, &initial, options.objective, options.adam)?;
    let steps_per_epoch = train_candidates.len().div_ceil(options.batch);
    progress.start("training", (steps_per_epoch * options.epochs) as u64);
    let mut reports = Vec::with_capacity(options.epochs);
    for epoch in 1..=options.epochs {
        let triplets = sample_epoch(&train_candidates, &mut rng);
        let mut total = 0.0;
        for (k, chunk) in triplets.chunks(options.batch).enumerate() {
            let loss = net.step(&gather(set, chunk))?;
            if !loss.is_finite() {
                bail!("the loss became {loss} at epoch {epoch}, step {}; try a smaller --lr", k + 1);
            }
            total += loss * chunk.len() as f64;
            progress.advance(1, &format!("epoch {epoch}/{} loss {loss:.4}", options.epochs));
        }
        let report = EpochReport {
            epoch,
            train_loss: total / triplets.len() as f64,
            held_out_loss: held_out_loss(&net, set, &held_triplets, options.batch)?,
        };
        progress.note(&match report.held_out_loss {
            Some(h) => format!("epoch {epoch}: train loss {:.5}, held-out loss {h:.5}", report.train_loss),
            None => format!("epoch {epoch}: train loss {:.5}", report.train_loss),
        });
        reports.push(report);
    }
    progress.finish();
    Ok(TrainOutcome {
        params: net.params()?,
        epochs: reports,
        train_anchors: train_candidates.len(),
        held_out_anchors: held_candidates.len(),
    })
}

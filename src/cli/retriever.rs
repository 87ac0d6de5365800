//! `ragdrive retriever embed` and `ragdrive retriever train`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{ArgGroup, Args, Subcommand, ValueEnum};
use ragdrive::gpu::GpuContext;
use ragdrive::kernels::train::adam::Adam;
use ragdrive::models::retriever::io::read_matrix;
use ragdrive::models::retriever::train::data::TrainingSet;
use ragdrive::models::retriever::train::network::{LossOn, Objective};
use ragdrive::models::retriever::train::{train, TrainOptions};
use ragdrive::models::retriever::Retriever;
use ragdrive::pipeline::encoder::{training_set_from_manifest, EncoderOptions};
use ragdrive::pipeline::memory_ops::reembed;
use ragdrive::weights::write_f32_tensors;
use ragdrive_core::errln;

use super::args::{ClipsPerForwardArgs, VideoTowerArgs, WeightsArgs};
use super::print::print_reembedded;
use super::progress::Bars;

/// Which output the triplet loss sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LossArg {
    /// The L2-normalised embedding (the retriever's output, compared by cosine at
    /// retrieval time): the default.
    Normalised,
    /// The last Linear layer's output before normalisation, as RAG-Driver's
    /// `retrieval/train.py` does (its `MLP.forward` feeds the raw output to the loss).
    Raw,
}

impl From<LossArg> for LossOn {
    fn from(l: LossArg) -> Self {
        match l {
            LossArg::Normalised => LossOn::Normalised,
            LossArg::Raw => LossOn::Raw,
        }
    }
}

#[derive(Subcommand, Debug)]
pub enum RetrieverCommand {
    /// Embed retriever input rows into unit hybrid embeddings.
    Embed(EmbedArgs),
    /// Train a retriever with triplet loss on the GPU.
    Train(TrainArgs),
}

/// `ragdrive retriever embed`: f32 `input` [N, video_dim + signal_dim] -> f32 `embedding` [N, D].
#[derive(Args, Debug)]
pub struct EmbedArgs {
    /// Retriever directory (retriever.json + retriever.safetensors).
    #[arg(long)]
    pub retriever: PathBuf,
    /// safetensors file with tensor `input` [N, video_dim + signal_dim] (f32, f16 or bf16).
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors file with tensor `embedding` [N, D] (written atomically).
    #[arg(long)]
    pub out: PathBuf,
}

/// `ragdrive retriever train`.
#[derive(Args, Debug)]
#[command(group(ArgGroup::new("source").required(true).args(["memory", "inputs", "data"])))]
pub struct TrainArgs {
    /// Memory database: its entries' retriever inputs and action/justification texts.
    #[arg(long)]
    pub memory: Option<PathBuf>,
    /// safetensors file with tensor `input` [N, video_dim + 28]; needs --texts.
    #[arg(long, requires = "texts")]
    pub inputs: Option<PathBuf>,
    /// JSON array of N {"action", "justification"} objects, in --inputs row order.
    #[arg(long, requires = "inputs")]
    pub texts: Option<PathBuf>,
    /// Clip manifest (JSONL, every clip with action and justification): the inputs are
    /// computed with the video tower of --model.
    #[arg(long, requires = "model")]
    pub data: Option<PathBuf>,
    /// Model directory whose video tower encodes the clips of --data.
    #[arg(long, requires = "data")]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub weights: WeightsArgs,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
    #[command(flatten)]
    pub per_forward: ClipsPerForwardArgs,
    /// With --memory: re-embed that memory with the trained retriever afterwards
    /// (`ragdrive memory reembed`).
    #[arg(long, requires = "memory")]
    pub reembed: bool,
    /// Output retriever directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Epochs; 0 writes the initial weights (seeded PyTorch-style init) untrained, exactly
    /// the weights a run with the same data, seed and options starts from.
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// Triplets per step.
    #[arg(long, default_value_t = 128)]
    pub batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Triplet margin (RAG-Driver's code: 1.0; the paper says 0.5).
    #[arg(long, default_value_t = 1.0)]
    pub margin: f32,
    /// Output widths of the Linear layers.
    #[arg(long, value_delimiter = ',', default_value = "2048,4096,2048,4096,8192")]
    pub dims: Vec<usize>,
    /// Leave out the input LayerNorm.
    #[arg(long)]
    pub no_layer_norm: bool,
    /// Which output the loss sees: the normalised embedding, or the raw MLP output as in
    /// RAG-Driver's train.py.
    #[arg(long, value_enum, default_value_t = LossArg::Normalised)]
    pub loss_on: LossArg,
    /// Fraction of samples held out for the held-out loss (0 for none).
    #[arg(long, default_value_t = 0.1)]
    pub holdout: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(command: &RetrieverCommand, adapter: Option<&str>) -> Result<()> {
    match command {
        RetrieverCommand::Embed(args) => run_embed(args, adapter),
        RetrieverCommand::Train(args) => run_train(args, adapter),
    }
}

fn run_embed(args: &EmbedArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let retriever = Retriever::load(&ctx, &args.retriever)?;
    let (input, n, width) = read_matrix(&args.input, "input")?;
    if width != retriever.config.input_dim() {
        bail!(
            "{}: tensor `input` has {width} columns, the retriever takes video_dim + signal_dim = {}",
            args.input.display(),
            retriever.config.input_dim()
        );
    }
    let embedding = retriever.embed(&ctx, &input, n).with_context(|| format!("embedding {}", args.input.display()))?;
    write_f32_tensors(&args.out, &[("embedding", vec![n, retriever.config.output_dim()], &embedding)])?;
    errln!("embedded {n} rows -> {} [{n}, {}]", args.out.display(), retriever.config.output_dim());
    Ok(())
}

fn run_train(args: &TrainArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let bars = Bars::shown_if(!args.quiet);
    let set = match (&args.memory, &args.inputs, &args.texts, &args.data, &args.model) {
        (Some(memory), ..) => TrainingSet::from_memory(memory)?,
        (None, Some(inputs), Some(texts), ..) => TrainingSet::from_files(inputs, texts)?,
        (.., Some(data), Some(model)) => {
            let options = EncoderOptions {
                video_tower: args.tower.video_tower.clone(),
                weights: args.weights.format(),
                clips_per_forward: args.per_forward.clips_per_forward,
            };
            training_set_from_manifest(&ctx, data, model, &options, &bars)?
        }
        _ => bail!("give --memory, --inputs with --texts, or --data with --model"),
    };
    let options = TrainOptions {
        epochs: args.epochs,
        batch: args.batch,
        adam: Adam { lr: args.lr, ..Adam::default() },
        objective: Objective { margin: args.margin, loss_on: args.loss_on.into() },
        dims: args.dims.clone(),
        layer_norm: !args.no_layer_norm,
        holdout: args.holdout,
        seed: args.seed,
        ..TrainOptions::default()
    };
    errln!("training on {} samples of {} values on {}", set.len(), set.input_dim, ctx.describe());
    let outcome = train(&ctx, &set, &options, &Bars::shown_if(!args.quiet))?;
    outcome.params.save(&args.out)?;
    match outcome.epochs.last() {
        Some(last) => errln!(
            "{} train anchors, {} held-out anchors; final train loss {:.5}{}; saved {}",
            outcome.train_anchors,
            outcome.held_out_anchors,
            last.train_loss,
            last.held_out_loss.map(|h| format!(", held-out loss {h:.5}")).unwrap_or_default(),
            args.out.display()
        ),
        None => {
            errln!("--epochs 0: saved the untrained initial weights (seed {}) to {}", args.seed, args.out.display())
        }
    }
    if let Some(memory) = &args.memory {
        if args.reembed {
            let done = reembed(&ctx, memory, &args.out, &bars)?;
            print_reembedded(memory, &args.out, &done);
        } else {
            errln!(
                "the embeddings of {} still come from its old retriever; to search with this one: ragdrive memory reembed --memory {} --retriever {}",
                memory.display(),
                memory.display(),
                args.out.display()
            );
        }
    }
    Ok(())
}

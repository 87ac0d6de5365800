//! `ragdrive retriever embed` and `ragdrive retriever train`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{ArgGroup, Args, Subcommand};

use crate::cli::memory::{ClipEncoder, EncoderArgs, ManifestClips};
use crate::cli::progress::Bars;
use crate::gpu::GpuContext;
use crate::kernels::train::adam::Adam;
use crate::models::retriever::io::read_matrix;
use crate::models::retriever::train::data::TrainingSet;
use crate::models::retriever::train::network::{LossOn, Objective};
use crate::models::retriever::train::{train, TrainOptions};
use crate::models::retriever::Retriever;
use crate::retrieval::SIGNAL_KEY_LEN;
use crate::weights::write_f32_tensors;
use ragdrive_memory::tfidf::sample_text;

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
    pub encoder: EncoderArgs,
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
    #[arg(long, value_enum, default_value_t = LossOn::Normalised)]
    pub loss_on: LossOn,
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

pub fn run_embed(args: &EmbedArgs, adapter: Option<&str>) -> Result<()> {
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
    eprintln!("embedded {n} rows -> {} [{n}, {}]", args.out.display(), retriever.config.output_dim());
    Ok(())
}

/// Training samples from a clip manifest: retriever inputs computed with the tower of
/// `model`, texts from each clip's action and justification.
pub fn training_set_from_manifest(
    ctx: &GpuContext,
    data: &Path,
    model: &Path,
    encoder: &EncoderArgs,
    show_progress: bool,
) -> Result<TrainingSet> {
    let m = ManifestClips::read_explained(data)?;
    let encoder = ClipEncoder::open(ctx, model, encoder)?;
    let inputs = encoder.manifest_inputs(ctx, &m, show_progress)?;
    let texts = m
        .clips
        .iter()
        .map(|c| sample_text(c.action.as_deref().unwrap_or_default(), c.justification.as_deref().unwrap_or_default()))
        .collect();
    TrainingSet::new(inputs, encoder.video_dim() + SIGNAL_KEY_LEN, texts).with_context(|| format!("{}", data.display()))
}

pub fn run_train(args: &TrainArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let set = match (&args.memory, &args.inputs, &args.texts, &args.data, &args.model) {
        (Some(memory), ..) => TrainingSet::from_memory(memory)?,
        (None, Some(inputs), Some(texts), ..) => TrainingSet::from_files(inputs, texts)?,
        (.., Some(data), Some(model)) => training_set_from_manifest(&ctx, data, model, &args.encoder, !args.quiet)?,
        _ => bail!("give --memory, --inputs with --texts, or --data with --model"),
    };
    let options = TrainOptions {
        epochs: args.epochs,
        batch: args.batch,
        adam: Adam { lr: args.lr, ..Adam::default() },
        objective: Objective { margin: args.margin, loss_on: args.loss_on },
        dims: args.dims.clone(),
        layer_norm: !args.no_layer_norm,
        holdout: args.holdout,
        seed: args.seed,
        ..TrainOptions::default()
    };
    eprintln!("training on {} samples of {} values on {}", set.len(), set.input_dim, ctx.describe());
    let outcome = train(&ctx, &set, &options, &Bars::shown_if(!args.quiet))?;
    outcome.params.save(&args.out)?;
    match outcome.epochs.last() {
        Some(last) => eprintln!(
            "{} train anchors, {} held-out anchors; final train loss {:.5}{}; saved {}",
            outcome.train_anchors,
            outcome.held_out_anchors,
            last.train_loss,
            last.held_out_loss.map(|h| format!(", held-out loss {h:.5}")).unwrap_or_default(),
            args.out.display()
        ),
        None => {
            eprintln!("--epochs 0: saved the untrained initial weights (seed {}) to {}", args.seed, args.out.display())
        }
    }
    if let Some(memory) = &args.memory {
        if args.reembed {
            crate::cli::memory::reembed(&ctx, memory, &args.out)?;
        } else {
            eprintln!(
                "the embeddings of {} still come from its old retriever; to search with this one: ragdrive memory reembed --memory {} --retriever {}",
                memory.display(),
                memory.display(),
                args.out.display()
            );
        }
    }
    Ok(())
}

//! `ragdrive memory build | add | search | reembed | neighbours` (`info` is
//! `ragdrive_memory::cli::run_info`): the flags, the calls into
//! `ragdrive::pipeline::{memory_ops, neighbours}` and what they print.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::encoder::EncoderOptions;
use ragdrive::pipeline::memory_ops::{self, AddOptions, BuildOptions, SearchOptions, SearchQuery};
use ragdrive::pipeline::neighbours::{neighbours, EntryKinds};
use ragdrive_core::{errln, outln};
use ragdrive_memory::cli::{print_search_hits, AddArgs, BuildArgs, SearchArgs};
use ragdrive_memory::Memory;

use super::args::{ClipsPerForwardArgs, KeyArgs, MemorySourcesArgs, VideoTowerArgs, WeightsArgs};
use super::print::print_reembedded;
use super::progress::Bars;

/// `ragdrive memory build`.
#[derive(Args, Debug)]
pub struct BuildCmd {
    #[command(flatten)]
    pub args: BuildArgs,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
    #[command(flatten)]
    pub weights: WeightsArgs,
    #[command(flatten)]
    pub per_forward: ClipsPerForwardArgs,
}

/// `ragdrive memory add`.
#[derive(Args, Debug)]
pub struct AddCmd {
    #[command(flatten)]
    pub args: AddArgs,
    #[command(flatten)]
    pub sources: MemorySourcesArgs,
    #[command(flatten)]
    pub per_forward: ClipsPerForwardArgs,
}

/// `ragdrive memory search`.
#[derive(Args, Debug)]
pub struct SearchCmd {
    #[command(flatten)]
    pub args: SearchArgs,
    #[command(flatten)]
    pub key: KeyArgs,
    /// For --clip: the model and (hybrid key) the retriever.
    #[command(flatten)]
    pub sources: MemorySourcesArgs,
    #[command(flatten)]
    pub per_forward: ClipsPerForwardArgs,
}

/// `ragdrive memory reembed`.
#[derive(Args, Debug)]
pub struct ReembedArgs {
    #[arg(long)]
    pub memory: PathBuf,
    /// The (retrained) retriever directory; its input width must be the memory's.
    #[arg(long)]
    pub retriever: PathBuf,
}

/// `ragdrive memory neighbours`.
#[derive(Args, Debug)]
pub struct NeighboursArgs {
    #[arg(long)]
    pub memory: PathBuf,
    #[command(flatten)]
    pub key: KeyArgs,
    /// Neighbours per entry.
    #[arg(short, long, default_value_t = 2)]
    pub k: usize,
    /// Manifest whose `kind` fields (matched by id) give the entries' kinds (default: the
    /// coarse action classes of `memory info`).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run_build(cmd: &BuildCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let ctx = GpuContext::new(adapter)?;
    let options = BuildOptions {
        model: args.model.clone(),
        retriever: args.retriever.clone(),
        data: args.data.clone(),
        out: args.out.clone(),
        encoder: EncoderOptions {
            video_tower: cmd.tower.video_tower.clone(),
            weights: cmd.weights.format(),
            clips_per_forward: cmd.per_forward.clips_per_forward,
        },
    };
    let built = memory_ops::build(&ctx, &options, &Bars::new(0))?;
    let p = &built.preprocess;
    errln!(
        "built {} with {} entries ({} clips per tower forward, {} x {}x{} frames, embeddings {}, tower weights {:?}) on {}",
        args.out.display(),
        built.entries,
        built.per_forward,
        p.num_frames,
        p.size,
        p.size,
        built.embedding_dim,
        built.weights,
        ctx.describe()
    );
    Ok(())
}

pub fn run_add(cmd: &AddCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let mut memory = Memory::open(&args.memory)?;
    let ctx = GpuContext::new(adapter)?;
    let options = AddOptions {
        data: args.data.clone(),
        replace: args.replace,
        sources: cmd.sources.sources(),
        clips_per_forward: cmd.per_forward.clips_per_forward,
        wait: args.wait,
    };
    let before = memory.len();
    let summary = memory_ops::add(&ctx, &mut memory, &options, &Bars::new(0))?;
    errln!(
        "{}: {} added, {} replaced ({} -> {} entries)",
        args.memory.display(),
        summary.added,
        summary.replaced,
        before,
        memory.len()
    );
    Ok(())
}

pub fn run_search(cmd: &SearchCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let query = match (&args.id, &args.clip) {
        (Some(id), _) => SearchQuery::Id(id.clone()),
        (None, Some(path)) => SearchQuery::Clip(path.clone()),
        (None, None) => anyhow::bail!("give --id or --clip"),
    };
    let memory = Memory::open(&args.memory)?;
    let ctx = GpuContext::new(adapter)?;
    let options = SearchOptions {
        query,
        k: args.k,
        key: cmd.key.key(),
        sources: cmd.sources.sources(),
        clips_per_forward: cmd.per_forward.clips_per_forward,
    };
    let hits = memory_ops::search(&ctx, &memory, &options)?;
    print_search_hits(&memory, &hits, args.json)
}

pub fn run_reembed(args: &ReembedArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let done = memory_ops::reembed(&ctx, &args.memory, &args.retriever, &Bars::new(0))?;
    print_reembedded(&args.memory, &args.retriever, &done);
    Ok(())
}

pub fn run_neighbours(args: &NeighboursArgs, adapter: Option<&str>) -> Result<()> {
    let memory = Memory::open(&args.memory)?;
    let kinds = EntryKinds::of(&memory, args.data.as_deref())?;
    let ctx = GpuContext::new(adapter)?;
    let report = neighbours(&ctx, &memory, args.key.key(), args.k, &kinds)?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        outln!(
            "{} key, top-{} neighbours (leave-one-out) of {} entries, kinds from {}",
            report.key,
            report.k,
            report.entries,
            report.kinds_from
        );
        outln!("same-kind fraction  {:.4} ({}/{})", report.fraction, report.same_kind, report.neighbours);
        outln!("  {:<14} {:>7} {:>9}", "kind", "queries", "same-kind");
        for (kind, s) in &report.per_kind {
            outln!("  {kind:<14} {:>7} {:>9.4}", s.queries, s.fraction);
        }
    }
    Ok(())
}

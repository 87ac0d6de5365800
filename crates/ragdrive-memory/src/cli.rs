//! Command-line types of `ragdrive memory ...`. `info` runs here; `build`, `add` and
//! `search` need the engine (video tower, retriever, GPU top-k) and are run by the
//! `ragdrive` binary with these argument types.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use ragdrive_core::outln;
use ragdrive_core::progress::Progress;
use serde::Serialize;

use crate::action_kind::classify;
use crate::cache::VideoCache;
use crate::manifest::MemoryHeader;
use crate::store::{DiskUsage, Memory};
use ragdrive_core::Hit;

#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Model directory (video tower + projector).
    #[arg(long)]
    pub model: PathBuf,
    /// Retriever directory.
    #[arg(long)]
    pub retriever: PathBuf,
    /// Data manifest (JSON lines).
    #[arg(long)]
    pub data: PathBuf,
    /// Memory directory to create (must be missing or empty).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct AddArgs {
    #[arg(long)]
    pub memory: PathBuf,
    /// Data manifest (JSON lines) of the entries to add.
    #[arg(long)]
    pub data: PathBuf,
    /// Replace entries whose id is already in the memory (default: refuse).
    #[arg(long)]
    pub replace: bool,
    /// If another writer holds the memory's lock, wait up to SECONDS for it (and add on
    /// top of what it commits) instead of failing at once (`Memory::begin_append_waiting`).
    #[arg(long, value_name = "SECONDS", value_parser = parse_wait)]
    pub wait: Option<Duration>,
}

/// `--wait SECONDS`: a non-negative number of seconds, at most a day.
fn parse_wait(text: &str) -> Result<Duration, String> {
    const MAX_WAIT_S: f64 = 86_400.0;
    match text.parse::<f64>() {
        Ok(s) if (0.0..=MAX_WAIT_S).contains(&s) => Ok(Duration::from_secs_f64(s)),
        _ => Err(format!("expected seconds between 0 and {MAX_WAIT_S}, got {text:?}")),
    }
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("query").required(true).args(["clip", "id"])))]
pub struct SearchArgs {
    #[arg(long)]
    pub memory: PathBuf,
    /// Query clip (JSON).
    #[arg(long)]
    pub clip: Option<PathBuf>,
    /// Query by the id of an entry (that entry is excluded from the results).
    #[arg(long)]
    pub id: Option<String>,
    #[arg(short, long, default_value_t = 2)]
    pub k: usize,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    #[arg(long)]
    pub memory: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also checksum every entry's frames and check every stored entry as `add` checks a
    /// new one (reads the whole memory).
    #[arg(long)]
    pub verify: bool,
}

#[derive(Serialize)]
struct InfoReport<'a> {
    path: String,
    format_version: u32,
    generation: u64,
    entries: usize,
    segments: usize,
    header: &'a MemoryHeader,
    disk: DiskUsage,
    cache_bytes: u64,
    /// Entries per coarse action kind (see `action_kind`).
    action_kinds: BTreeMap<&'static str, usize>,
    verified: bool,
}

/// `ragdrive memory info`; `progress` shows `--verify` reading every entry's frames.
pub fn run_info(args: &InfoArgs, progress: &dyn Progress) -> anyhow::Result<()> {
    let memory = Memory::open(&args.memory)?;
    if args.verify {
        progress.start("verifying entries", memory.len() as u64);
        let verified = memory.verify(progress);
        progress.finish();
        verified?;
    }
    let mut action_kinds = BTreeMap::new();
    for record in memory.records() {
        *action_kinds.entry(classify(&record.action)).or_insert(0) += 1;
    }
    let report = InfoReport {
        path: memory.dir().display().to_string(),
        format_version: crate::FORMAT_VERSION,
        generation: memory.generation(),
        entries: memory.len(),
        segments: memory.segment_count(),
        header: memory.header(),
        disk: memory.disk_usage()?,
        cache_bytes: VideoCache::new(memory.dir()).disk_bytes(),
        action_kinds,
        verified: args.verify,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_info(&report);
    }
    Ok(())
}

fn print_info(r: &InfoReport) {
    let h = r.header;
    outln!("memory            {}", r.path);
    outln!("format version    {} (generation {})", r.format_version, r.generation);
    outln!("entries           {} in {} segment(s)", r.entries, r.segments);
    outln!("embedding dim     {}", h.embedding_dim);
    outln!("retrieval input   {}", h.retrieval_input_dim);
    outln!("frames            {} x {} x {} RGB", h.frames.t, h.frames.h, h.frames.w);
    outln!("retriever         {}", h.retriever_fingerprint);
    outln!("model             {}", h.model_fingerprint);
    outln!(
        "disk              segments {}, embeddings {}, manifest {}, video cache {}",
        human_bytes(r.disk.segment_bytes),
        human_bytes(r.disk.embedding_bytes),
        human_bytes(r.disk.manifest_bytes),
        human_bytes(r.cache_bytes)
    );
    if r.verified {
        outln!("entries verified  all checksums match, all values finite, all texts usable");
    }
    if !r.action_kinds.is_empty() {
        outln!("action kinds");
        for (kind, count) in &r.action_kinds {
            outln!("  {kind:<14}  {count}");
        }
    }
}

#[derive(Serialize)]
struct HitReport<'a> {
    rank: usize,
    index: usize,
    id: &'a str,
    score: f32,
    action: &'a str,
    justification: &'a str,
    source: &'a str,
}

/// Prints search results (text or `--json`) the same way for every caller.
pub fn print_search_hits(memory: &Memory, hits: &[Hit], json: bool) -> anyhow::Result<()> {
    let reports: Vec<HitReport> = hits
        .iter()
        .enumerate()
        .map(|(rank, hit)| {
            let r = memory.record(hit.index);
            HitReport {
                rank: rank + 1,
                index: hit.index,
                id: &r.id,
                score: hit.score,
                action: &r.action,
                justification: &r.justification,
                source: &r.source,
            }
        })
        .collect();
    if json {
        outln!("{}", serde_json::to_string_pretty(&reports).context("serialising hits")?);
    } else {
        for h in &reports {
            outln!("{}. {} (score {:.4})", h.rank, h.id, h.score);
            outln!("   action:        {}", h.action);
            outln!("   justification: {}", h.justification);
        }
    }
    Ok(())
}

fn human_bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = n as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

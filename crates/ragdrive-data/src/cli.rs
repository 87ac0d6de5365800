//! `ragdrive data ...` subcommands.

use crate::bddx::{import_bddx, BddxPaths, Media};
use crate::manifest::{read_manifest_lines, write_manifest_atomic};
use crate::sources::check_source;
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use ragdrive_core::{errln, outln};
use std::path::PathBuf;

/// Data subcommands.
#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Turn BDD-X annotations and info files into a clip manifest.
    ImportBddx(ImportBddxArgs),
    /// Validate a clip manifest, check that its clips' files exist, and print what it holds.
    Check(CheckArgs),
}

#[derive(Debug, Args)]
pub struct ImportBddxArgs {
    /// BDD-X annotation CSV (BDD-X-Annotations_v1.csv).
    #[arg(long)]
    pub csv: PathBuf,
    /// Directory of per-video info JSON files ({video}.json).
    #[arg(long)]
    pub info: PathBuf,
    /// Directory of the videos ({video}.mov or .mp4): H.264 is decoded in-process, B-frames
    /// and other codecs need ffmpeg (on PATH or in RAGDRIVE_FFMPEG), else use --frames.
    #[arg(long, required_unless_present = "frames", conflicts_with = "frames")]
    pub videos: Option<PathBuf>,
    /// Directory of frames extracted per video, `{DIR}/{video}/` (e.g. `ffmpeg -i
    /// {video}.mov -vf fps=FPS DIR/{video}/%05d.png`); needs --fps.
    #[arg(long, requires = "fps")]
    pub frames: Option<PathBuf>,
    /// Frame rate the --frames directories were extracted at.
    #[arg(long, requires = "frames")]
    pub fps: Option<f64>,
    /// Manifest to write (JSON Lines, written atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Print every skipped item, not only the counts.
    #[arg(long)]
    pub verbose: bool,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Manifest to validate.
    #[arg(long)]
    pub manifest: PathBuf,
    /// Also read every frame's header (format, size, completeness; no pixels are
    /// decoded), check that a clip's frames share one size, and probe every video.
    #[arg(long)]
    pub deep: bool,
}

/// Runs one data subcommand.
pub fn run(command: &DataCommand) -> Result<()> {
    match command {
        DataCommand::ImportBddx(args) => run_import_bddx(args),
        DataCommand::Check(args) => run_check(args),
    }
}

/// `data import-bddx`: writes the manifest and prints a summary of what was skipped.
pub fn run_import_bddx(args: &ImportBddxArgs) -> Result<()> {
    let media = match (&args.videos, &args.frames, args.fps) {
        (_, Some(dir), Some(fps)) if fps.is_finite() && fps > 0.0 => Media::Frames { dir: dir.clone(), fps },
        (_, Some(_), fps) => bail!("--fps must be a positive number of frames per second, got {fps:?}"),
        (Some(dir), None, _) => Media::Videos(dir.clone()),
        (None, None, _) => bail!("give --videos DIR or --frames DIR --fps F"),
    };
    let paths = BddxPaths { csv: args.csv.clone(), info_dir: args.info.clone(), media };
    let (clips, summary) = import_bddx(&paths)?;
    if clips.is_empty() {
        for warning in summary.warnings.iter().take(20) {
            errln!("warning: {warning}");
        }
        bail!("no clips imported from {} ({} rows); nothing written", args.csv.display(), summary.rows);
    }
    write_manifest_atomic(&args.out, &clips)?;
    if args.verbose {
        for warning in &summary.warnings {
            errln!("warning: {warning}");
        }
    }
    outln!("{} clips from {} CSV rows written to {}", summary.clips, summary.rows, args.out.display());
    for (reason, count) in &summary.skipped {
        outln!("  skipped {count}: {reason}");
    }
    let clamped = summary.warnings.len() - summary.skipped.values().sum::<usize>();
    if clamped > 0 {
        outln!("  {clamped} segments extend past their track (last values held)");
    }
    if !args.verbose && !summary.warnings.is_empty() {
        outln!("  (--verbose lists each one)");
    }
    Ok(())
}

/// Problems of a manifest listed in one error, at most this many (then a count).
const MAX_LISTED_PROBLEMS: usize = 20;

/// `data check`: reads and validates a manifest and checks its clips' sources.
pub fn run_check(args: &CheckArgs) -> Result<()> {
    let clips = read_manifest_lines(&args.manifest)?;
    let problems: Vec<String> = clips
        .iter()
        .filter_map(|l| {
            let problem = check_source(&l.clip.source, args.deep).err()?;
            Some(format!("{}:{}: clip {:?}: {problem:#}", args.manifest.display(), l.line, l.clip.id))
        })
        .collect();
    if !problems.is_empty() {
        let mut listed = problems.iter().take(MAX_LISTED_PROBLEMS).cloned().collect::<Vec<_>>().join("\n  ");
        if problems.len() > MAX_LISTED_PROBLEMS {
            listed.push_str(&format!("\n  ... and {} more", problems.len() - MAX_LISTED_PROBLEMS));
        }
        bail!(
            "{} of the {} clips of {} cannot be read (fix the paths, or the files):\n  {listed}",
            problems.len(),
            clips.len(),
            args.manifest.display()
        );
    }
    let labelled = clips.iter().filter(|l| l.clip.action.is_some() && l.clip.justification.is_some()).count();
    let checked = if args.deep { "every frame header read" } else { "every file found" };
    outln!("{}: {} clips, {labelled} with action and justification; {checked}", args.manifest.display(), clips.len());
    Ok(())
}

//! Procedural driving clips for ragdrive: a synthetic world that lets the whole RA-ICL
//! pipeline run offline without BDD-X.
//!
//! Each clip is 8 ego-camera frames rendered in Rust (road and lane markings, curves,
//! junctions with traffic lights, stop signs, crosswalks, lead and oncoming vehicles,
//! parked cars, pedestrians, roadside houses or buildings), the ego car's control
//! signals sampled at the frames (see [`signals`] for the conventions) and BDD-X-style
//! action and justification sentences (see [`captions`]). The behaviour of a clip is
//! one of [`Kind::ALL`]; its visual cue and its signals agree, and the 8th signal
//! value (the prediction target) follows from the cue and the first 7.
//!
//! # Output
//! `DIR/manifest.jsonl`, one clip per line, paths relative to `DIR`:
//! ```json
//! {"id": "suburb-0-00000", "frames": ["suburb-0-00000/f0.png", ...],
//!  "signals": {"speed": [8], "curvature": [8], "acceleration": [8], "course": [8]},
//!  "action": "The car slows down", "justification": "because the light turned yellow",
//!  "kind": "decelerate"}
//! ```
//! Ids are `{domain}-{seed}-{index:05}`, so datasets of different domains or seeds can
//! be merged. Frames are RGB PNGs, `size` x `size`, under `DIR/{id}/f{0..7}.png`.
//! Every file is written to a temporary name, synced and renamed; the manifest is
//! written last, so it only ever lists complete frames. Rerunning into the same
//! directory replaces the manifest and the frames of the same ids. Frames are 0.5 s apart.
//!
//! # Domains
//! `suburb`: sunny, right-hand traffic, double yellow centre line, houses, trees,
//! green verges, octagonal stop signs. `city-night`: night and rain, left-hand traffic
//! (the canonical world mirrored, so left and right turns, course and curvature swap
//! sign), white dashed centre line, up to two lanes each way, lit street lamps and
//! windows, headlights and wet-road reflections, other car colours, round stop signs.
//!
//! # Determinism
//! The same options give byte-identical output (own SplitMix64 generator, one stream
//! per clip, independent of thread count).
//!
//! # CLI
//! [`cli::SynthArgs`] / [`cli::run`] implement
//! `ragdrive data synth --out DIR --clips N --domain {suburb,city-night} [--seed S]
//! [--size PX]` (seed 0 and 224 px by default).

pub mod actor;
pub mod captions;
pub mod cli;
pub mod domain;
pub mod geom;
pub mod kind;
pub mod output;
pub mod render;
pub mod rng;
pub mod road;
pub mod scenario;
pub mod signals;

pub use domain::Domain;
pub use kind::Kind;

use anyhow::{bail, Context, Result};
use output::{encode_png, manifest_signals};
use ragdrive_core::atomic::write_atomic;
use ragdrive_data::manifest::{write_manifest_atomic, Clip, ClipSource};
use rayon::prelude::*;
use rng::{derive_seed, Rng};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Frames per clip.
pub const FRAMES: usize = 8;
/// Seconds between frames.
pub const FRAME_INTERVAL: f32 = 0.5;
/// Seconds from the first to the last frame.
pub const CLIP_SECONDS: f32 = (FRAMES - 1) as f32 * FRAME_INTERVAL;
pub const DEFAULT_SIZE: u32 = 224;
pub const MIN_SIZE: u32 = 16;
pub const MAX_SIZE: u32 = 1024;
pub const MANIFEST_NAME: &str = "manifest.jsonl";

#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    pub out: PathBuf,
    pub clips: usize,
    pub domain: Domain,
    pub seed: u64,
    /// Frame side in pixels, [`MIN_SIZE`]..=[`MAX_SIZE`].
    pub size: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SynthSummary {
    pub manifest: PathBuf,
    pub clips: usize,
    pub frames: usize,
    /// Clips per behaviour name.
    pub kinds: BTreeMap<&'static str, usize>,
}

/// Renders `opts.clips` clips into `opts.out` and writes the manifest.
pub fn synth(opts: &SynthOptions) -> Result<SynthSummary> {
    if opts.clips == 0 {
        bail!("--clips: must be at least 1");
    }
    if !(MIN_SIZE..=MAX_SIZE).contains(&opts.size) {
        bail!("--size: {} is outside {MIN_SIZE}..={MAX_SIZE}", opts.size);
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create output directory {}", opts.out.display()))?;
    let written = (0..opts.clips).into_par_iter().map(|i| write_clip(opts, i)).collect::<Result<Vec<_>>>()?;
    let manifest = opts.out.join(MANIFEST_NAME);
    let mut kinds = BTreeMap::new();
    for (_, kind) in &written {
        *kinds.entry(kind.name()).or_insert(0) += 1;
    }
    let clips: Vec<Clip> = written.into_iter().map(|(clip, _)| clip).collect();
    write_manifest_atomic(&manifest, &clips)?;
    Ok(SynthSummary { manifest, clips: clips.len(), frames: clips.len() * FRAMES, kinds })
}

/// The behaviour of clip `index`: every block of `Kind::ALL.len()` consecutive clips
/// holds each kind once, in a seeded random order.
fn kind_of_clip(stream: u64, index: usize) -> Kind {
    let mut order = Kind::ALL;
    let block = index / order.len();
    let mut rng = Rng::new(derive_seed(stream, block as u64 ^ 0xB10C));
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    order[index % order.len()]
}

fn write_clip(opts: &SynthOptions, index: usize) -> Result<(Clip, Kind)> {
    let style = opts.domain.style();
    let stream = derive_seed(opts.seed, opts.domain as u64 + 1);
    let kind = kind_of_clip(stream, index);
    let mut rng = Rng::new(derive_seed(stream, index as u64));
    let canonical = if style.left_hand { kind.mirrored() } else { kind };
    let scene = scenario::build(canonical, style, &mut rng);
    let (poses, canonical_signals) = signals::simulate(&scene);
    let signals = if style.left_hand { canonical_signals.mirrored() } else { canonical_signals };
    let facts = kind::Facts { kind, ..scene.facts };
    let (action, justification) = captions::caption(&facts, &mut rng);

    let id = format!("{}-{}-{:05}", opts.domain.name(), opts.seed, index);
    let dir = opts.out.join(&id);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut frames = Vec::with_capacity(FRAMES);
    for (f, pose) in poses.iter().enumerate() {
        let rgb = render::render_frame(&scene, style, f, *pose, opts.size as usize);
        let name = format!("f{f}.png");
        write_atomic(&dir.join(&name), &encode_png(&rgb, opts.size)?)?;
        frames.push(dir.join(&name));
    }
    let clip = Clip {
        id,
        source: ClipSource::FrameFiles(frames),
        signals: manifest_signals(&signals),
        action: Some(action),
        justification: Some(justification),
        kind: Some(kind.name().to_string()),
    };
    Ok((clip, kind))
}

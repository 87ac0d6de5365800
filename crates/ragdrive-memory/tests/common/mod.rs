//! Helpers shared by the integration tests: scratch directories and synthetic entries.
#![allow(dead_code)] // each test binary uses a different subset

pub mod layout;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use ragdrive_memory::{FrameGeometry, Frames, MemoryEntry, MemoryHeader, Signals};

/// A directory under the system temp dir, removed when dropped.
pub struct Scratch {
    pub path: PathBuf,
}

impl Scratch {
    pub fn new(tag: &str) -> Scratch {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let path = std::env::temp_dir().join(format!(
            "ragdrive-memory-test-{tag}-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create scratch dir");
        Scratch { path }
    }

    /// A not-yet-existing memory directory inside the scratch dir.
    pub fn mem(&self) -> PathBuf {
        self.path.join("mem")
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

pub const DIM: u32 = 16;
pub const INPUT_DIM: u32 = 12;
pub const GEOMETRY: FrameGeometry = FrameGeometry { t: 2, h: 4, w: 4 };

pub fn header() -> MemoryHeader {
    header_with(GEOMETRY)
}

pub fn header_with(frames: FrameGeometry) -> MemoryHeader {
    MemoryHeader {
        embedding_dim: DIM,
        retrieval_input_dim: INPUT_DIM,
        retriever_fingerprint: "retriever-test-1".into(),
        model_fingerprint: "model-test-1".into(),
        frames,
    }
}

/// Deterministic values in [-1, 1) from a seed (xorshift).
pub fn values(seed: u64, n: usize) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

pub fn unit(seed: u64, dim: usize) -> Vec<f32> {
    let v = values(seed, dim);
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    v.iter().map(|x| x / norm).collect()
}

pub fn entry(id: &str, seed: u64) -> MemoryEntry {
    entry_with(id, seed, GEOMETRY)
}

pub fn entry_with(id: &str, seed: u64, g: FrameGeometry) -> MemoryEntry {
    let s = values(seed + 7, 32);
    let series = |k: usize| -> [f64; 8] { std::array::from_fn(|i| s[k * 8 + i] as f64) };
    MemoryEntry {
        id: id.to_string(),
        embedding: unit(seed, DIM as usize),
        retrieval_input: values(seed + 1, INPUT_DIM as usize),
        signals: Signals { speed: series(0), curvature: series(1), acceleration: series(2), course: series(3) },
        action: format!("The car slows down ({seed})"),
        justification: format!("because the light is red ({seed})"),
        source: format!("videos/{id}.mp4"),
        frames: Frames { t: g.t, h: g.h, w: g.w, data: (0..g.byte_len()).map(|i| (i * 31 + seed) as u8).collect() },
    }
}

/// Every file directly in `dir` (names).
pub fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

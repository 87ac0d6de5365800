//! Leave-one-out top-k over a memory (`ragdrive memory neighbours`): the fraction of each
//! entry's neighbours whose kind equals its own, overall and per kind; a measure of how
//! well a key separates the kinds of driving.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use anyhow::{bail, Result};
use ragdrive_memory::Memory;
use serde::Serialize;

use super::manifest::ManifestClips;
use crate::gpu::GpuContext;
use crate::retrieval::{key_rows, MemoryIndex, RetrievalKey};

/// Same-kind statistics of one kind's queries.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct KindStats {
    pub queries: usize,
    pub neighbours: usize,
    pub same_kind: usize,
    pub fraction: f64,
}

/// What `memory neighbours` reports.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct NeighbourReport {
    pub key: RetrievalKey,
    pub k: usize,
    pub entries: usize,
    /// Where the kinds come from ([`EntryKinds::from`]).
    pub kinds_from: String,
    pub neighbours: usize,
    pub same_kind: usize,
    pub fraction: f64,
    pub per_kind: BTreeMap<String, KindStats>,
}

/// The kind of every entry of a memory, in entry order.
pub struct EntryKinds {
    pub kinds: Vec<String>,
    /// `manifest PATH` or `action classes`.
    pub from: String,
}

impl EntryKinds {
    /// The `kind` fields of `manifest` (matched by id; every entry must be in it with a
    /// kind), else the coarse action classes of `memory info`.
    pub fn of(memory: &Memory, manifest: Option<&Path>) -> Result<Self> {
        let Some(path) = manifest else {
            return Ok(Self {
                kinds: memory.records().iter().map(|r| ragdrive_memory::action_kind(&r.action).to_string()).collect(),
                from: "action classes".to_string(),
            });
        };
        let m = ManifestClips::read(path)?;
        let by_id: HashMap<&str, Option<&str>> = m.clips.iter().map(|c| (c.id.as_str(), c.kind.as_deref())).collect();
        let kinds = memory
            .records()
            .iter()
            .map(|r| match by_id.get(r.id.as_str()) {
                Some(Some(kind)) => Ok(kind.to_string()),
                Some(None) => bail!("{}: clip {:?} has no `kind`", path.display(), r.id),
                None => bail!("memory entry {:?} is not in {}", r.id, path.display()),
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { kinds, from: format!("manifest {}", path.display()) })
    }
}

/// Leave-one-out top-k over the memory: the fraction of neighbours of the query's kind.
pub fn neighbours(
    ctx: &GpuContext,
    memory: &Memory,
    key: RetrievalKey,
    k: usize,
    kinds: &EntryKinds,
) -> Result<NeighbourReport> {
    let kinds_from = &kinds.from;
    let kinds = &kinds.kinds;
    if kinds.len() != memory.len() {
        bail!("{} kinds for {} entries", kinds.len(), memory.len());
    }
    if memory.len() < 2 {
        bail!("leave-one-out needs at least 2 entries, {} holds {}", memory.dir().display(), memory.len());
    }
    let (rows, dim) = key_rows(memory, key)?;
    let index = MemoryIndex::from_rows(ctx, key, &rows, dim, memory.header().retrieval_input_dim as usize)?;
    let exclude: Vec<Vec<usize>> = (0..memory.len()).map(|i| vec![i]).collect();
    let hits = index.search_batch(ctx, &rows, k, &exclude)?;
    let mut per_kind: BTreeMap<String, KindStats> = BTreeMap::new();
    let (mut total, mut same) = (0, 0);
    for (i, list) in hits.iter().enumerate() {
        let stats = per_kind.entry(kinds[i].clone()).or_default();
        stats.queries += 1;
        for hit in list {
            let s = (kinds[hit.index] == kinds[i]) as usize;
            stats.neighbours += 1;
            stats.same_kind += s;
            total += 1;
            same += s;
        }
    }
    for stats in per_kind.values_mut() {
        stats.fraction = stats.same_kind as f64 / stats.neighbours.max(1) as f64;
    }
    Ok(NeighbourReport {
        key,
        k,
        entries: memory.len(),
        kinds_from: kinds_from.clone(),
        neighbours: total,
        same_kind: same,
        fraction: same as f64 / total.max(1) as f64,
        per_kind,
    })
}

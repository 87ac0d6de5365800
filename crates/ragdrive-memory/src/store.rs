//! The [`Memory`] handle: opening, reading and atomically extending a memory directory.
//!
//! Entry order is: segments in manifest order, rows in segment order, superseded (dead)
//! rows skipped. An entry replaced through [`DuplicatePolicy::Replace`] therefore moves
//! to the end.

use std::collections::{HashMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use ragdrive_core::progress::Progress;

use crate::embfile;
use crate::entry::{check_unit_norm, EntryRecord, Frames, MemoryEntry};
use crate::error::{MemoryError, Result};
use crate::lock::WriteLock;
use crate::manifest::{Manifest, MemoryHeader, SegmentRef, MANIFEST_NAME};
use crate::segment::{FramesLocation, SegmentFile, SegmentWriter};
use ragdrive_core::atomic::TMP_PREFIX;

/// What `append` does with an id that is already in the memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DuplicatePolicy {
    /// Fail with [`MemoryError::DuplicateId`]; nothing is written.
    Refuse,
    /// The new entry supersedes the old one (which disappears at commit).
    Replace,
}

/// Outcome of a committed append.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AppendSummary {
    /// Entries whose id was new.
    pub added: usize,
    /// Entries that superseded an existing entry with the same id.
    pub replaced: usize,
}

/// Bytes on disk, by kind of file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DiskUsage {
    pub segment_bytes: u64,
    pub embedding_bytes: u64,
    pub manifest_bytes: u64,
}

/// Where a live entry lives on disk.
#[derive(Debug, Clone, Copy)]
struct Slot {
    segment: usize,
    row: u64,
    frames: FramesLocation,
}

/// An opened memory database. Reads need no lock; writes take the directory's writer
/// lock and refuse to run if another writer committed since this handle was opened.
pub struct Memory {
    dir: PathBuf,
    manifest: Manifest,
    records: Vec<EntryRecord>,
    slots: Vec<Slot>,
    /// `[len, embedding_dim]` row-major.
    embeddings: Vec<f32>,
    /// `[len, retrieval_input_dim]` row-major.
    retrieval_inputs: Vec<f32>,
    by_id: HashMap<String, usize>,
    segments: Vec<SegmentFile>,
}

impl Memory {
    /// Creates an empty memory in directory `dir`, which must be missing or empty.
    pub fn create(dir: impl AsRef<Path>, header: MemoryHeader) -> Result<Memory> {
        let dir = dir.as_ref();
        let already_exists = || MemoryError::AlreadyExists { path: dir.to_path_buf() };
        header.validate().map_err(MemoryError::InvalidArgument)?;
        if dir.is_file() {
            return Err(MemoryError::NotAMemory {
                path: dir.to_path_buf(),
                reason: "it is a file, a memory is a directory".into(),
            });
        }
        if dir.join(MANIFEST_NAME).exists() {
            return Err(already_exists());
        }
        if fs::read_dir(dir).is_ok_and(|mut listing| listing.next().is_some()) {
            return Err(MemoryError::NotAMemory {
                path: dir.to_path_buf(),
                reason: "the directory is not empty; a new memory needs a new or empty directory".into(),
            });
        }
        fs::create_dir_all(dir).map_err(|e| MemoryError::io(dir, e))?;
        let _lock = WriteLock::acquire(dir)?;
        if dir.join(MANIFEST_NAME).exists() {
            // Another process created it between the check above and the lock.
            return Err(already_exists());
        }
        let manifest = Manifest { generation: 0, header, segments: Vec::new() };
        manifest.write(dir)?;
        Memory::open(dir)
    }

    /// Opens and validates a memory: manifest, every segment's structure and metadata
    /// checksums, every embedding file. Frames are checksummed when read (see
    /// [`Memory::verify`] for a full check).
    pub fn open(dir: impl AsRef<Path>) -> Result<Memory> {
        Ok(Memory::open_with(dir.as_ref(), EmbeddingFiles::Required)?.0)
    }

    /// Opens a memory the way [`Memory::open`] does; with [`EmbeddingFiles::Replaceable`],
    /// an embedding file that cannot be read leaves zeros for its rows and its error in
    /// the returned list instead of failing (see [`crate::ReembedMemory`]).
    pub(crate) fn open_with(dir: &Path, embeddings: EmbeddingFiles) -> Result<(Memory, Vec<MemoryError>)> {
        let dir = dir.to_path_buf();
        let not_a_memory = |reason: &str| MemoryError::NotAMemory { path: dir.clone(), reason: reason.to_string() };
        if !dir.exists() {
            return Err(not_a_memory("it does not exist"));
        }
        if !dir.is_dir() {
            return Err(not_a_memory("it is a file, a memory is a directory"));
        }
        if !dir.join(MANIFEST_NAME).exists() {
            return Err(not_a_memory("the directory has no MANIFEST file"));
        }
        // A writer may commit, and delete files the old manifest named, between our
        // reading the manifest and reading those files: then a newer manifest exists
        // and loading it again succeeds.
        let mut manifest = Manifest::read(&dir)?;
        loop {
            match Memory::load(&dir, &manifest, embeddings) {
                Err(MemoryError::Io { path, source }) if source.kind() == std::io::ErrorKind::NotFound => {
                    let current = Manifest::read(&dir)?;
                    if current.generation == manifest.generation {
                        return Err(MemoryError::Io { path, source });
                    }
                    manifest = current;
                }
                loaded => return loaded,
            }
        }
    }

    /// Loads the state `manifest` describes. Tables grow as segments are read, so a
    /// damaged manifest's row counts cannot make this allocate before the files agree.
    fn load(dir: &Path, manifest: &Manifest, embeddings: EmbeddingFiles) -> Result<(Memory, Vec<MemoryError>)> {
        let mut memory = Memory {
            records: Vec::new(),
            slots: Vec::new(),
            embeddings: Vec::new(),
            retrieval_inputs: Vec::new(),
            by_id: HashMap::new(),
            segments: Vec::with_capacity(manifest.segments.len()),
            dir: dir.to_path_buf(),
            manifest: manifest.clone(),
        };
        let mut damaged = Vec::new();
        for (index, seg) in manifest.segments.iter().enumerate() {
            memory.load_segment(index, seg, embeddings, &mut damaged)?;
        }
        Ok((memory, damaged))
    }

    fn load_segment(
        &mut self,
        index: usize,
        seg: &SegmentRef,
        policy: EmbeddingFiles,
        damaged: &mut Vec<MemoryError>,
    ) -> Result<()> {
        let header = &self.manifest.header;
        let dim = header.embedding_dim as usize;
        let (file, rows) = SegmentFile::open(self.dir.join(&seg.data_file), seg.data_len, seg.rows, header)?;
        let emb_path = self.dir.join(&seg.embeddings_file);
        let embeddings = match (embfile::read(&emb_path, seg.embeddings_len, seg.rows, header.embedding_dim), policy) {
            (Ok(values), _) => values,
            (Err(e), EmbeddingFiles::Replaceable) => {
                damaged.push(e);
                vec![0f32; rows.len() * dim]
            }
            (Err(e), EmbeddingFiles::Required) => return Err(with_reembed_hint(e)),
        };
        let live = rows.len() - seg.dead_rows.len();
        self.records.reserve(live);
        self.slots.reserve(live);
        self.embeddings.reserve(live * dim);
        self.retrieval_inputs.reserve(live * header.retrieval_input_dim as usize);
        let mut dead = seg.dead_rows.iter().peekable();
        for (row, decoded) in rows.into_iter().enumerate() {
            let row = row as u64;
            if dead.peek() == Some(&&row) {
                dead.next();
                continue;
            }
            let position = self.records.len();
            if let Some(previous) = self.by_id.insert(decoded.record.id.clone(), position) {
                return Err(MemoryError::corrupt(
                    self.dir.join(MANIFEST_NAME),
                    format!("id {:?} is live twice (entries {previous} and {position})", decoded.record.id),
                ));
            }
            let r = row as usize;
            self.embeddings.extend_from_slice(&embeddings[r * dim..(r + 1) * dim]);
            self.retrieval_inputs.extend_from_slice(&decoded.retrieval_input);
            self.records.push(decoded.record);
            self.slots.push(Slot { segment: index, row, frames: decoded.frames });
        }
        self.segments.push(file);
        Ok(())
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn header(&self) -> &MemoryHeader {
        &self.manifest.header
    }

    /// Commit counter of the state this handle shows.
    pub fn generation(&self) -> u64 {
        self.manifest.generation
    }

    pub fn segment_count(&self) -> usize {
        self.manifest.segments.len()
    }

    pub fn len(&self) -> usize {
        self.records.len()
    }

    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Text and signals of entry `i`. Panics if `i >= len()`.
    pub fn record(&self, i: usize) -> &EntryRecord {
        &self.records[i]
    }

    /// All records in entry order.
    pub fn records(&self) -> &[EntryRecord] {
        &self.records
    }

    pub fn find_id(&self, id: &str) -> Option<usize> {
        self.by_id.get(id).copied()
    }

    /// All embeddings, `[len, embedding_dim]` row-major (ready for one GPU upload).
    pub fn embeddings(&self) -> &[f32] {
        &self.embeddings
    }

    /// Embedding of entry `i`. Panics if `i >= len()`.
    pub fn embedding(&self, i: usize) -> &[f32] {
        let d = self.header().embedding_dim as usize;
        &self.embeddings[i * d..(i + 1) * d]
    }

    /// All retriever inputs, `[len, retrieval_input_dim]` row-major.
    pub fn retrieval_inputs(&self) -> &[f32] {
        &self.retrieval_inputs
    }

    /// Retriever input of entry `i`. Panics if `i >= len()`.
    pub fn retrieval_input(&self, i: usize) -> &[f32] {
        let d = self.header().retrieval_input_dim as usize;
        &self.retrieval_inputs[i * d..(i + 1) * d]
    }

    /// Reads and checksums the frames of entry `i`.
    pub fn frames(&self, i: usize) -> Result<Frames> {
        let slot = self.slot(i)?;
        self.segments[slot.segment].read_frames(&self.records[i].id, slot.frames, self.header())
    }

    /// Entry `i` in full (frames read from disk).
    pub fn entry(&self, i: usize) -> Result<MemoryEntry> {
        let frames = self.frames(i)?;
        let record = &self.records[i];
        Ok(MemoryEntry {
            id: record.id.clone(),
            embedding: self.embedding(i).to_vec(),
            retrieval_input: self.retrieval_input(i).to_vec(),
            signals: record.signals,
            action: record.action.clone(),
            justification: record.justification.clone(),
            source: record.source.clone(),
            frames,
        })
    }

    /// Full entries in order (each reads its frames).
    pub fn entries(&self) -> impl Iterator<Item = Result<MemoryEntry>> + '_ {
        (0..self.len()).map(|i| self.entry(i))
    }

    /// Checks every entry as `append` checks a new one ([`MemoryEntry::validate`]: finite
    /// signals, retrieval inputs and unit-norm embeddings, texts without reserved prompt
    /// markers), after checksumming its frames (the structure was checked by `open`). The
    /// error names the file, the entry and the field, and how to repair it.
    pub fn verify(&self, progress: &dyn Progress) -> Result<()> {
        for i in 0..self.len() {
            self.entry(i)?.validate(self.header()).map_err(|e| self.stored_entry_error(i, e))?;
            progress.advance(1, "");
        }
        Ok(())
    }

    /// A validation error of stored entry `i`, as corruption of the file that holds the
    /// field: embeddings are derived data and are rebuilt; the rest comes from a clip.
    fn stored_entry_error(&self, i: usize, error: MemoryError) -> MemoryError {
        let MemoryError::InvalidEntry { id, field, detail } = error else {
            return error;
        };
        let segment = &self.manifest.segments[self.slots[i].segment];
        let (file, fix) = match field {
            "embedding" => (&segment.embeddings_file, "rebuild the embeddings with `ragdrive memory reembed`"),
            _ => (&segment.data_file, "add the clip again with `ragdrive memory add --replace`"),
        };
        MemoryError::corrupt(self.dir.join(file), format!("stored entry {id:?}: field `{field}`: {detail}; {fix}"))
    }

    pub fn disk_usage(&self) -> Result<DiskUsage> {
        let size = |name: &str| -> Result<u64> {
            let path = self.dir.join(name);
            fs::metadata(&path).map(|m| m.len()).map_err(|e| MemoryError::io(&path, e))
        };
        let mut usage = DiskUsage { manifest_bytes: size(MANIFEST_NAME)?, ..DiskUsage::default() };
        for seg in &self.manifest.segments {
            usage.segment_bytes += seg.data_len;
            usage.embedding_bytes += seg.embeddings_len;
        }
        Ok(usage)
    }

    fn slot(&self, i: usize) -> Result<Slot> {
        self.slots.get(i).copied().ok_or_else(|| {
            MemoryError::InvalidArgument(format!("entry index {i} is out of range (memory holds {})", self.len()))
        })
    }

    /// Starts an atomic append: push entries, then commit. Dropping the appender without
    /// committing leaves the memory as it was. Fails at once with
    /// [`MemoryError::Locked`] while another writer holds the lock.
    pub fn begin_append(&mut self, policy: DuplicatePolicy) -> Result<Appender<'_>> {
        let lock = self.lock_for_write()?;
        self.begin_append_locked(policy, lock)
    }

    /// [`Memory::begin_append`] that waits up to `timeout` for another writer to release
    /// the lock (then [`MemoryError::LockWaitTimedOut`]). If that writer committed, this
    /// handle is first reloaded to the state it left, so the append goes on top of it.
    pub fn begin_append_waiting(&mut self, policy: DuplicatePolicy, timeout: Duration) -> Result<Appender<'_>> {
        let lock = WriteLock::acquire_waiting(&self.dir, timeout)?;
        if Manifest::read(&self.dir)?.generation != self.manifest.generation {
            *self = Memory::open(&self.dir)?;
        }
        self.check_current_and_collect()?;
        self.begin_append_locked(policy, lock)
    }

    fn begin_append_locked(&mut self, policy: DuplicatePolicy, lock: WriteLock) -> Result<Appender<'_>> {
        let generation = self.manifest.generation + 1;
        let data_file = format!("seg-{generation:08}.data");
        if self.manifest.segments.iter().any(|s| s.data_file == data_file) {
            return Err(MemoryError::corrupt(
                self.dir.join(MANIFEST_NAME),
                format!("the next segment name {data_file} is already listed; refusing to overwrite it"),
            ));
        }
        let writer = SegmentWriter::create(&self.dir.join(&data_file))?;
        Ok(Appender {
            memory: self,
            _lock: lock,
            writer,
            data_file,
            generation,
            policy,
            embeddings: Vec::new(),
            batch_ids: HashMap::new(),
            superseded: Vec::new(),
        })
    }

    /// Appends `entries` in one atomic commit.
    pub fn append(
        &mut self,
        entries: &[MemoryEntry],
        policy: DuplicatePolicy,
        progress: &dyn Progress,
    ) -> Result<AppendSummary> {
        let mut appender = self.begin_append(policy)?;
        for entry in entries {
            appender.push(entry)?;
            progress.advance(1, "");
        }
        appender.commit()
    }

    /// Replaces every embedding (e.g. after retraining the retriever): `rows` is
    /// `[len, dim]` row-major in entry order, each row L2-normalised. Atomic: on failure
    /// the old embeddings and header stay. `progress` advances by one per segment
    /// written (`segment_count()` in all).
    pub fn replace_embeddings(
        &mut self,
        dim: u32,
        rows: &[f32],
        retriever_fingerprint: &str,
        progress: &dyn Progress,
    ) -> Result<()> {
        let d = dim as usize;
        if d == 0 || rows.len() != self.len() * d {
            return Err(MemoryError::InvalidArgument(format!(
                "replacement embeddings hold {} values, {} entries x {dim} need {}",
                rows.len(),
                self.len(),
                self.len() * d
            )));
        }
        for (i, row) in rows.chunks_exact(d).enumerate() {
            check_unit_norm(row).map_err(|detail| MemoryError::InvalidEntry {
                id: self.records[i].id.clone(),
                field: "embedding",
                detail: format!("replacement {detail}"),
            })?;
        }
        let _lock = self.lock_for_write()?;
        let mut manifest = self.manifest.clone();
        manifest.generation += 1;
        manifest.header.embedding_dim = dim;
        manifest.header.retriever_fingerprint = retriever_fingerprint.to_string();
        let mut per_segment: Vec<Vec<f32>> =
            manifest.segments.iter().map(|s| vec![0f32; s.rows as usize * d]).collect();
        for (i, slot) in self.slots.iter().enumerate() {
            let r = slot.row as usize;
            per_segment[slot.segment][r * d..(r + 1) * d].copy_from_slice(&rows[i * d..(i + 1) * d]);
        }
        for (seg, values) in manifest.segments.iter_mut().zip(&per_segment) {
            seg.embeddings_file = embeddings_file_name(&seg.data_file, manifest.generation);
            seg.embeddings_len = embfile::write(&self.dir.join(&seg.embeddings_file), dim, values)?;
            progress.advance(1, "");
        }
        self.commit(manifest)
    }

    /// Takes the writer lock, checks this handle is current and removes leftovers of
    /// crashed writers.
    fn lock_for_write(&self) -> Result<WriteLock> {
        let lock = WriteLock::acquire(&self.dir)?;
        self.check_current_and_collect()?;
        Ok(lock)
    }

    /// Under the writer lock: fails with [`MemoryError::Stale`] if another writer
    /// committed since this handle was opened, else removes leftovers of crashed writers.
    fn check_current_and_collect(&self) -> Result<()> {
        let current = Manifest::read(&self.dir)?;
        if current.generation != self.manifest.generation {
            return Err(MemoryError::Stale {
                path: self.dir.clone(),
                opened: self.manifest.generation,
                current: current.generation,
            });
        }
        self.collect_garbage()
    }

    /// Makes `manifest` the current state, reloads, and deletes files it no longer uses.
    fn commit(&mut self, manifest: Manifest) -> Result<()> {
        manifest.write(&self.dir)?;
        *self = Memory::open(&self.dir)?;
        self.collect_garbage()
    }

    /// Deletes temporary files and segment/embedding files the manifest does not name.
    /// Only called under the writer lock.
    fn collect_garbage(&self) -> Result<()> {
        let referenced: HashSet<&str> =
            self.manifest.segments.iter().flat_map(|s| [s.data_file.as_str(), s.embeddings_file.as_str()]).collect();
        let listing = fs::read_dir(&self.dir).map_err(|e| MemoryError::io(&self.dir, e))?;
        for item in listing {
            let item = item.map_err(|e| MemoryError::io(&self.dir, e))?;
            let name = item.file_name().to_string_lossy().into_owned();
            let ours = name.starts_with(TMP_PREFIX) || name.starts_with(SEGMENT_PREFIX);
            if ours && !referenced.contains(&name.as_str()) && item.path().is_file() {
                fs::remove_file(item.path()).map_err(|e| MemoryError::io(item.path(), e))?;
            }
        }
        Ok(())
    }
}

const SEGMENT_PREFIX: &str = "seg-";

/// What opening does with an embedding file that cannot be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum EmbeddingFiles {
    /// The open fails (every normal open).
    Required,
    /// Its rows read as zeros and the error is reported, for rebuilding the files.
    Replaceable,
}

/// `error` of an embedding file, with the way to rebuild the file where the error
/// carries a detail.
fn with_reembed_hint(error: MemoryError) -> MemoryError {
    const HINT: &str = "embeddings are derived data: `ragdrive memory reembed` rebuilds them";
    match error {
        MemoryError::Corrupt { path, detail } => MemoryError::Corrupt { path, detail: format!("{detail}; {HINT}") },
        MemoryError::Truncated { path, detail } => MemoryError::Truncated { path, detail: format!("{detail}; {HINT}") },
        other => other,
    }
}

/// `seg-00000003.data` at generation 7 -> `seg-00000003.emb-00000007`.
fn embeddings_file_name(data_file: &str, generation: u64) -> String {
    let stem = data_file.strip_suffix(".data").unwrap_or(data_file);
    format!("{stem}.emb-{generation:08}")
}

/// An append in progress (see [`Memory::begin_append`]). Holds the writer lock.
pub struct Appender<'m> {
    memory: &'m mut Memory,
    _lock: WriteLock,
    writer: SegmentWriter,
    data_file: String,
    generation: u64,
    policy: DuplicatePolicy,
    embeddings: Vec<f32>,
    /// id -> position in this batch
    batch_ids: HashMap<String, usize>,
    /// Existing entries superseded by this batch.
    superseded: Vec<usize>,
}

impl Appender<'_> {
    /// Validates `entry` against the memory's header and the duplicate policy, then
    /// streams it into the new segment.
    pub fn push(&mut self, entry: &MemoryEntry) -> Result<()> {
        entry.validate(self.memory.header())?;
        let position = self.writer.rows() as usize;
        if let Some(&first) = self.batch_ids.get(&entry.id) {
            return Err(MemoryError::DuplicateInBatch { id: entry.id.clone(), first, second: position });
        }
        if let Some(existing) = self.memory.find_id(&entry.id) {
            match self.policy {
                DuplicatePolicy::Refuse => return Err(MemoryError::DuplicateId { id: entry.id.clone(), existing }),
                DuplicatePolicy::Replace => self.superseded.push(existing),
            }
        }
        self.writer.push(entry)?;
        self.embeddings.extend_from_slice(&entry.embedding);
        self.batch_ids.insert(entry.id.clone(), position);
        Ok(())
    }

    /// Entries pushed so far.
    pub fn len(&self) -> usize {
        self.writer.rows() as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Makes the pushed entries part of the memory in one atomic step.
    pub fn commit(self) -> Result<AppendSummary> {
        let summary = AppendSummary { added: self.len() - self.superseded.len(), replaced: self.superseded.len() };
        if self.is_empty() {
            return Ok(summary);
        }
        let memory = self.memory;
        let rows = self.writer.rows();
        let data_len = self.writer.finish()?;
        let embeddings_file = embeddings_file_name(&self.data_file, self.generation);
        let embeddings_len =
            embfile::write(&memory.dir.join(&embeddings_file), memory.header().embedding_dim, &self.embeddings)?;
        let mut manifest = memory.manifest.clone();
        manifest.generation = self.generation;
        for &index in &self.superseded {
            let slot = memory.slots[index];
            let dead = &mut manifest.segments[slot.segment].dead_rows;
            dead.push(slot.row);
            dead.sort_unstable();
        }
        manifest.segments.retain(|s| (s.dead_rows.len() as u64) < s.rows);
        manifest.segments.push(SegmentRef {
            data_file: self.data_file,
            data_len,
            rows,
            embeddings_file,
            embeddings_len,
            dead_rows: Vec::new(),
        });
        memory.commit(manifest)?;
        Ok(summary)
    }
}

//! Rebuilding a memory's embeddings when its embedding files are damaged or missing.
//! Embeddings are derived data (the retriever applied to the stored retrieval inputs), so
//! `Memory::open`, which refuses a damaged embedding file, has this companion that opens
//! everything else as usual and leaves the embeddings unavailable: a [`ReembedMemory`]
//! shows what re-embedding needs and nothing that would read the missing embeddings.

use std::path::Path;

use ragdrive_core::progress::Progress;

use crate::entry::EntryRecord;
use crate::error::{MemoryError, Result};
use crate::manifest::MemoryHeader;
use crate::store::{EmbeddingFiles, Memory};

/// A memory opened to replace its embeddings ([`Memory::open_for_reembed`]).
pub struct ReembedMemory {
    memory: Memory,
    damaged: Vec<MemoryError>,
}

impl Memory {
    /// Opens a memory whose embedding files may be damaged or missing, checking
    /// everything else as [`Memory::open`] does; [`ReembedMemory::replace_embeddings`]
    /// then writes fresh ones.
    pub fn open_for_reembed(dir: impl AsRef<Path>) -> Result<ReembedMemory> {
        let (memory, damaged) = Memory::open_with(dir.as_ref(), EmbeddingFiles::Replaceable)?;
        Ok(ReembedMemory { memory, damaged })
    }
}

impl ReembedMemory {
    pub fn dir(&self) -> &Path {
        self.memory.dir()
    }

    pub fn header(&self) -> &MemoryHeader {
        self.memory.header()
    }

    pub fn len(&self) -> usize {
        self.memory.len()
    }

    pub fn is_empty(&self) -> bool {
        self.memory.is_empty()
    }

    /// All records in entry order.
    pub fn records(&self) -> &[EntryRecord] {
        self.memory.records()
    }

    /// All retriever inputs, `[len, retrieval_input_dim]` row-major: what re-embedding reads.
    pub fn retrieval_inputs(&self) -> &[f32] {
        self.memory.retrieval_inputs()
    }

    /// Why each unreadable embedding file was set aside (empty when all were whole).
    pub fn damaged_embedding_files(&self) -> &[MemoryError] {
        &self.damaged
    }

    /// [`Memory::replace_embeddings`]: writes an embedding file for every segment and
    /// commits; returns the memory, now opened as [`Memory::open`] opens it.
    pub fn replace_embeddings(
        mut self,
        dim: u32,
        rows: &[f32],
        retriever_fingerprint: &str,
        progress: &dyn Progress,
    ) -> Result<Memory> {
        self.memory.replace_embeddings(dim, rows, retriever_fingerprint, progress)?;
        Ok(self.memory)
    }
}

//! Segment data files: immutable, one per committed append. Frames come first (streamed
//! as entries arrive), then a metadata section with one row per entry, then a fixed
//! footer locating and checksumming the metadata. Layout in docs/memory-format.md.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use crate::codec::{check_magic, check_version, crc32, ByteReader, ByteWriter};
use ragdrive_core::atomic::AtomicFile;
use ragdrive_core::signals::FLAT_LEN;

use crate::entry::{EntryRecord, Frames, MemoryEntry, Signals};
use crate::error::{MemoryError, Result};
use crate::manifest::MemoryHeader;

const MAGIC: &[u8; 8] = b"RDMEMSEG";
const END_MAGIC: &[u8; 8] = b"RDSEGEND";
/// magic, version u32, reserved u32 (0).
const PREAMBLE_LEN: u64 = 16;
/// rows u64, meta offset u64, meta length u64, meta CRC32 u32, footer CRC32 u32, end magic.
const FOOTER_LEN: u64 = 8 + 8 + 8 + 4 + 4 + 8;
/// The smallest metadata row: four empty strings, the signals, the retrieval input count,
/// the frame geometry and the frames location (retrieval input values come on top).
const MIN_ROW_LEN: u64 = 4 * 4 + FLAT_LEN as u64 * 8 + 4 + 3 * 4 + 8 + 8 + 4;

/// Where an entry's frames lie inside its segment data file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FramesLocation {
    pub offset: u64,
    pub len: u64,
    pub crc: u32,
}

/// One decoded metadata row.
pub(crate) struct SegmentRow {
    pub record: EntryRecord,
    pub retrieval_input: Vec<f32>,
    pub frames: FramesLocation,
}

/// Streams entries into a new segment data file; nothing is visible until
/// [`SegmentWriter::finish`] and the manifest commit that follows it.
pub(crate) struct SegmentWriter {
    tmp: AtomicFile,
    offset: u64,
    meta: ByteWriter,
    rows: u64,
}

impl SegmentWriter {
    pub(crate) fn create(dest: &Path) -> Result<SegmentWriter> {
        let mut tmp = AtomicFile::create(dest)?;
        let mut preamble = ByteWriter::default();
        preamble.buf.extend_from_slice(MAGIC);
        preamble.u32(crate::FORMAT_VERSION);
        preamble.u32(0);
        tmp.write_all(&preamble.buf)?;
        Ok(SegmentWriter { tmp, offset: PREAMBLE_LEN, meta: ByteWriter::default(), rows: 0 })
    }

    /// Writes the entry's frames and queues its metadata row (the entry was validated).
    pub(crate) fn push(&mut self, entry: &MemoryEntry) -> Result<FramesLocation> {
        let frames = &entry.frames;
        self.tmp.write_all(&frames.data)?;
        let location = FramesLocation { offset: self.offset, len: frames.data.len() as u64, crc: crc32(&frames.data) };
        self.offset += location.len;
        let m = &mut self.meta;
        m.str(&entry.id);
        m.str(&entry.action);
        m.str(&entry.justification);
        m.str(&entry.source);
        m.f64s(&entry.signals.to_flat());
        m.u32(entry.retrieval_input.len() as u32);
        m.f32s(&entry.retrieval_input);
        m.u32(frames.t);
        m.u32(frames.h);
        m.u32(frames.w);
        m.u64(location.offset);
        m.u64(location.len);
        m.u32(location.crc);
        self.rows += 1;
        Ok(location)
    }

    pub(crate) fn rows(&self) -> u64 {
        self.rows
    }

    /// Writes metadata and footer and makes the file durable under its final name.
    /// Returns the file's length.
    pub(crate) fn finish(mut self) -> Result<u64> {
        let meta = std::mem::take(&mut self.meta.buf);
        let mut footer = ByteWriter::default();
        footer.u64(self.rows);
        footer.u64(self.offset);
        footer.u64(meta.len() as u64);
        footer.u32(crc32(&meta));
        let footer_crc = crc32(&footer.buf);
        footer.u32(footer_crc);
        footer.buf.extend_from_slice(END_MAGIC);
        self.tmp.write_all(&meta)?;
        self.tmp.write_all(&footer.buf)?;
        let len = self.offset + meta.len() as u64 + FOOTER_LEN;
        self.tmp.persist()?;
        Ok(len)
    }
}

/// An opened segment data file, its structure checked against the manifest.
pub(crate) struct SegmentFile {
    path: PathBuf,
    file: File,
}

impl SegmentFile {
    /// Opens `path`, checks length, magic, version, footer and metadata checksums and
    /// decodes all rows (frames are checked when read).
    pub(crate) fn open(
        path: PathBuf,
        expected_len: u64,
        expected_rows: u64,
        header: &MemoryHeader,
    ) -> Result<(SegmentFile, Vec<SegmentRow>)> {
        let file = File::open(&path).map_err(|e| MemoryError::io(&path, e))?;
        let len = file.metadata().map_err(|e| MemoryError::io(&path, e))?.len();
        if len < expected_len {
            return Err(MemoryError::truncated(&path, format!("{len} bytes, the manifest records {expected_len}")));
        }
        if len > expected_len {
            return Err(MemoryError::corrupt(&path, format!("{len} bytes, the manifest records {expected_len}")));
        }
        let segment = SegmentFile { path, file };
        let head = segment.read_at(0, PREAMBLE_LEN.min(len))?;
        check_magic(&segment.path, &head, MAGIC, "segment")?;
        if len < PREAMBLE_LEN + FOOTER_LEN {
            return Err(MemoryError::truncated(&segment.path, format!("{len} bytes, less than preamble and footer")));
        }
        let mut r = ByteReader::new(&head[8..], &segment.path, "segment preamble");
        check_version(&segment.path, r.u32()?, "segment")?;
        let footer = segment.read_at(len - FOOTER_LEN, FOOTER_LEN)?;
        let (rows, meta_offset, meta_len) = segment.parse_footer(&footer, len)?;
        if rows != expected_rows {
            return Err(MemoryError::corrupt(
                &segment.path,
                format!("holds {rows} rows, the manifest records {expected_rows}"),
            ));
        }
        let meta = segment.read_at(meta_offset, meta_len)?;
        let meta_crc = u32::from_le_bytes(footer[24..28].try_into().expect("4 bytes"));
        if crc32(&meta) != meta_crc {
            return Err(MemoryError::corrupt(&segment.path, "metadata checksum mismatch"));
        }
        let decoded = segment.parse_meta(&meta, rows, meta_offset, header)?;
        Ok((segment, decoded))
    }

    /// Returns (rows, meta offset, meta length) after checking the footer.
    fn parse_footer(&self, footer: &[u8], file_len: u64) -> Result<(u64, u64, u64)> {
        if &footer[FOOTER_LEN as usize - 8..] != END_MAGIC {
            return Err(MemoryError::corrupt(&self.path, "footer end magic missing"));
        }
        let mut r = ByteReader::new(footer, &self.path, "segment footer");
        let rows = r.u64()?;
        let meta_offset = r.u64()?;
        let meta_len = r.u64()?;
        let _meta_crc = r.u32()?;
        let footer_crc = r.u32()?;
        if crc32(&footer[..28]) != footer_crc {
            return Err(MemoryError::corrupt(&self.path, "footer checksum mismatch"));
        }
        let meta_end = meta_offset.checked_add(meta_len);
        if meta_offset < PREAMBLE_LEN || meta_end != Some(file_len - FOOTER_LEN) {
            return Err(MemoryError::corrupt(
                &self.path,
                format!("footer places metadata at {meta_offset}+{meta_len}, file is {file_len} bytes"),
            ));
        }
        Ok((rows, meta_offset, meta_len))
    }

    fn parse_meta(&self, meta: &[u8], rows: u64, frames_end: u64, header: &MemoryHeader) -> Result<Vec<SegmentRow>> {
        let fit = meta.len() as u64 / (MIN_ROW_LEN + 4 * header.retrieval_input_dim as u64);
        if rows > fit {
            return Err(MemoryError::corrupt(
                &self.path,
                format!("the footer counts {rows} rows, its {}-byte metadata holds at most {fit}", meta.len()),
            ));
        }
        let mut r = ByteReader::new(meta, &self.path, "segment metadata");
        let mut out = Vec::with_capacity(rows as usize);
        for row in 0..rows {
            let id = r.str()?;
            let action = r.str()?;
            let justification = r.str()?;
            let source = r.str()?;
            let mut flat = [0f64; FLAT_LEN];
            r.f64s_into(&mut flat)?;
            let input_dim = r.u32()?;
            if input_dim != header.retrieval_input_dim {
                return Err(self.bad_row(
                    row,
                    &id,
                    format!(
                        "retrieval input has {input_dim} values, the memory's width is {}",
                        header.retrieval_input_dim
                    ),
                ));
            }
            let retrieval_input = r.f32_vec(input_dim as usize)?;
            let geometry = [r.u32()?, r.u32()?, r.u32()?];
            let g = header.frames;
            if geometry != [g.t, g.h, g.w] {
                return Err(self.bad_row(
                    row,
                    &id,
                    format!("frame geometry {geometry:?} differs from the memory's {g:?}"),
                ));
            }
            let frames = FramesLocation { offset: r.u64()?, len: r.u64()?, crc: r.u32()? };
            let end = frames.offset.checked_add(frames.len);
            if frames.len != g.byte_len() || frames.offset < PREAMBLE_LEN || end.is_none_or(|e| e > frames_end) {
                return Err(self.bad_row(
                    row,
                    &id,
                    format!("frames at {}+{} do not fit the frame region or geometry", frames.offset, frames.len),
                ));
            }
            out.push(SegmentRow {
                record: EntryRecord { id, action, justification, source, signals: Signals::from_flat(&flat) },
                retrieval_input,
                frames,
            });
        }
        if !r.is_at_end() {
            return Err(MemoryError::corrupt(&self.path, "metadata has trailing bytes"));
        }
        Ok(out)
    }

    fn bad_row(&self, row: u64, id: &str, detail: String) -> MemoryError {
        MemoryError::corrupt(&self.path, format!("row {row} (id {id:?}): {detail}"))
    }

    /// Reads and checksums one entry's frames.
    pub(crate) fn read_frames(&self, id: &str, loc: FramesLocation, header: &MemoryHeader) -> Result<Frames> {
        let data = self.read_at(loc.offset, loc.len)?;
        if crc32(&data) != loc.crc {
            return Err(MemoryError::corrupt(&self.path, format!("frames of entry {id:?} fail their checksum")));
        }
        let g = header.frames;
        Ok(Frames { t: g.t, h: g.h, w: g.w, data })
    }

    fn read_at(&self, offset: u64, len: u64) -> Result<Vec<u8>> {
        let mut buf = vec![0u8; len as usize];
        self.file.read_exact_at(&mut buf, offset).map_err(|e| MemoryError::io(&self.path, e))?;
        Ok(buf)
    }
}

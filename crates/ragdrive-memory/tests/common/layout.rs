//! The on-disk layout of docs/memory-format.md, as far as tests need it to edit files
//! and seal them again (recompute their checksums) so that an edit reaches the checks
//! behind the checksums.

/// Segment footer length: rows, metadata offset, metadata length, two CRCs, end magic.
pub const SEGMENT_FOOTER_LEN: usize = 40;
/// Embedding file header length.
pub const EMB_HEADER_LEN: usize = 32;
/// MANIFEST preamble length (magic, version, body length, body CRC).
pub const MANIFEST_PREAMBLE_LEN: usize = 24;

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
}

/// (metadata offset, metadata length) from a segment's footer.
pub fn segment_meta(bytes: &[u8]) -> (usize, usize) {
    let footer = bytes.len() - SEGMENT_FOOTER_LEN;
    (u64_at(bytes, footer + 8) as usize, u64_at(bytes, footer + 16) as usize)
}

/// Offset of the 32 signal values of the first metadata row (after its four strings).
pub fn first_row_signals(bytes: &[u8]) -> usize {
    let (mut at, _) = segment_meta(bytes);
    for _ in 0..4 {
        at += 4 + u32_at(bytes, at) as usize;
    }
    at
}

/// Offset of the first row's retrieval input values (after the signals and the count).
pub fn first_row_retrieval_input(bytes: &[u8]) -> usize {
    first_row_signals(bytes) + 32 * 8 + 4
}

/// Recomputes a segment's metadata and footer CRCs from its footer's offsets, where they
/// still lie inside the file.
pub fn seal_segment(bytes: &mut [u8]) {
    if bytes.len() < SEGMENT_FOOTER_LEN {
        return;
    }
    let footer = bytes.len() - SEGMENT_FOOTER_LEN;
    let (meta, meta_len) = segment_meta(bytes);
    if let Some(end) = meta.checked_add(meta_len).filter(|&end| end <= bytes.len()) {
        let crc = crc32fast::hash(&bytes[meta..end]);
        bytes[footer + 24..footer + 28].copy_from_slice(&crc.to_le_bytes());
    }
    let crc = crc32fast::hash(&bytes[footer..footer + 28]);
    bytes[footer + 28..footer + 32].copy_from_slice(&crc.to_le_bytes());
}

/// Recomputes an embedding file's payload and header CRCs.
pub fn seal_embeddings(bytes: &mut [u8]) {
    if bytes.len() < EMB_HEADER_LEN {
        return;
    }
    let crc = crc32fast::hash(&bytes[EMB_HEADER_LEN..]);
    bytes[24..28].copy_from_slice(&crc.to_le_bytes());
    let crc = crc32fast::hash(&bytes[..28]);
    bytes[28..32].copy_from_slice(&crc.to_le_bytes());
}

/// Recomputes the MANIFEST body length and CRC from the bytes after the preamble.
pub fn seal_manifest(bytes: &mut [u8]) {
    if bytes.len() < MANIFEST_PREAMBLE_LEN {
        return;
    }
    let body = &bytes[MANIFEST_PREAMBLE_LEN..];
    let (len, crc) = (body.len() as u64, crc32fast::hash(body));
    bytes[12..20].copy_from_slice(&len.to_le_bytes());
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
}

/// Recomputes a video cache file's header and payload CRCs (header: magic, version,
/// rows, width, id, fingerprint, payload CRC, header CRC; then the payload), where its
/// string lengths still fit the file.
pub fn seal_cache(bytes: &mut [u8]) {
    let mut at = 20;
    for _ in 0..2 {
        if at + 4 > bytes.len() {
            return;
        }
        at = match (at + 4).checked_add(u32_at(bytes, at) as usize) {
            Some(next) if next <= bytes.len() => next,
            _ => return,
        };
    }
    if at + 8 > bytes.len() {
        return;
    }
    let crc = crc32fast::hash(&bytes[at + 8..]);
    bytes[at..at + 4].copy_from_slice(&crc.to_le_bytes());
    let crc = crc32fast::hash(&bytes[..at + 4]);
    bytes[at + 4..at + 8].copy_from_slice(&crc.to_le_bytes());
}

//! Damaged, truncated and foreign files give a clear error naming the file, never a
//! panic or wrong data.

mod common;

use ragdrive_core::progress::Silent;
use std::path::{Path, PathBuf};

use common::*;
use ragdrive_memory::{DuplicatePolicy, Memory, MemoryError};

/// A memory with two segments of two entries each.
fn sample(scratch: &Scratch) -> PathBuf {
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    mem.append(&[entry("c", 3), entry("d", 4)], DuplicatePolicy::Refuse, &Silent).unwrap();
    scratch.mem()
}

fn file_ending(dir: &Path, suffix: &str) -> PathBuf {
    let name = file_names(dir).into_iter().find(|n| n.starts_with("seg-00000001") && n.contains(suffix)).unwrap();
    dir.join(name)
}

fn edit(path: &Path, f: impl FnOnce(&mut Vec<u8>)) {
    let mut bytes = std::fs::read(path).unwrap();
    f(&mut bytes);
    std::fs::write(path, bytes).unwrap();
}

fn open_err(dir: &Path) -> MemoryError {
    match Memory::open(dir) {
        Ok(_) => panic!("opening {} should fail", dir.display()),
        Err(e) => e,
    }
}

/// The manifest in its binary envelope around `body`.
fn manifest_bytes(version: u32, body: &[u8]) -> Vec<u8> {
    let mut out = b"RDMEMMAN".to_vec();
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    out.extend_from_slice(body);
    out
}

fn manifest_body(dir: &Path) -> String {
    let bytes = std::fs::read(dir.join("MANIFEST")).unwrap();
    String::from_utf8(bytes[24..].to_vec()).unwrap()
}

#[test]
fn missing_directory_plain_file_and_empty_directory_are_not_memories() {
    let scratch = Scratch::new("notmem");
    let err = open_err(&scratch.path.join("nope"));
    assert!(err.to_string().contains("does not exist"), "{err}");
    let file = scratch.path.join("file");
    std::fs::write(&file, "hello").unwrap();
    let err = open_err(&file);
    assert!(err.to_string().contains("is a file"), "{err}");
    let err = open_err(&scratch.path);
    assert!(err.to_string().contains("no MANIFEST"), "{err}");
}

#[test]
fn manifest_damage() {
    let scratch = Scratch::new("manifest");
    let dir = sample(&scratch);
    let manifest = dir.join("MANIFEST");
    let original = std::fs::read(&manifest).unwrap();

    edit(&manifest, |b| b.truncate(b.len() / 2));
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("MANIFEST"), "{err}");

    std::fs::write(&manifest, b"").unwrap();
    assert!(matches!(open_err(&dir), MemoryError::Truncated { .. }));

    std::fs::write(&manifest, &original).unwrap();
    edit(&manifest, |b| {
        let i = b.len() - 20;
        b[i] ^= 0x01;
    });
    let err = open_err(&dir);
    assert!(err.to_string().contains("checksum"), "{err}");

    std::fs::write(&manifest, b"\x89PNG\r\n\x1a\n0000000000000000000000000").unwrap();
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Foreign { .. }), "{err}");
    assert!(err.to_string().contains("89 50 4e 47"), "{err}");

    std::fs::write(&manifest, &original).unwrap();
    edit(&manifest, |b| b[8..12].copy_from_slice(&99u32.to_le_bytes()));
    let err = open_err(&dir);
    assert!(
        matches!(err, MemoryError::UnsupportedVersion { found: 99, supported: ragdrive_memory::FORMAT_VERSION, .. }),
        "{err}"
    );

    std::fs::write(&manifest, &original).unwrap();
    edit(&manifest, |b| b.extend_from_slice(b"junk"));
    assert!(matches!(open_err(&dir), MemoryError::Corrupt { .. }));

    std::fs::write(&manifest, &original).unwrap();
    Memory::open(&dir).unwrap();
}

#[test]
fn manifest_with_valid_checksum_but_bad_content_is_rejected() {
    let scratch = Scratch::new("manifest-content");
    let dir = sample(&scratch);
    let body = manifest_body(&dir);
    let escaping = body.replacen("seg-00000001.data", "../../etc/passwd", 1);
    std::fs::write(dir.join("MANIFEST"), manifest_bytes(ragdrive_memory::FORMAT_VERSION, escaping.as_bytes())).unwrap();
    let err = open_err(&dir);
    assert!(err.to_string().contains("not a plain file name"), "{err}");

    let unknown = body.replacen("\"generation\"", "\"surprise\": 1, \"generation\"", 1);
    std::fs::write(dir.join("MANIFEST"), manifest_bytes(ragdrive_memory::FORMAT_VERSION, unknown.as_bytes())).unwrap();
    let err = open_err(&dir);
    assert!(err.to_string().contains("does not parse"), "{err}");

    std::fs::write(dir.join("MANIFEST"), manifest_bytes(ragdrive_memory::FORMAT_VERSION, b"{not json")).unwrap();
    assert!(matches!(open_err(&dir), MemoryError::Corrupt { .. }));
}

#[test]
fn manifest_rolled_back_below_its_files_is_rejected_and_nothing_is_overwritten() {
    let scratch = Scratch::new("manifest-rollback");
    let dir = sample(&scratch);
    let body = manifest_body(&dir);
    assert!(body.contains("\"generation\": 2"), "{body}");
    let rolled_back = body.replacen("\"generation\": 2", "\"generation\": 1", 1);
    std::fs::write(dir.join("MANIFEST"), manifest_bytes(ragdrive_memory::FORMAT_VERSION, rolled_back.as_bytes()))
        .unwrap();
    let before: Vec<(String, Vec<u8>)> =
        file_names(&dir).into_iter().map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap())).collect();
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("rolled back"), "{err}");
    assert!(err.to_string().contains("seg-00000002.data"), "{err}");
    let after: Vec<(String, Vec<u8>)> =
        file_names(&dir).into_iter().map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap())).collect();
    assert_eq!(before, after, "a refused open must leave every file as it was");
}

#[test]
fn segment_damage() {
    let scratch = Scratch::new("segment");
    let dir = sample(&scratch);
    let seg = file_ending(&dir, ".data");
    let original = std::fs::read(&seg).unwrap();
    let restore = || std::fs::write(&seg, &original).unwrap();

    edit(&seg, |b| b.truncate(b.len() - 10));
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("seg-00000001.data"), "{err}");

    restore();
    edit(&seg, |b| b.truncate(10));
    assert!(matches!(open_err(&dir), MemoryError::Truncated { .. }));

    // Metadata sits just before the 40-byte footer.
    restore();
    edit(&seg, |b| {
        let i = b.len() - 41;
        b[i] ^= 0x10;
    });
    let err = open_err(&dir);
    assert!(err.to_string().contains("metadata checksum"), "{err}");

    restore();
    edit(&seg, |b| {
        let i = b.len() - 20;
        b[i] ^= 0x10;
    });
    let err = open_err(&dir);
    assert!(err.to_string().contains("footer"), "{err}");

    restore();
    edit(&seg, |b| b[8..12].copy_from_slice(&7u32.to_le_bytes()));
    assert!(matches!(open_err(&dir), MemoryError::UnsupportedVersion { found: 7, .. }));

    restore();
    edit(&seg, |b| b[..8].copy_from_slice(b"GIF89a\0\0"));
    assert!(matches!(open_err(&dir), MemoryError::Foreign { kind: "segment", .. }));

    restore();
    std::fs::remove_file(&seg).unwrap();
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Io { .. }) && err.to_string().contains("seg-00000001.data"), "{err}");

    // Flipped frame bytes: open succeeds (frames are checked on read), reading fails.
    restore();
    edit(&seg, |b| b[16 + 5] ^= 0xff);
    let mem = Memory::open(&dir).unwrap();
    let err = mem.entry(0).unwrap_err();
    assert!(err.to_string().contains("frames of entry \"a\""), "{err}");
    assert!(mem.verify(&Silent).is_err());
    assert!(mem.entry(1).is_ok() && mem.entry(2).is_ok());
}

#[test]
fn embedding_file_damage() {
    let scratch = Scratch::new("emb");
    let dir = sample(&scratch);
    let emb = file_ending(&dir, ".emb-");
    let original = std::fs::read(&emb).unwrap();

    edit(&emb, |b| b.truncate(b.len() - 4));
    let err = open_err(&dir);
    assert!(matches!(err, MemoryError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains(".emb-"), "{err}");

    std::fs::write(&emb, &original).unwrap();
    edit(&emb, |b| {
        let i = b.len() - 3;
        b[i] ^= 0x01;
    });
    assert!(open_err(&dir).to_string().contains("payload checksum"));

    std::fs::write(&emb, &original).unwrap();
    edit(&emb, |b| b[12] ^= 0x01);
    assert!(open_err(&dir).to_string().contains("header checksum"));

    std::fs::write(&emb, &original).unwrap();
    Memory::open(&dir).unwrap().verify(&Silent).unwrap();
}

#[test]
fn out_of_range_entry_is_an_error() {
    let scratch = Scratch::new("range");
    let dir = sample(&scratch);
    let mem = Memory::open(&dir).unwrap();
    let err = mem.entry(4).unwrap_err();
    assert!(err.to_string().contains("out of range"), "{err}");
}

//! Regression tests: texts that would change the prompt's structure, non-finite stored
//! values that only `verify` can see, rebuilding damaged embedding files, and a writer
//! that waits for the lock.

mod common;

use common::layout::*;
use common::*;
use ragdrive_core::progress::Silent;
use ragdrive_memory::{DuplicatePolicy, Memory, MemoryError};
use std::path::{Path, PathBuf};

fn only_file(dir: &Path, part: &str) -> PathBuf {
    let names: Vec<String> = file_names(dir).into_iter().filter(|n| n.contains(part)).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    dir.join(&names[0])
}

fn edit(path: &Path, f: impl FnOnce(&mut Vec<u8>)) {
    let mut bytes = std::fs::read(path).unwrap();
    f(&mut bytes);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn texts_that_would_change_the_prompt_are_refused_on_append() {
    let scratch = Scratch::new("markers");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    for marker in ["<video>", "<s>", "</s>", "<unk>"] {
        let mut e = entry("x", 1);
        e.action = format!("The car {marker} stops");
        let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
        assert!(matches!(err, MemoryError::InvalidEntry { field: "action", .. }), "{err}");
        assert!(err.to_string().contains(marker) && err.to_string().contains("\"x\""), "{err}");
        let mut e = entry("y", 2);
        e.justification = format!("because{marker}");
        let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
        assert!(matches!(err, MemoryError::InvalidEntry { field: "justification", .. }), "{err}");
    }
    // Angle brackets as such are fine.
    let mut e = entry("z", 3);
    e.action = "The car stays <5 m behind".into();
    mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap();
}

/// A memory of one segment with entries "a" and "b".
fn one_segment(scratch: &Scratch) -> PathBuf {
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    scratch.mem()
}

#[test]
fn verify_rejects_non_finite_stored_values_naming_entry_and_field() {
    let scratch = Scratch::new("verify-nan");
    let dir = one_segment(&scratch);
    let seg = only_file(&dir, ".data");
    let emb = only_file(&dir, ".emb-");
    let (seg_bytes, emb_bytes) = (std::fs::read(&seg).unwrap(), std::fs::read(&emb).unwrap());
    let signal = first_row_signals(&seg_bytes);
    let input = first_row_retrieval_input(&seg_bytes);
    let cases: [(&Path, usize, Vec<u8>, &str); 4] = [
        (&seg, signal + 8 * 3, f64::NAN.to_le_bytes().to_vec(), "signals"),
        (&seg, signal + 8 * 31, f64::INFINITY.to_le_bytes().to_vec(), "signals"),
        (&seg, input + 4 * 5, f32::NAN.to_le_bytes().to_vec(), "retrieval_input"),
        (&emb, EMB_HEADER_LEN + 4 * 2, f32::NEG_INFINITY.to_le_bytes().to_vec(), "embedding"),
    ];
    for (path, at, value, field) in cases {
        std::fs::write(&seg, &seg_bytes).unwrap();
        std::fs::write(&emb, &emb_bytes).unwrap();
        edit(path, |b| {
            b[at..at + value.len()].copy_from_slice(&value);
            if path == seg.as_path() {
                seal_segment(b)
            } else {
                seal_embeddings(b)
            }
        });
        let mem = Memory::open(&dir).unwrap();
        let err = mem.verify(&Silent).unwrap_err().to_string();
        assert!(err.contains("\"a\"") && err.contains(&format!("`{field}`")), "{field}: {err}");
        let file = path.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(file), "names the file: {err}");
    }
    std::fs::write(&seg, &seg_bytes).unwrap();
    std::fs::write(&emb, &emb_bytes).unwrap();
    Memory::open(&dir).unwrap().verify(&Silent).unwrap();
}

#[test]
fn damaged_or_missing_embedding_files_are_rebuilt_by_reembedding() {
    let scratch = Scratch::new("reembed-damaged");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    mem.append(&[entry("c", 3)], DuplicatePolicy::Refuse, &Silent).unwrap();
    let dir = scratch.mem();
    let before = Memory::open(&dir).unwrap();
    let records = before.records().to_vec();
    let inputs = before.retrieval_inputs().to_vec();
    let embs: Vec<PathBuf> =
        file_names(&dir).into_iter().filter(|n| n.contains(".emb-")).map(|n| dir.join(n)).collect();
    assert_eq!(embs.len(), 2);
    edit(&embs[0], |b| b[EMB_HEADER_LEN + 3] ^= 0x40);
    std::fs::remove_file(&embs[1]).unwrap();
    let err = Memory::open(&dir).err().unwrap().to_string();
    assert!(err.contains("payload checksum") && err.contains("memory reembed"), "normal open refuses: {err}");

    let damaged = Memory::open_for_reembed(&dir).unwrap();
    assert_eq!(damaged.damaged_embedding_files().len(), 2);
    assert_eq!((damaged.len(), damaged.records(), damaged.retrieval_inputs()), (3, &records[..], &inputs[..]));
    let rows: Vec<f32> = (0..3).flat_map(|i| unit(50 + i, 8)).collect();
    let rebuilt = damaged.replace_embeddings(8, &rows, "retriever-2", &Silent).unwrap();
    assert_eq!(rebuilt.embeddings(), &rows[..]);

    let reopened = Memory::open(&dir).unwrap();
    reopened.verify(&Silent).unwrap();
    assert_eq!(reopened.records(), &records[..]);
    assert_eq!(reopened.retrieval_inputs(), &inputs[..]);
    assert_eq!(reopened.embeddings(), &rows[..]);
    assert_eq!(reopened.header().retriever_fingerprint, "retriever-2");
    for (i, e) in [entry("a", 1), entry("b", 2), entry("c", 3)].iter().enumerate() {
        assert_eq!(reopened.frames(i).unwrap(), e.frames, "frames of {} intact", e.id);
    }
    // A whole memory opens for re-embedding too, with nothing set aside.
    assert!(Memory::open_for_reembed(&dir).unwrap().damaged_embedding_files().is_empty());
    // Anything but the embeddings must still be whole.
    let seg = file_names(&dir).into_iter().find(|n| n.ends_with(".data")).unwrap();
    edit(&dir.join(seg), |b| b.truncate(b.len() - 1));
    assert!(Memory::open_for_reembed(&dir).is_err());
}

#[test]
fn a_waiting_writer_appends_after_the_holder_commits() {
    use std::sync::mpsc;
    use std::time::{Duration, Instant};
    let scratch = Scratch::new("wait-lock");
    let dir = scratch.mem();
    Memory::create(&dir, header()).unwrap();
    let (locked_tx, locked_rx) = mpsc::channel();
    std::thread::scope(|s| {
        let holder = s.spawn(|| {
            let mut mem = Memory::open(&dir).unwrap();
            let mut appender = mem.begin_append(DuplicatePolicy::Refuse).unwrap();
            appender.push(&entry("first", 1)).unwrap();
            locked_tx.send(()).unwrap();
            std::thread::sleep(Duration::from_millis(400));
            appender.commit().unwrap();
        });
        locked_rx.recv().unwrap();
        let mut waiter = Memory::open(&dir).unwrap();
        let err = waiter.append(&[entry("x", 9)], DuplicatePolicy::Refuse, &Silent).unwrap_err();
        assert!(matches!(err, MemoryError::Locked { .. }), "without waiting: {err}");
        let start = Instant::now();
        let mut appender = waiter.begin_append_waiting(DuplicatePolicy::Refuse, Duration::from_secs(20)).unwrap();
        assert!(start.elapsed() >= Duration::from_millis(200), "got the lock while it was held");
        appender.push(&entry("second", 2)).unwrap();
        // The holder's entry is visible to the waiter, so a duplicate of it is refused.
        let err = appender.push(&entry("first", 3)).unwrap_err();
        assert!(matches!(err, MemoryError::DuplicateId { .. }), "{err}");
        appender.commit().unwrap();
        holder.join().unwrap();
    });
    let ids: Vec<String> = Memory::open(&dir).unwrap().records().iter().map(|r| r.id.clone()).collect();
    assert_eq!(ids, ["first", "second"]);
}

#[test]
fn a_waiting_writer_gives_up_after_its_timeout() {
    use std::time::{Duration, Instant};
    let scratch = Scratch::new("wait-timeout");
    let mut holder = Memory::create(scratch.mem(), header()).unwrap();
    let mut waiter = Memory::open(scratch.mem()).unwrap();
    let _appender = holder.begin_append(DuplicatePolicy::Refuse).unwrap();
    let start = Instant::now();
    let err = waiter.begin_append_waiting(DuplicatePolicy::Refuse, Duration::from_millis(150)).err().unwrap();
    let waited = start.elapsed();
    assert!(matches!(err, MemoryError::LockWaitTimedOut { .. }), "{err}");
    assert!(waited >= Duration::from_millis(150) && waited < Duration::from_secs(5), "{waited:?}");
    assert!(err.to_string().contains("stayed locked") && err.to_string().contains("LOCK"), "{err}");
}

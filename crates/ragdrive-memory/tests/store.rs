//! Round trips, appends, duplicates, re-embedding and the video cache.

mod common;

use common::*;
use ragdrive_core::progress::Silent;
use ragdrive_memory::{DuplicatePolicy, Memory, MemoryError, VideoCache};

#[test]
fn create_append_reopen_round_trips_every_field() {
    let scratch = Scratch::new("roundtrip");
    let entries: Vec<_> = (0..5).map(|i| entry(&format!("clip-{i}"), i)).collect();
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    assert!(mem.is_empty());
    let summary = mem.append(&entries[..3], DuplicatePolicy::Refuse, &Silent).unwrap();
    assert_eq!((summary.added, summary.replaced), (3, 0));
    mem.append(&entries[3..], DuplicatePolicy::Refuse, &Silent).unwrap();

    let reopened = Memory::open(scratch.mem()).unwrap();
    assert_eq!(reopened.len(), 5);
    assert_eq!(reopened.segment_count(), 2);
    assert_eq!(reopened.header(), &header());
    for (i, e) in entries.iter().enumerate() {
        assert_eq!(&reopened.entry(i).unwrap(), e);
        assert_eq!(reopened.find_id(&e.id), Some(i));
    }
    let flat: Vec<f32> = entries.iter().flat_map(|e| e.embedding.clone()).collect();
    assert_eq!(reopened.embeddings(), &flat[..]);
    let inputs: Vec<f32> = entries.iter().flat_map(|e| e.retrieval_input.clone()).collect();
    assert_eq!(reopened.retrieval_inputs(), &inputs[..]);
    reopened.verify(&Silent).unwrap();
    assert_eq!(reopened.find_id("missing"), None);
}

#[test]
fn create_refuses_an_existing_memory_and_a_non_empty_directory() {
    let scratch = Scratch::new("create");
    Memory::create(scratch.mem(), header()).unwrap();
    let err = Memory::create(scratch.mem(), header()).err().unwrap();
    assert!(matches!(err, MemoryError::AlreadyExists { .. }), "{err}");
    std::fs::write(scratch.path.join("notes.txt"), "x").unwrap();
    let err = Memory::create(&scratch.path, header()).err().unwrap();
    assert!(err.to_string().contains("not empty"), "{err}");
}

#[test]
fn duplicate_ids_are_refused_without_writing_anything() {
    let scratch = Scratch::new("dup");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    let before = file_names(&scratch.mem());
    let err = mem.append(&[entry("c", 3), entry("a", 4)], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(matches!(err, MemoryError::DuplicateId { ref id, existing: 0 } if id == "a"), "{err}");
    assert_eq!(file_names(&scratch.mem()), before, "a refused append leaves no file behind");
    assert_eq!(Memory::open(scratch.mem()).unwrap().len(), 2);

    let err = mem.append(&[entry("d", 5), entry("d", 6)], DuplicatePolicy::Replace, &Silent).unwrap_err();
    assert!(matches!(err, MemoryError::DuplicateInBatch { first: 0, second: 1, .. }), "{err}");
}

#[test]
fn replace_supersedes_the_old_entry_and_moves_it_to_the_end() {
    let scratch = Scratch::new("replace");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    let new_a = entry("a", 10);
    let summary = mem.append(&[new_a.clone(), entry("c", 3)], DuplicatePolicy::Replace, &Silent).unwrap();
    assert_eq!((summary.added, summary.replaced), (1, 1));
    let reopened = Memory::open(scratch.mem()).unwrap();
    let ids: Vec<&str> = reopened.records().iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["b", "a", "c"]);
    assert_eq!(reopened.entry(1).unwrap(), new_a);
    assert_eq!(reopened.embedding(0), &entry("b", 2).embedding[..]);

    // Replacing every row of a segment drops it (and its files) entirely.
    mem.append(&[entry("b", 20)], DuplicatePolicy::Replace, &Silent).unwrap();
    let reopened = Memory::open(scratch.mem()).unwrap();
    assert_eq!(reopened.segment_count(), 2);
    assert!(!file_names(&scratch.mem()).iter().any(|n| n.starts_with("seg-00000001")));
    reopened.verify(&Silent).unwrap();
}

#[test]
fn invalid_entries_name_the_field() {
    let scratch = Scratch::new("invalid");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    let mut e = entry("x", 1);
    e.embedding[0] += 0.5;
    let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("`embedding`") && err.to_string().contains("normalised"), "{err}");
    let mut e = entry("x", 1);
    e.retrieval_input.pop();
    let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("`retrieval_input`"), "{err}");
    let mut e = entry("x", 1);
    e.signals.course[7] = f64::NAN;
    let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("`signals`"), "{err}");
    let mut e = entry("x", 1);
    e.frames.h = 5;
    let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("`frames`"), "{err}");
    let mut e = entry("", 1);
    e.id.clear();
    let err = mem.append(&[e], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("`id`"), "{err}");
    assert!(Memory::open(scratch.mem()).unwrap().is_empty());
}

#[test]
fn an_abandoned_appender_leaves_no_trace() {
    let scratch = Scratch::new("abandon");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    let before = file_names(&scratch.mem());
    {
        let mut appender = mem.begin_append(DuplicatePolicy::Refuse).unwrap();
        appender.push(&entry("a", 1)).unwrap();
    }
    assert_eq!(file_names(&scratch.mem()), before);
    assert!(Memory::open(scratch.mem()).unwrap().is_empty());
}

#[test]
fn a_second_writer_is_locked_out_and_a_stale_handle_refuses_to_write() {
    let scratch = Scratch::new("lock");
    let mut first = Memory::create(scratch.mem(), header()).unwrap();
    let mut second = Memory::open(scratch.mem()).unwrap();
    {
        let _appender = first.begin_append(DuplicatePolicy::Refuse).unwrap();
        let err = second.append(&[entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap_err();
        assert!(matches!(err, MemoryError::Locked { .. }), "{err}");
    }
    first.append(&[entry("a", 1)], DuplicatePolicy::Refuse, &Silent).unwrap();
    let err = second.append(&[entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(matches!(err, MemoryError::Stale { opened: 0, current: 1, .. }), "{err}");
}

#[test]
fn replace_embeddings_changes_width_and_fingerprint_atomically() {
    let scratch = Scratch::new("reembed");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    mem.append(&[entry("c", 3), entry("a", 4)], DuplicatePolicy::Replace, &Silent).unwrap();
    let new_dim = 8usize;
    let rows: Vec<f32> = (0..3).flat_map(|i| unit(100 + i, new_dim)).collect();

    let err = mem.replace_embeddings(8, &rows[..8], "r2", &Silent).unwrap_err();
    assert!(matches!(err, MemoryError::InvalidArgument(_)), "{err}");
    let mut bad = rows.clone();
    bad[9] = 3.0;
    let err = mem.replace_embeddings(8, &bad, "r2", &Silent).unwrap_err();
    assert!(err.to_string().contains("\"c\""), "names the entry: {err}");
    assert_eq!(Memory::open(scratch.mem()).unwrap().header().embedding_dim, DIM);

    mem.replace_embeddings(8, &rows, "r2", &Silent).unwrap();
    let reopened = Memory::open(scratch.mem()).unwrap();
    assert_eq!(reopened.header().embedding_dim, 8);
    assert_eq!(reopened.header().retriever_fingerprint, "r2");
    assert_eq!(reopened.embeddings(), &rows[..]);
    let ids: Vec<&str> = reopened.records().iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["b", "c", "a"]);
    // Old embedding files are gone: one data and one embedding file per segment.
    let names = file_names(&scratch.mem());
    assert_eq!(names.iter().filter(|n| n.contains(".emb-")).count(), 2, "{names:?}");
    // And new entries must now have the new width.
    let err = mem.append(&[entry("d", 5)], DuplicatePolicy::Refuse, &Silent).unwrap_err();
    assert!(err.to_string().contains("width is 8"), "{err}");
}

#[test]
fn video_cache_hits_misses_and_invalidates_on_a_new_fingerprint() {
    let scratch = Scratch::new("cache");
    let mem = Memory::create(scratch.mem(), header()).unwrap();
    let cache = VideoCache::new(mem.dir());
    assert_eq!(cache.get("a", "m1"), None);
    let data = values(5, 6);
    cache.put("a", "m1", 2, 3, &data).unwrap();
    cache.put("b/with spaces", "m1", 1, 3, &data[..3]).unwrap();
    let hit = cache.get("a", "m1").unwrap();
    assert_eq!((hit.rows, hit.width, &hit.data[..]), (2, 3, &data[..]));
    assert_eq!(cache.get("b/with spaces", "m1").unwrap().data, &data[..3]);
    assert_eq!(cache.get("a", "m2"), None);
    assert!(cache.put("a", "m1", 2, 2, &data).is_err());

    cache.put("c", "m2", 1, 3, &data[..3]).unwrap();
    assert_eq!(cache.get("a", "m1"), None, "a new fingerprint invalidates the old ones");
    assert!(cache.get("c", "m2").is_some());

    // A corrupt cache file is a miss and is removed.
    let dir = scratch.mem().join("cache");
    let fp_dir = std::fs::read_dir(&dir).unwrap().next().unwrap().unwrap().path();
    let file = std::fs::read_dir(&fp_dir).unwrap().next().unwrap().unwrap().path();
    let mut bytes = std::fs::read(&file).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40;
    std::fs::write(&file, bytes).unwrap();
    assert_eq!(cache.get("c", "m2"), None);
    assert!(!file.exists());
    assert!(cache.disk_bytes() == 0);

    // The memory itself is untouched by cache activity.
    assert!(Memory::open(scratch.mem()).unwrap().is_empty());
    cache.clear().unwrap();
}

#[test]
fn readers_racing_a_re_embedding_writer_always_see_a_whole_state() {
    const SEGMENTS: u64 = 24;
    let scratch = Scratch::new("race");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    // Many small segments make a reader's load long enough to overlap a commit.
    for i in 0..SEGMENTS {
        mem.append(&[entry(&format!("e{i}"), i)], DuplicatePolicy::Refuse, &Silent).unwrap();
    }
    let dir = scratch.mem();
    std::thread::scope(|s| {
        let writer = s.spawn(move || {
            for round in 0..30u64 {
                let dim = if round % 2 == 0 { 8 } else { 16 };
                let rows: Vec<f32> = (0..SEGMENTS).flat_map(|i| unit(round * 100 + i, dim)).collect();
                mem.replace_embeddings(dim as u32, &rows, &format!("d{dim}"), &Silent).unwrap();
            }
        });
        while !writer.is_finished() {
            let m = Memory::open(&dir).unwrap();
            let dim = m.header().embedding_dim;
            if m.generation() > SEGMENTS {
                assert_eq!(m.header().retriever_fingerprint, format!("d{dim}"));
            }
            assert_eq!(m.embeddings().len(), SEGMENTS as usize * dim as usize);
        }
    });
}

//! A writer process killed (SIGKILL) in the middle of an append, or one whose writes
//! start failing (a file-size limit, standing in for a full disk), leaves the memory at
//! its last commit. The test binary re-runs itself as the writer: `child_writer` and
//! `child_out_of_space` do nothing unless `CHILD_ENV` names a memory.

mod common;

use ragdrive_core::progress::Silent;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use ragdrive_memory::{DuplicatePolicy, FrameGeometry, Memory, MemoryEntry};

const CHILD_ENV: &str = "RAGDRIVE_MEMORY_CRASH_CHILD_DIR";
/// Size limit for the out-of-space child, in the 512-byte blocks of dash's `ulimit -f`:
/// more than one BIG entry, much less than a batch.
const FILE_SIZE_LIMIT_BLOCKS: u32 = 64;
const BATCH: usize = 12;
const BIG: FrameGeometry = FrameGeometry { t: 8, h: 32, w: 32 };
const INITIAL: usize = 3;

fn batch_id(batch: usize, i: usize) -> String {
    format!("b{batch}-{i}")
}

#[test]
fn child_writer() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut mem = Memory::open(&dir).unwrap();
    for batch in 0.. {
        let mut appender = mem.begin_append(DuplicatePolicy::Refuse).unwrap();
        for i in 0..BATCH {
            let seed = (batch * BATCH + i) as u64;
            appender.push(&entry_with(&batch_id(batch, i), seed, BIG)).unwrap();
            // Spend most of the time between the first write and the commit.
            std::thread::sleep(Duration::from_millis(2));
        }
        appender.commit().unwrap();
        println!("COMMITTED {}", mem.len());
    }
}

fn big_batch(batch: usize) -> Vec<MemoryEntry> {
    (0..BATCH).map(|i| entry_with(&batch_id(batch, i), (batch * BATCH + i) as u64, BIG)).collect()
}

/// Runs under a file-size limit with SIGXFSZ ignored, so writes past the limit fail
/// with EFBIG the way they fail with ENOSPC on a full disk.
#[test]
fn child_out_of_space() {
    let Ok(dir) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut mem = Memory::open(&dir).unwrap();
    let before = mem.len();
    let err = mem.append(&big_batch(0), DuplicatePolicy::Refuse, &Silent).unwrap_err();
    println!("APPEND FAILED: {err}");
    assert_eq!(Memory::open(&dir).unwrap().len(), before);
    assert!(!file_names(Path::new(&dir)).iter().any(|n| n.starts_with(".tmp-")));
    // A write that fits still works afterwards.
    mem.append(&[entry_with("small", 5, BIG)], DuplicatePolicy::Refuse, &Silent).unwrap();
    println!("STATE OK {}", Memory::open(&dir).unwrap().len());
}

#[test]
fn a_failing_write_mid_append_leaves_the_last_commit_intact() {
    let scratch = Scratch::new("nospace");
    let mut mem = Memory::create(scratch.mem(), header_with(BIG)).unwrap();
    let initial: Vec<_> = (0..INITIAL).map(|i| entry_with(&format!("init-{i}"), 1000 + i as u64, BIG)).collect();
    mem.append(&initial, DuplicatePolicy::Refuse, &Silent).unwrap();
    let script = format!(
        "trap '' XFSZ; ulimit -f {FILE_SIZE_LIMIT_BLOCKS}; exec \"$0\" --exact child_out_of_space --nocapture --test-threads=1"
    );
    let output = Command::new("/bin/sh")
        .args(["-c", &script])
        .arg(std::env::current_exe().unwrap())
        .env(CHILD_ENV, scratch.mem())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "child failed: {stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    assert!(stdout.contains("APPEND FAILED") && stdout.contains("File too large"), "{stdout}");
    assert!(stdout.contains(&format!("STATE OK {}", INITIAL + 1)), "{stdout}");
    let reopened = Memory::open(scratch.mem()).unwrap();
    reopened.verify(&Silent).unwrap();
    assert_eq!(reopened.entry(0).unwrap(), initial[0]);
}

#[test]
fn killing_a_writer_mid_append_leaves_the_last_commit_intact() {
    let mut killed_mid_write = 0;
    for round in 0..6 {
        let scratch = Scratch::new("crash");
        let mut mem = Memory::create(scratch.mem(), header_with(BIG)).unwrap();
        let initial: Vec<_> = (0..INITIAL).map(|i| entry_with(&format!("init-{i}"), 1000 + i as u64, BIG)).collect();
        mem.append(&initial, DuplicatePolicy::Refuse, &Silent).unwrap();

        let child_log = scratch.path.join("writer.log");
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "child_writer", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, scratch.mem())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&child_log).unwrap())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let commits_to_see = 1 + round % 3;
        let mut seen = 0;
        let mut last_len = INITIAL;
        while seen < commits_to_see {
            let Some(line) = lines.next() else {
                let log = std::fs::read_to_string(&child_log).unwrap_or_default();
                panic!("round {round}: the writer exited early:\n{log}");
            };
            let line = line.unwrap();
            if let Some(n) = line.strip_prefix("COMMITTED ") {
                last_len = n.parse().unwrap();
                seen += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(3 + 7 * round as u64));
        child.kill().unwrap();
        child.wait().unwrap();

        if file_names(&scratch.mem()).iter().any(|n| n.starts_with(".tmp-")) {
            killed_mid_write += 1;
        }
        let reopened = Memory::open(scratch.mem()).unwrap();
        let len = reopened.len();
        assert!(len >= last_len, "round {round}: {len} entries, {last_len} were committed");
        assert_eq!((len - INITIAL) % BATCH, 0, "round {round}: a partial batch is visible");
        reopened.verify(&Silent).unwrap();
        for (i, e) in initial.iter().enumerate() {
            assert_eq!(&reopened.entry(i).unwrap(), e);
        }
        for k in INITIAL..len {
            let (batch, i) = ((k - INITIAL) / BATCH, (k - INITIAL) % BATCH);
            let expected = entry_with(&batch_id(batch, i), (batch * BATCH + i) as u64, BIG);
            assert_eq!(reopened.entry(k).unwrap(), expected, "round {round}, entry {k}");
        }

        // The lock died with the writer; the next append cleans up its leftovers.
        let mut mem = reopened;
        mem.append(&[entry_with("after", 9, BIG)], DuplicatePolicy::Refuse, &Silent).unwrap();
        assert!(!file_names(&scratch.mem()).iter().any(|n| n.starts_with(".tmp-")));
        assert_eq!(Memory::open(scratch.mem()).unwrap().len(), len + 1);
    }
    println!("kills that landed inside a write: {killed_mid_write} of 6");
    assert!(killed_mid_write > 0, "no kill landed inside a write; the test proved nothing");
}

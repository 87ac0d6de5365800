//! A writer process killed (SIGKILL) in the middle of an append leaves the memory at its
//! last commit. The test binary re-runs itself as the writer: `child_writer` does nothing
//! unless `CHILD_ENV` names a memory, in which case it appends batches forever.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use ragdrive_memory::{DuplicatePolicy, FrameGeometry, Memory};

const CHILD_ENV: &str = "RAGDRIVE_MEMORY_CRASH_CHILD_DIR";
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
            appender
                .push(&entry_with(&batch_id(batch, i), seed, BIG))
                .unwrap();
            // Spend most of the time between the first write and the commit.
            std::thread::sleep(Duration::from_millis(2));
        }
        appender.commit().unwrap();
        println!("COMMITTED {}", mem.len());
    }
}

#[test]
fn killing_a_writer_mid_append_leaves_the_last_commit_intact() {
    let mut killed_mid_write = 0;
    for round in 0..6 {
        let scratch = Scratch::new("crash");
        let mut mem = Memory::create(scratch.mem(), header_with(BIG)).unwrap();
        let initial: Vec<_> = (0..INITIAL)
            .map(|i| entry_with(&format!("init-{i}"), 1000 + i as u64, BIG))
            .collect();
        mem.append(&initial, DuplicatePolicy::Refuse, None).unwrap();

        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "child_writer", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, scratch.mem())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let commits_to_see = 1 + round % 3;
        let mut seen = 0;
        let mut last_len = INITIAL;
        while seen < commits_to_see {
            let line = lines.next().expect("writer exited early").unwrap();
            if let Some(n) = line.strip_prefix("COMMITTED ") {
                last_len = n.parse().unwrap();
                seen += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(3 + 7 * round as u64));
        child.kill().unwrap();
        child.wait().unwrap();

        if file_names(&scratch.mem())
            .iter()
            .any(|n| n.starts_with(".tmp-"))
        {
            killed_mid_write += 1;
        }
        let reopened = Memory::open(scratch.mem()).unwrap();
        let len = reopened.len();
        assert!(
            len >= last_len,
            "round {round}: {len} entries, {last_len} were committed"
        );
        assert_eq!(
            (len - INITIAL) % BATCH,
            0,
            "round {round}: a partial batch is visible"
        );
        reopened.verify(None).unwrap();
        for (i, e) in initial.iter().enumerate() {
            assert_eq!(&reopened.entry(i).unwrap(), e);
        }
        for k in INITIAL..len {
            let (batch, i) = ((k - INITIAL) / BATCH, (k - INITIAL) % BATCH);
            let expected = entry_with(&batch_id(batch, i), (batch * BATCH + i) as u64, BIG);
            assert_eq!(
                reopened.entry(k).unwrap(),
                expected,
                "round {round}, entry {k}"
            );
        }

        // The lock died with the writer; the next append cleans up its leftovers.
        let mut mem = reopened;
        mem.append(
            &[entry_with("after", 9, BIG)],
            DuplicatePolicy::Refuse,
            None,
        )
        .unwrap();
        assert!(!file_names(&scratch.mem())
            .iter()
            .any(|n| n.starts_with(".tmp-")));
        assert_eq!(Memory::open(scratch.mem()).unwrap().len(), len + 1);
    }
    println!("kills that landed inside a write: {killed_mid_write} of 6");
    assert!(
        killed_mid_write > 0,
        "no kill landed inside a write; the test proved nothing"
    );
}

//! `ragdrive eval --shard i/n` and `ragdrive eval merge` through the binary, on the bundled
//! demo model and the first three held-out suburb clips (one per shard of 3 by their ids),
//! without retrieval and with short answers to stay quick on lavapipe:
//! - three shards evaluated apart and merged give the unsharded run's `run.json`,
//!   predictions, references, metrics and score tables byte for byte, and its results
//!   (each line as its shard wrote it; only timings differ);
//! - merging refuses shards of other settings, a missing, duplicated or unfinished shard,
//!   naming the field, clips and directories;
//! - a shard that holds none of the clips is a finished part;
//! - `eval` refuses `--limit 0` and a bad `--shard` up front, and another shard in the
//!   same `--out`;
//! - a torn last line of `results.jsonl` is dropped with a warning and its clip redone; a
//!   bad line before the last stays an error naming it.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{copy_dir, ragdrive, ragdrive_fails, ragdrive_ok, scratch};
use serde_json::Value;

const CLIPS: &str = "3";
/// The shard of 3 of each of the first three clips: fnv1a64(id) mod 3.
const SHARD_OF: [(&str, usize); 3] = [("suburb-9001-00000", 1), ("suburb-9001-00001", 2), ("suburb-9001-00002", 0)];

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

fn manifest() -> PathBuf {
    assets().join("clips/suburb/manifest.jsonl")
}

fn model() -> PathBuf {
    assets().join("model")
}

/// `ragdrive eval` of the first `limit` clips into `out`, then `extra` flags.
fn eval_limit_args(out: &Path, limit: &str, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "eval",
        "--model",
        s(&model()),
        "--no-retrieval",
        "--data",
        s(&manifest()),
        "--max-new-tokens",
        "3",
        "--limit",
        limit,
        "--out",
        s(out),
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    args.extend(extra.iter().map(|a| a.to_string()));
    args
}

/// `ragdrive eval` of the first three clips into `out`, then `extra` flags.
fn eval_args(out: &Path, extra: &[&str]) -> Vec<String> {
    eval_limit_args(out, CLIPS, extra)
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

struct Setup {
    dir: PathBuf,
    /// The unsharded run's directory and the score tables it printed.
    whole: PathBuf,
    whole_stdout: String,
    /// The directories of shards 0, 1 and 2 of 3.
    shards: Vec<PathBuf>,
}

/// One unsharded run and its three shards, made once.
fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let dir = scratch("eval-shard");
        let whole = dir.join("whole");
        let whole_stdout = ragdrive_ok(&strs(&eval_args(&whole, &[])));
        let shards: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("shard-{i}"))).collect();
        for (i, out) in shards.iter().enumerate() {
            let shard = format!("{i}/3");
            let run = ragdrive(&strs(&eval_args(out, &["--shard", &shard])));
            let stderr = String::from_utf8_lossy(&run.stderr);
            assert!(run.status.success(), "shard {shard}: {stderr}");
            assert!(stderr.contains(&format!("shard {shard}: 1 of the 3 clips")), "{stderr}");
        }
        Setup { dir, whole, whole_stdout, shards }
    })
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A results line without what changes from run to run (the seconds each stage took).
fn answers(line: &str) -> Value {
    let mut v: Value = serde_json::from_str(line).unwrap();
    v.as_object_mut().unwrap().remove("timings");
    for turn in v["turns"].as_array_mut().unwrap() {
        let turn = turn.as_object_mut().unwrap();
        turn.remove("prefill_s");
        turn.remove("decode_s");
    }
    v
}

/// `ragdrive eval merge` of `dirs` as shards of the first `limit` clips into `out`, then
/// `extra` flags.
fn merge_limit(dirs: &[&Path], out: &Path, limit: &str, extra: &[&str]) -> Vec<String> {
    let mut args = vec!["eval".to_string(), "merge".to_string()];
    args.extend(dirs.iter().map(|d| s(d).to_string()));
    args.extend(["--out", s(out), "--limit", limit].iter().map(|a| a.to_string()));
    args.extend(extra.iter().map(|a| a.to_string()));
    args
}

/// `ragdrive eval merge` of `dirs` as shards of the first three clips.
fn merge(dirs: &[&Path], out: &Path, extra: &[&str]) -> Vec<String> {
    merge_limit(dirs, out, CLIPS, extra)
}

fn shard_refs(st: &Setup) -> Vec<&Path> {
    st.shards.iter().map(PathBuf::as_path).collect()
}

#[test]
fn three_shards_merged_equal_one_unsharded_run() {
    let st = setup();
    for (id, shard) in SHARD_OF {
        let lines = read(&st.shards[shard].join("results.jsonl"));
        assert_eq!(lines.lines().count(), 1, "shard {shard}");
        assert_eq!(answers(&lines)["id"], id);
    }
    let out = st.dir.join("merged");
    let report = st.dir.join("merged.html");
    let stdout = ragdrive_ok(&strs(&merge(&shard_refs(st), &out, &["--report", s(&report), "--model", s(&model())])));
    assert_eq!(stdout, st.whole_stdout, "the score tables");
    for file in [
        "run.json",
        "metrics.json",
        "pred_action.json",
        "pred_justification.json",
        "pred_control_signal.json",
        "ref_action.json",
        "ref_justification.json",
        "ref_control_signal.json",
    ] {
        assert_eq!(read(&out.join(file)), read(&st.whole.join(file)), "{file}");
    }
    // Each clip's line as its shard wrote it, in manifest order; the answers are the
    // unsharded run's.
    let merged = read(&out.join("results.jsonl"));
    let whole = read(&st.whole.join("results.jsonl"));
    let merged_lines: Vec<&str> = merged.lines().collect();
    assert_eq!(merged_lines.len(), 3);
    for (i, (id, shard)) in SHARD_OF.iter().enumerate() {
        assert_eq!(merged_lines[i], read(&st.shards[*shard].join("results.jsonl")).trim_end(), "{id}");
    }
    let answers_of = |text: &str| text.lines().map(answers).collect::<Vec<_>>();
    assert_eq!(answers_of(&merged), answers_of(&whole));
    let html = read(&report);
    assert!(SHARD_OF.iter().all(|(id, _)| html.contains(id)) && html.contains("data:image/png;base64,"));
}

#[test]
fn merging_shards_of_other_settings_fails_naming_the_field() {
    let st = setup();
    let other = st.dir.join("other-settings-1");
    copy_dir(&st.shards[1], &other);
    let run_json = other.join("run.json");
    std::fs::write(&run_json, read(&run_json).replace("\"max_new_tokens\": 3", "\"max_new_tokens\": 4")).unwrap();
    let err = ragdrive_fails(&strs(&merge(&[&st.shards[0], &other, &st.shards[2]], &st.dir.join("m-settings"), &[])));
    assert!(err.contains("`max_new_tokens` is 3 in") && err.contains("and 4 in"), "{err}");
    assert!(err.contains(s(&st.shards[0])) && err.contains(s(&other)), "{err}");
}

#[test]
fn merging_without_a_shard_fails_naming_its_clips() {
    let st = setup();
    let err = ragdrive_fails(&strs(&merge(&[&st.shards[0], &st.shards[1]], &st.dir.join("m-missing"), &[])));
    assert!(err.contains("in none of the shard directories (1 of 3): \"suburb-9001-00001\""), "{err}");
    assert!(err.contains("shard 2/3"), "{err}");
}

#[test]
fn merging_a_duplicated_or_unfinished_shard_fails_naming_it() {
    let st = setup();
    let copy = st.dir.join("copy-of-shard-0");
    copy_dir(&st.shards[0], &copy);
    let err = ragdrive_fails(&strs(&merge(
        &[&st.shards[0], &copy, &st.shards[1], &st.shards[2]],
        &st.dir.join("m-duplicate"),
        &[],
    )));
    assert!(err.contains("\"suburb-9001-00002\"") && err.contains(s(&copy)) && err.contains(s(&st.shards[0])), "{err}");
    let unfinished = st.dir.join("unfinished-shard-1");
    copy_dir(&st.shards[1], &unfinished);
    std::fs::write(unfinished.join("results.jsonl"), "").unwrap();
    let err =
        ragdrive_fails(&strs(&merge(&[&st.shards[0], &unfinished, &st.shards[2]], &st.dir.join("m-unfinished"), &[])));
    assert!(
        err.contains("(shard 1/3) is not finished: its clips without a result (1 of 1): \"suburb-9001-00000\""),
        "{err}"
    );
    let err = ragdrive_fails(&strs(&merge(&shard_refs(st), &st.shards[0], &[])));
    assert!(err.contains("is one of the shard directories"), "{err}");
}

#[test]
fn another_shard_in_the_same_out_is_refused() {
    let st = setup();
    let err = ragdrive_fails(&strs(&eval_args(&st.shards[1], &["--shard", "0/3"])));
    assert!(err.contains("holds results of other settings: `shard` is \"1/3\" there and \"0/3\" here"), "{err}");
}

#[test]
fn an_empty_shard_is_a_finished_part() {
    let st = setup();
    // The first clip alone belongs to shard 1 of 3: shard 0 holds none of it.
    let empty = st.dir.join("empty-shard-0");
    let run = ragdrive(&strs(&eval_limit_args(&empty, "1", &["--shard", "0/3"])));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("shard 0/3: 0 of the 1 clips") && stderr.contains("nothing to run or score"), "{stderr}");
    // Shards 1 and 2 ran on three clips; merged as shards of the first clip alone, shard 2
    // holds none of it and shard 1 all of it.
    let out = st.dir.join("m-empty");
    ragdrive_ok(&strs(&merge_limit(&[&empty, &st.shards[1], &st.shards[2]], &out, "1", &[])));
    assert_eq!(read(&out.join("results.jsonl")), read(&st.shards[1].join("results.jsonl")));
}

#[test]
fn limit_0_and_bad_shards_are_refused_up_front() {
    let out = scratch("eval-limit-0").join("out");
    let err = ragdrive_fails(&strs(&eval_limit_args(&out, "0", &[])));
    assert!(err.contains("invalid value '0' for '--limit") && err.contains("0 selects no clips"), "{err}");
    assert!(!out.exists(), "nothing is written");
    for (shard, why) in [("3/3", "shards count from 0"), ("0/0", "at least 1 shard"), ("1", "expected I/N")] {
        let err = ragdrive_fails(&strs(&eval_args(&out, &["--shard", shard])));
        assert!(err.contains(why), "--shard {shard}: {err}");
    }
}

#[test]
fn a_torn_last_result_line_is_redone_and_a_bad_earlier_line_is_an_error() {
    let st = setup();
    let out = st.dir.join("torn");
    copy_dir(&st.whole, &out);
    let results = out.join("results.jsonl");
    let whole = read(&results);
    let lines: Vec<&str> = whole.lines().collect();
    // The last line cut short, as a crash in the middle of a plain write leaves it.
    let torn = format!("{}\n{}\n{}", lines[0], lines[1], &lines[2][..lines[2].len() / 2]);
    std::fs::write(&results, &torn).unwrap();
    let run = ragdrive(&strs(&eval_args(&out, &[])));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("results.jsonl:3: the last line is not a result (cut short?) and is dropped"), "{stderr}");
    assert!(stderr.contains("resuming, 2 of 3 clips already done"), "{stderr}");
    let redone = read(&results);
    let redone_lines: Vec<&str> = redone.lines().collect();
    assert_eq!(redone_lines[..2], lines[..2], "finished lines are kept verbatim");
    assert_eq!(answers(redone_lines[2]), answers(lines[2]));
    assert_eq!(read(&out.join("metrics.json")), read(&st.whole.join("metrics.json")));
    // An unparsable line that is not the last is not a torn write: an error naming it.
    std::fs::write(&results, format!("{}\n{{\"id\": \"half\n{}\n", lines[0], lines[2])).unwrap();
    let err = ragdrive_fails(&strs(&eval_args(&out, &[])));
    assert!(err.contains("results.jsonl:2: not a result line"), "{err}");
}

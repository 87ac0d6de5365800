//! The `ragdrive` binary where a script can trip it, on the bundled demo assets (`assets/`)
//! and the tiny language-model fixtures:
//! - a closed stdout (`ragdrive ... | head -1`, `| true`) or stderr ends the printing
//!   quietly, never the work: no panic, the files are written, exit 0;
//! - `generate` streams its text and stops at a full context with what it has and a note;
//! - nonsense sampling and length flags are refused up front, naming the flag;
//! - a memory whose sources.json names a missing directory says which and how to override.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::sync::OnceLock;

use common::{copy_dir, fixture, ragdrive as run, ragdrive_command as bin, scratch};
use ragdrive_memory::Memory;
use serde_json::Value;

fn assets(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(rel)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs with stdout a pipe whose read end is closed before the command can write to it
/// (`ragdrive ... | true`); requires exit 0 without a panic and returns stderr.
fn ok_with_stdout_closed(args: &[&str]) -> String {
    let mut child = bin().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("run ragdrive");
    drop(child.stdout.take());
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    let status = child.wait().unwrap();
    assert!(!stderr.contains("panicked"), "ragdrive {args:?} panicked on a closed stdout:\n{stderr}");
    assert_eq!(status.code(), Some(0), "ragdrive {args:?} with stdout closed:\n{stderr}");
    stderr
}

/// Runs with both stdout and stderr closed pipes (`ragdrive ... 2>&1 | true`).
fn run_with_both_closed(args: &[&str]) -> ExitStatus {
    let mut child = bin().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("run ragdrive");
    drop(child.stdout.take());
    drop(child.stderr.take());
    child.wait().unwrap()
}

/// Requires a command-line (usage) error that names `flag`; returns stderr.
fn refused(args: &[&str], flag: &str) -> String {
    let out = run(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "ragdrive {args:?} should be a usage error:\n{stderr}");
    assert!(stderr.contains(flag) && stderr.contains("invalid value"), "ragdrive {args:?}:\n{stderr}");
    stderr
}

/// A copy of the bundled memory whose sources.json names the bundled model and retriever
/// by absolute path, so that it works from anywhere.
fn memory_copy(tag: &str) -> PathBuf {
    let dir = scratch(tag).join("memory");
    copy_dir(&assets("memory"), &dir);
    write_sources(&dir, &assets("model"), &assets("retriever"));
    dir
}

fn write_sources(memory: &Path, model: &Path, retriever: &Path) {
    let sources = serde_json::json!({"model": model, "video_tower": null, "retriever": retriever});
    std::fs::write(memory.join("sources.json"), sources.to_string()).unwrap();
}

struct Setup {
    /// A copy of the bundled memory, only read.
    memory: PathBuf,
    /// The first held-out suburb clip, as a clip file.
    clip: PathBuf,
    /// The first two held-out suburb clips, as a manifest.
    manifest: PathBuf,
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let memory = memory_copy("hardening-shared");
        let dir = memory.parent().unwrap().to_path_buf();
        // The held-out clips with their frame paths made absolute.
        let clips_dir = assets("clips/suburb");
        let text = std::fs::read_to_string(clips_dir.join("manifest.jsonl")).unwrap();
        let lines: Vec<String> = text
            .lines()
            .take(2)
            .map(|line| {
                let mut clip: Value = serde_json::from_str(line).unwrap();
                for frame in clip["frames"].as_array_mut().unwrap() {
                    *frame = Value::from(s(&clips_dir.join(frame.as_str().unwrap())));
                }
                clip.to_string()
            })
            .collect();
        let clip = dir.join("clip.json");
        std::fs::write(&clip, &lines[0]).unwrap();
        let manifest = dir.join("two.jsonl");
        std::fs::write(&manifest, lines.join("\n") + "\n").unwrap();
        Setup { memory, clip, manifest }
    })
}

#[test]
fn a_closed_stdout_ends_the_printing_not_the_command() {
    let st = setup();
    ok_with_stdout_closed(&["adapters"]);
    ok_with_stdout_closed(&["memory", "info", "--memory", s(&st.memory)]);
    ok_with_stdout_closed(&["memory", "info", "--memory", s(&st.memory), "--json"]);
    ok_with_stdout_closed(&["data", "check", "--manifest", s(&st.manifest)]);
    ok_with_stdout_closed(&["prompt", "--memory", s(&st.memory), "--clip", s(&st.clip)]);
    let model = assets("model");
    ok_with_stdout_closed(&[
        "infer",
        "--no-retrieval",
        "--model",
        s(&model),
        "--clip",
        s(&st.clip),
        "--max-new-tokens",
        "2",
    ]);
    ok_with_stdout_closed(&[
        "generate",
        "--model",
        s(&fixture("llama/f32-gqa")),
        "--ids",
        "1,5,9",
        "--max-new-tokens",
        "8",
    ]);
    let dir = scratch("hardening-score");
    let pred = dir.join("pred.json");
    let reference = dir.join("ref.json");
    std::fs::write(&pred, r#"[{"image_id": "a", "caption": "Speed: 3.0 Course: 0.0"}]"#).unwrap();
    std::fs::write(&reference, r#"[{"image_id": "a", "caption": "Speed: 2.5 Course: 0.5"}]"#).unwrap();
    ok_with_stdout_closed(&["score", "--kind", "signal", "--pred", s(&pred), "--ref", s(&reference)]);
}

#[test]
fn memory_add_with_its_output_closed_commits_and_exits_0() {
    let st = setup();
    let memory = memory_copy("hardening-add");
    let before = Memory::open(&memory).unwrap().len();
    let status = run_with_both_closed(&["memory", "add", "--memory", s(&memory), "--data", s(&st.manifest)]);
    assert_eq!(status.code(), Some(0), "memory add with stdout and stderr closed");
    let after = Memory::open(&memory).unwrap();
    assert_eq!(after.len(), before + 2);
    assert!(after.find_id("suburb-9001-00000").is_some() && after.find_id("suburb-9001-00001").is_some());
}

#[test]
fn eval_with_its_output_closed_writes_its_files_and_exits_0() {
    let st = setup();
    let out = scratch("hardening-eval").join("eval");
    let model = assets("model");
    let status = run_with_both_closed(&[
        "eval",
        "--no-retrieval",
        "--model",
        s(&model),
        "--data",
        s(&st.manifest),
        "--limit",
        "1",
        "--max-new-tokens",
        "2",
        "--out",
        s(&out),
    ]);
    assert_eq!(status.code(), Some(0), "eval with stdout and stderr closed");
    let metrics: Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["control_signal"]["n"], 1);
}

#[test]
fn generate_streams_and_stops_at_a_full_context_with_what_it_has() {
    let model = fixture("llama/f32-gqa");
    let args =
        ["generate", "--model", s(&model), "--ids", "1,5,9", "--context", "16", "--max-new-tokens", "1000000000"];
    let out = run(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("stopped at the context of 16 positions; --context N raises it"), "{stderr}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(!text.trim().is_empty(), "nothing printed");
    // The streamed text is the whole continuation, as `--json` gives it at the end.
    let json = run(&[&args[..], &["--json"]].concat());
    assert!(json.status.success(), "{}", String::from_utf8_lossy(&json.stderr));
    let json: Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(json["ids"].as_array().unwrap().len(), 16 - 3, "every free position is used");
    assert_eq!(text, format!("{}\n", json["text"].as_str().unwrap()));
}

#[test]
fn nonsense_lengths_and_sampling_flags_are_refused_up_front() {
    // The paths do not exist: the flags must be refused before anything is read.
    let memory = ["--memory", "/nonexistent/memory"];
    let clip = ["--clip", "/nonexistent/clip.json"];
    let zero = ["--max-new-tokens", "0"];
    refused(&[&["infer"][..], &memory, &clip, &zero].concat(), "--max-new-tokens");
    refused(&[&["prompt"][..], &memory, &clip, &zero].concat(), "--max-new-tokens");
    refused(
        &[&["eval"][..], &memory, &["--data", "/nonexistent/d.jsonl", "--out", "/nonexistent/out"], &zero].concat(),
        "--max-new-tokens",
    );
    refused(&[&["demo", "--assets", "/nonexistent/assets"][..], &zero].concat(), "--max-new-tokens");
    let generate = ["generate", "--model", "/nonexistent/model", "--ids", "1,2"];
    refused(&[&generate[..], &zero].concat(), "--max-new-tokens");
    for t in ["NaN", "inf", "-inf", "-0.5"] {
        refused(&[&generate[..], &[&format!("--temperature={t}")[..]]].concat(), "--temperature");
    }
    for p in ["0", "1.5", "-0.1", "NaN", "inf"] {
        refused(&[&generate[..], &[&format!("--top-p={p}")[..]]].concat(), "--top-p");
    }
}

#[test]
fn a_missing_directory_in_sources_json_is_named_with_the_flag_that_overrides_it() {
    let st = setup();
    let memory = memory_copy("hardening-sources");
    let sources = memory.join("sources.json");
    let missing = memory.parent().unwrap().join("no-such-dir");
    let prompt = ["prompt", "--memory", s(&memory), "--clip", s(&st.clip)];
    for (model, retriever, flag) in
        [(missing.clone(), assets("retriever"), "--model DIR"), (assets("model"), missing.clone(), "--retriever DIR")]
    {
        write_sources(&memory, &model, &retriever);
        let out = run(&prompt);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(
            stderr.contains(s(&sources)) && stderr.contains(s(&missing)) && stderr.contains(flag),
            "want {} and {} and {flag}:\n{stderr}",
            sources.display(),
            missing.display()
        );
    }
}

//! The `memory` subcommand types parse as documented and `memory info` runs.

mod common;

use clap::{Parser, Subcommand};
use common::*;
use ragdrive_core::progress::Silent;
use ragdrive_memory::cli::{run_info, AddArgs, BuildArgs, InfoArgs, SearchArgs};
use ragdrive_memory::{DuplicatePolicy, Memory};

/// The four argument types as the `ragdrive memory` subcommands use them.
#[derive(Debug, Subcommand)]
enum MemoryCommand {
    Build(BuildArgs),
    Add(AddArgs),
    Info(InfoArgs),
    Search(SearchArgs),
}

#[derive(Parser)]
struct TestCli {
    #[command(subcommand)]
    command: MemoryCommand,
}

fn parse(args: &[&str]) -> Result<MemoryCommand, clap::Error> {
    TestCli::try_parse_from(std::iter::once("memory").chain(args.iter().copied())).map(|c| c.command)
}

#[test]
fn subcommands_parse() {
    let MemoryCommand::Search(s) = parse(&["search", "--memory", "M", "--id", "a", "-k", "3", "--json"]).unwrap()
    else {
        panic!("search expected")
    };
    assert_eq!((s.id.as_deref(), s.k, s.json, s.clip), (Some("a"), 3, true, None));
    let MemoryCommand::Search(s) = parse(&["search", "--memory", "M", "--clip", "c.json"]).unwrap() else {
        panic!("search expected")
    };
    assert_eq!(s.k, 2);
    assert!(parse(&["search", "--memory", "M"]).is_err(), "a query is required");
    assert!(parse(&["search", "--memory", "M", "--id", "a", "--clip", "c"]).is_err());
    let MemoryCommand::Add(a) = parse(&["add", "--memory", "M", "--data", "d.jsonl", "--replace"]).unwrap() else {
        panic!("add expected")
    };
    assert!(a.replace);
    assert_eq!(a.wait, None);
    let MemoryCommand::Add(a) = parse(&["add", "--memory", "M", "--data", "d.jsonl", "--wait", "2.5"]).unwrap() else {
        panic!("add expected")
    };
    assert_eq!(a.wait, Some(std::time::Duration::from_millis(2500)));
    for bad in ["-1", "soon", "NaN", "1e9"] {
        assert!(parse(&["add", "--memory", "M", "--data", "d", "--wait", bad]).is_err(), "--wait {bad}");
    }
    assert!(matches!(
        parse(&["build", "--model", "m", "--retriever", "r", "--data", "d", "--out", "o"]).unwrap(),
        MemoryCommand::Build(_)
    ));
    assert!(matches!(parse(&["info", "--memory", "M", "--verify"]).unwrap(), MemoryCommand::Info(_)));
}

#[test]
fn info_runs_on_a_memory_and_fails_clearly_elsewhere() {
    let scratch = Scratch::new("cli");
    let mut mem = Memory::create(scratch.mem(), header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    for json in [false, true] {
        let args = InfoArgs { memory: scratch.mem(), json, verify: true };
        run_info(&args, &Silent).unwrap();
    }
    let err =
        run_info(&InfoArgs { memory: scratch.path.join("absent"), json: false, verify: false }, &Silent).unwrap_err();
    assert!(err.to_string().contains("not a ragdrive memory"), "{err}");
}

//! The `ragdrive` command line.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use ragdrive_core::errln;

mod cli;

use cli::{
    adapters, bench, convert, demo, eval, generate, infer, inspect, memory, probe_lm, probe_mllm, probe_topk,
    probe_vision, prompt, retriever, tokenize,
};

#[derive(Parser)]
#[command(name = "ragdrive", version, about = "GPU-first RAG-Driver inference on wgpu")]
struct Cli {
    /// Adapter to run on: an index or a name substring from `ragdrive adapters`.
    #[arg(long, global = true, env = "RAGDRIVE_ADAPTER")]
    adapter: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the GPU adapters (and CPU adapters such as lavapipe) with their limits.
    Adapters(adapters::AdaptersArgs),
    /// Rewrite a model directory with safetensors weights (from PyTorch .bin or resharded).
    Convert(convert::ConvertArgs),
    /// Measure prefill, decode, tower and retrieval rates on this adapter (like llama-bench).
    Bench(bench::BenchArgs),
    /// Run RA-ICL on the bundled tiny model and held-out clips of two domains (offline).
    Demo(demo::DemoArgs),
    /// Continue a prompt with a language model.
    Generate(generate::GenerateArgs),
    /// Show what a model directory holds: layout, parts, sizes, warnings (no GPU).
    Inspect(inspect::InspectArgs),
    /// Explain one driving clip: retrieve examples, answer action, justification, control.
    Infer(infer::InferArgs),
    /// Run RA-ICL over a test manifest and score it like the paper (resumable).
    Eval(eval::EvalArgs),
    /// Show the RA-ICL prompt of a clip (text, retrieved examples, token counts).
    Prompt(prompt::PromptArgs),
    /// Dump intermediate results for parity checks against reference implementations.
    #[command(subcommand)]
    Probe(Probe),
    /// Score predictions: COCO caption metrics or control-signal metrics.
    Score(ragdrive_metrics::cli::ScoreArgs),
    /// Data import and the synthetic driving world.
    #[command(subcommand)]
    Data(Data),
    /// The memory database of explained driving clips.
    #[command(subcommand)]
    Memory(Memory),
    /// The hybrid-embedding retriever: embed inputs, train on mined triplets.
    #[command(subcommand)]
    Retriever(retriever::RetrieverCommand),
    /// Print the ids a model directory's tokenizer gives a text.
    Tokenize(tokenize::TokenizeArgs),
}

#[derive(Subcommand)]
enum Probe {
    /// Logits of a language model for every position.
    Lm(probe_lm::ProbeLmArgs),
    /// Video tower hidden states, pooled embedding and projected rows.
    Vision(probe_vision::ProbeVisionArgs),
    /// Logits of a Video-LLaVA model with a video spliced into the prompt.
    Mllm(probe_mllm::ProbeMllmArgs),
    /// Exact cosine top-k of queries against a matrix of embeddings.
    Topk(probe_topk::ProbeTopkArgs),
}

#[derive(Subcommand)]
enum Data {
    /// Render synthetic driving clips with signals and explanations.
    Synth(ragdrive_synth::cli::SynthArgs),
    #[command(flatten)]
    Import(ragdrive_data::cli::DataCommand),
}

#[derive(Subcommand)]
enum Memory {
    /// Build a new memory from a clip manifest (video tower + retriever).
    Build(memory::BuildCmd),
    /// Add the clips of a manifest to a memory (--replace for ids already in it).
    Add(memory::AddCmd),
    /// Describe a memory database.
    Info(ragdrive_memory::cli::InfoArgs),
    /// Retrieve the entries most similar to a clip or to an entry.
    Search(memory::SearchCmd),
    /// Recompute every embedding with a (retrained) retriever.
    Reembed(memory::ReembedArgs),
    /// Leave-one-out top-k over the memory: how often neighbours share the query's kind.
    Neighbours(memory::NeighboursArgs),
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            errln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let adapter = cli.adapter.as_deref();
    match &cli.command {
        Command::Adapters(a) => adapters::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Bench(a) => bench::run_bench(a, adapter),
        Command::Demo(a) => demo::run(a, adapter),
        Command::Generate(a) => generate::run(a, adapter),
        Command::Infer(a) => infer::run(a, adapter),
        Command::Inspect(a) => inspect::run(a),
        Command::Eval(a) => eval::run(a, adapter),
        Command::Prompt(a) => prompt::run(a, adapter),
        Command::Probe(Probe::Lm(a)) => probe_lm::run(a, adapter),
        Command::Probe(Probe::Vision(a)) => probe_vision::run(a, adapter),
        Command::Probe(Probe::Mllm(a)) => probe_mllm::run(a, adapter),
        Command::Probe(Probe::Topk(a)) => probe_topk::run(a, adapter),
        Command::Retriever(c) => retriever::run(c, adapter),
        Command::Tokenize(a) => tokenize::run(a),
        Command::Score(a) => ragdrive_metrics::cli::run(a),
        Command::Data(Data::Synth(a)) => ragdrive_synth::cli::run(a),
        Command::Data(Data::Import(c)) => ragdrive_data::cli::run(c),
        Command::Memory(Memory::Build(a)) => memory::run_build(a, adapter),
        Command::Memory(Memory::Add(a)) => memory::run_add(a, adapter),
        Command::Memory(Memory::Info(a)) => ragdrive_memory::cli::run_info(a, &cli::progress::Bars::new(0)),
        Command::Memory(Memory::Search(a)) => memory::run_search(a, adapter),
        Command::Memory(Memory::Reembed(a)) => memory::run_reembed(a, adapter),
        Command::Memory(Memory::Neighbours(a)) => memory::run_neighbours(a, adapter),
    }
}

#[cfg(test)]
mod tests {
    use clap::{CommandFactory, Parser};
    use ragdrive::models::video_features::VideoTokenBudget;

    use super::{Cli, Command, Memory, Probe};
    use crate::cli::probe_vision::ProbeVisionArgs;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("ragdrive").chain(args.iter().copied()))
    }

    fn probe_vision(args: &[&str]) -> Result<ProbeVisionArgs, clap::Error> {
        match parse(&[&["probe", "vision"], args].concat())?.command {
            Command::Probe(Probe::Vision(a)) => Ok(a),
            _ => unreachable!("parsed as probe vision"),
        }
    }

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn probe_vision_flags_parse() {
        let args = probe_vision(&["--model", "m", "--pixels", "p.safetensors", "--out", "o.safetensors"])
            .expect("minimal flags");
        assert_eq!(args.budget.budget(), VideoTokenBudget::default());
        assert_eq!(args.weights.format(), None, "the adapter's default");
        let args = probe_vision(&[
            "--model",
            "m",
            "--frames",
            "a.png",
            "b.png",
            "--out",
            "o",
            "--video-cls",
            "keep",
            "--video-pool",
            "1",
            "--weights",
            "f16",
        ])
        .expect("frames");
        assert_eq!(args.input.frames.len(), 2);
        assert_eq!(args.budget.budget(), VideoTokenBudget::upstream());
        assert!(probe_vision(&["--model", "m", "--out", "o"]).is_err(), "an input is required");
        assert!(
            probe_vision(&["--model", "m", "--pixels", "p", "--video", "v.mp4", "--out", "o"]).is_err(),
            "one input only"
        );
    }

    #[test]
    fn memory_build_and_queries_share_the_weights_default() {
        let Command::Memory(Memory::Build(build)) =
            parse(&["memory", "build", "--model", "m", "--retriever", "r", "--data", "d", "--out", "o"])
                .unwrap()
                .command
        else {
            unreachable!("parsed as memory build");
        };
        let Command::Infer(infer) = parse(&["infer", "--memory", "m", "--clip", "c.json"]).unwrap().command else {
            unreachable!("parsed as infer");
        };
        assert_eq!(build.weights.format(), None);
        assert_eq!(infer.pipeline.weights.format(), None);
        // The tower of `memory add` / `search` is the memory's: they take no --weights.
        assert!(parse(&["memory", "add", "--memory", "m", "--data", "d", "--weights", "f32"]).is_err());
    }
}

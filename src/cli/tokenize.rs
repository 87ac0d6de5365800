//! `ragdrive tokenize`: the ids a model directory's tokenizer (`tokenizer.json`, else
//! `tokenizer.model`) gives a text, with BOS as the model adds it.

use std::path::PathBuf;

use anyhow::{anyhow, Context, Result};
use clap::Args;
use ragdrive::models::tokenizer::TokenizerFile;
use ragdrive_core::outln;
use serde::Serialize;

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["text", "file"])))]
pub struct TokenizeArgs {
    /// Model directory with `tokenizer.json` or `tokenizer.model` (+ `tokenizer_config.json`).
    #[arg(long)]
    pub model: PathBuf,
    /// The text to tokenize.
    #[arg(long)]
    pub text: Option<String>,
    /// A UTF-8 file whose whole content is the text.
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Print one JSON object {ids, tokens} instead of the comma-separated ids.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Tokens<'a> {
    ids: &'a [u32],
    tokens: &'a [String],
}

pub fn run(args: &TokenizeArgs) -> Result<()> {
    let text = match (&args.text, &args.file) {
        (Some(text), _) => text.clone(),
        (None, Some(file)) => std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?,
        (None, None) => unreachable!("clap requires --text or --file"),
    };
    let file = TokenizerFile::find(&args.model).ok_or_else(|| {
        anyhow!("{}: no tokenizer.json or tokenizer.model in the model directory", args.model.display())
    })?;
    let tokenizer = file.load()?;
    let encoding = tokenizer.encode(text, true).map_err(|e| anyhow!("tokenizing: {e}"))?;
    if args.json {
        outln!("{}", serde_json::to_string(&Tokens { ids: encoding.get_ids(), tokens: encoding.get_tokens() })?);
    } else {
        let ids: Vec<String> = encoding.get_ids().iter().map(u32::to_string).collect();
        outln!("{}", ids.join(","));
    }
    Ok(())
}

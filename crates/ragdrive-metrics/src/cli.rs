//! `ragdrive score`: the clap arguments and their handler.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use ragdrive_core::{out, outln};

use crate::{score_files, Kind};

/// What the captions in the files hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// Free-text captions: BLEU, METEOR, ROUGE_L, CIDEr.
    Caption,
    /// `Speed: x Course: y` answers: RMSE and A_sigma.
    Signal,
}

/// `ragdrive score --pred PRED.json --ref REF.json [--kind caption|signal] [--meteor-jar PATH] [--json]`
#[derive(Debug, Clone, Args)]
pub struct ScoreArgs {
    /// Predictions: JSON list of {"image_id": str|int, "caption": str}, one per id.
    #[arg(long = "pred", value_name = "PRED.json")]
    pub pred: PathBuf,
    /// References, same format; several entries per id are several references.
    #[arg(long = "ref", value_name = "REF.json")]
    pub reference: PathBuf,
    /// What the captions hold.
    #[arg(long, value_enum, default_value_t = KindArg::Caption)]
    pub kind: KindArg,
    /// METEOR 1.5 jar (default: $RAGDRIVE_METEOR_JAR, then an installed pycocoevalcap's).
    #[arg(long, value_name = "PATH")]
    pub meteor_jar: Option<PathBuf>,
    /// Print JSON on the toolkit's scale instead of the x100 table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `score` and prints the result to stdout.
pub fn run(args: &ScoreArgs) -> Result<()> {
    let kind = match args.kind {
        KindArg::Caption => Kind::Caption,
        KindArg::Signal => Kind::Signal,
    };
    let scores = score_files(&args.pred, &args.reference, kind, args.meteor_jar.as_deref())?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&scores)?);
    } else {
        out!("{}", scores.render_table());
    }
    Ok(())
}

//! Scoring for ragdrive: caption metrics exactly as the COCO caption toolkit
//! (pycocoevalcap 1.2, which RAG-Driver and ADAPT report) computes them, and
//! RAG-Driver's control-signal metrics.
//!
//! # CLI (the `ragdrive score` subcommand)
//! [`cli::ScoreArgs`] + [`cli::run`] implement
//! `ragdrive score --pred PRED.json --ref REF.json [--kind caption|signal] [--meteor-jar PATH] [--json]`:
//! * `--pred`, `--ref`: JSON lists of `{"image_id": str|int, "caption": str}`;
//!   the reference file may repeat an id (several references). An id missing
//!   on either side, or predicted twice, is an error listing a few of them.
//! * `--kind` defaults to `caption`; `signal` scores `Speed: x Course: y` answers.
//! * `--meteor-jar PATH`: METEOR 1.5 jar; otherwise `$RAGDRIVE_METEOR_JAR`, then
//!   `pycocoevalcap/meteor/meteor-1.5.jar` in a scanned site-packages folder
//!   (`/usr`, `/usr/local`, `$VIRTUAL_ENV`, `$CONDA_PREFIX`, `~/.local`, `/opt/*`).
//!   With no jar METEOR is left out and the output says why; there is no
//!   approximation under that name. A jar named explicitly that fails is an error.
//! * `--json`: keys `Bleu_1`..`Bleu_4`, `METEOR` (or `METEOR_unavailable`),
//!   `ROUGE_L`, `CIDEr`, `n` on the toolkit's scale; for signals `speed_RMSE`,
//!   `speed_A0.1` .. `speed_A10.0`, `course_RMSE`, `course_A0.1` .. `course_A10.0`,
//!   `n`, `unparsed`. Without `--json`: a table x100 as the paper prints it.
//!
//! # Caption pipeline
//! [`tokenize`] ports the Stanford PTBTokenizer the toolkit runs (CoreNLP
//! 3.4.1, `-preserveLines -lowerCase`, then its punctuation filter), including
//! the lexer looking across caption boundaries; references and predictions
//! are each tokenized in one batch in reference-file id order, like the
//! toolkit's two `tokenize` calls. BLEU-1..4 (corpus, `closest` reference
//! length), ROUGE_L (beta 1.2, mean) and CIDEr-D (sigma 6, df over the scored
//! references, mean) are native; METEOR runs the official jar over its stdio
//! protocol ([`caption::meteor`]).
//!
//! # Signals
//! See [`signal`]: unparsable predictions are counted in `unparsed`, left out
//! of the RMSE and counted as misses (denominator `n`) for every A_sigma.

pub mod caption;
pub mod cli;
pub mod io;
pub mod report;
pub mod signal;
pub mod tokenize;

use std::path::Path;

use anyhow::{bail, Result};

pub use report::Scores;

/// What the compared captions hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Caption,
    Signal,
}

/// Scores a prediction file against a reference file (the `eval` entry point).
/// `meteor_jar` overrides the jar search for caption scoring.
pub fn score_files(pred: &Path, reference: &Path, kind: Kind, meteor_jar: Option<&Path>) -> Result<Scores> {
    let pred_file = io::read_caption_file(pred)?;
    let ref_file = io::read_caption_file(reference)?;
    let pairs = io::pair_up(&pred_file, &ref_file, pred, reference)?;
    match kind {
        Kind::Caption => {
            let jar = caption::meteor::locate_jar(meteor_jar)?;
            let segments: Vec<caption::CaptionSegment> = pairs
                .into_iter()
                .map(|(_, hypothesis, references)| caption::CaptionSegment { hypothesis, references })
                .collect();
            let scores = caption::score_captions(&segments, jar.as_ref())?;
            Ok(Scores::Caption { scores, n: segments.len() })
        }
        Kind::Signal => {
            let mut triples = Vec::with_capacity(pairs.len());
            for (id, hypothesis, mut references) in pairs {
                if references.len() != 1 {
                    bail!(
                        "{}: id {id} has {} references; signals need exactly one",
                        reference.display(),
                        references.len()
                    );
                }
                triples.push((id, hypothesis, references.remove(0)));
            }
            Ok(Scores::Signal(signal::score_signals(&triples)?))
        }
    }
}

//! BDD-X import (docs/data.md#bdd-x-import): annotation CSV + per-video info JSON ->
//! manifest clips, the way RAG-Driver (on ADAPT's preprocessing) built its clips; see the
//! submodules for each choice.

pub mod annotations;
pub mod import;
mod numeric;
pub mod track;

pub use import::{import_bddx, segment_signals, BddxPaths, ImportSummary, Media};

//! ragdrive-data: everything about clips that is not the model.
//!
//! - [`manifest`]: JSON Lines clip manifests (`Clip`, `ClipSource`, `read_manifest`,
//!   `read_manifest_lines`, `write_manifest_atomic`, `read_clip_file` for `--clip
//!   CLIP.json`); the clips' control signals are `ragdrive_core::signals::Signals`.
//! - [`prompt`]: the RA-ICL conversation text, exactly as RAG-Driver builds it
//!   (`Conversation::try_new(query, examples)`, `turn_prefix(turn)`, `full_text(answers)`,
//!   `control_answer`), with Python float formatting from [`pyfmt`]; texts holding a
//!   reserved marker are refused (`Conversation::try_new`).
//! - [`frames`]: picking T frames (`linspace`), decoding PNG/JPEG/WebP (complete files within
//!   the size limits only; `probe_frame` reads a header alone), short-side bilinear
//!   scale + centre crop + normalisation like LanguageBind (`load_clip`,
//!   `PreprocessConfig`, `PreprocessedClip::{normalised, frames_u8, from_u8}`).
//! - [`video`]: MP4/MOV demuxing, H.264 decoding with OpenH264, YUV -> RGB as ffmpeg
//!   converts, an `ffmpeg` fallback for other streams (`decode_frames`, `probe_video`;
//!   docs/video.md).
//! - [`bddx`]: BDD-X CSV + info JSON import (`import_bddx`).
//! - [`cli`]: the `ragdrive data` subcommands:
//!   - `data import-bddx --csv ANNOTATIONS.csv --info INFO_DIR --videos VIDEO_DIR --out MANIFEST.jsonl [--verbose]`
//!     ([`cli::DataCommand::ImportBddx`]): writes the manifest atomically, prints clip
//!     count and skip counts per reason; fails if no clip could be imported.
//!   - `data check --manifest MANIFEST.jsonl [--deep]` ([`cli::DataCommand::Check`]):
//!     validates a manifest (errors name line and field), checks that every clip's files
//!     exist ([`sources`]; `--deep` also reads every frame's header), and prints its size.
//!
//!   Entry point: [`cli::run`]`(&DataCommand)`.

pub mod bddx;
pub mod cli;
pub mod frames;
pub mod manifest;
pub mod paths;
pub mod prompt;
pub mod pyfmt;
pub mod sources;
mod textfile;
pub mod video;

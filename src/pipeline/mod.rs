//! RA-ICL inference over the engine: the scheduler that runs one query through the video
//! tower, retrieval and the three-turn conversation, and the HTML report of its results.

pub mod report;
pub mod scheduler;

pub use scheduler::{Example, Inference, Options, Query, Retrieval, Scheduler, Timings, Turn, TurnMode};

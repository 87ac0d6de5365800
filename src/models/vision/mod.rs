//! The video tower (CLIP ViT / LanguageBind video) and, in Video-LLaVA directories, the
//! projector after it.

pub mod config;
pub mod model;
pub mod tower;

pub use config::{ConfigSelect, VisionConfig};
pub use model::{VideoFeatures, VisionModel};
pub use tower::{TowerStates, VisionOutput, VisionTower};

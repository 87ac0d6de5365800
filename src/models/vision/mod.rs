//! The video tower (CLIP ViT / LanguageBind video) and, in Video-LLaVA directories, the
//! projector after it.

pub mod config;
pub mod lora;
pub mod model;
pub mod tower;

pub use config::{ConfigSelect, VisionConfig};
pub use lora::{LoraConfig, LoraMerge};
pub use model::{VideoFeatures, VisionModel};
pub use tower::{TowerStates, VisionOutput, VisionTower};

//! The video tower (CLIP ViT / LanguageBind video) and the model directories it comes from.

pub mod config;
pub mod model_dir;
pub mod tower;

pub use config::{ConfigSelect, VisionConfig};
pub use model_dir::{Layout, VisionModel};
pub use tower::{VisionOutput, VisionTower};

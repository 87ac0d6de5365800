//! The compute engine: device context, buffers, shaders, pipelines and command recording.

pub mod buffer;
pub mod context;
pub mod pipelines;
pub mod recorder;
pub mod shaders;
pub mod timer;

pub use buffer::GpuBuffer;
pub use context::{AdapterSummary, GpuContext, KernelFamily};
pub use recorder::{grid, Recorder};
pub use shaders::WeightFormat;

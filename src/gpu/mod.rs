//! The compute engine: device context, kernel contract and policy, buffers, shaders,
//! pipelines and command recording.

pub mod buffer;
pub mod context;
pub mod kernel;
pub mod pipelines;
pub mod policy;
pub mod recorder;
pub mod shaders;
pub mod texture;
pub mod timer;

pub use buffer::{GpuBuffer, ReadBack, StreamedUpload};
pub use context::{AdapterSummary, GpuContext};
pub use kernel::{Kernel, KernelModule};
pub use policy::{AttentionKernel, F16Loads, KernelFamily, KernelPolicy, MatvecInput, MatvecReduction};
pub use recorder::{Operand, Recorder};
pub use shaders::{WeightFormat, WeightStorage};
pub use texture::WeightTexture;

//! Which kernel variants run on a context: the kernel family and the attention kernel,
//! chosen once when the context is created from the adapter's device type and the
//! environment (`RAGDRIVE_KERNELS`, `RAGDRIVE_ATTENTION`; docs/kernels.md).

use anyhow::{bail, Result};

/// Which kernel family to run. Measured on lavapipe: register blocking without barriers is
/// about 3x faster than shared-memory tiling; on real GPUs shared-memory tiling wins
/// (docs/lavapipe.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelFamily {
    /// No workgroup memory, no barriers: each invocation computes a register block.
    RegisterBlocked,
    /// Shared-memory (workgroup) tiles with barriers.
    Tiled,
}

/// Which attention kernel runs a dispatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttentionKernel {
    /// One 64-invocation workgroup per (query, head, batch), keys split over invocations.
    PerQuery,
    /// One 64-invocation workgroup per (128 queries, head, batch), two queries per
    /// invocation, or per (64 queries, head, batch) when n_q <= 64.
    QueryTiled,
}

/// Below this many queries per sequence the per-query kernel is used (measured on lavapipe
/// with `cargo bench --bench engine -- attention`: see benches/README.md).
pub const TILED_MIN_QUERIES: usize = 8;

/// The kernel choices of one context.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelPolicy {
    pub family: KernelFamily,
    /// One attention kernel for every shape (`RAGDRIVE_ATTENTION`), else chosen by shape.
    pub forced_attention: Option<AttentionKernel>,
    /// From this many queries per sequence on, attention runs the query-tiled kernel.
    pub tiled_min_queries: usize,
}

impl KernelPolicy {
    /// The policy for a device type with the overrides of the environment:
    /// `RAGDRIVE_KERNELS=register|tiled` and `RAGDRIVE_ATTENTION=per-query|tiled`.
    pub fn from_env(device_type: wgpu::DeviceType) -> Result<Self> {
        let var = |name| std::env::var(name).ok();
        Self::new(device_type, var("RAGDRIVE_KERNELS").as_deref(), var("RAGDRIVE_ATTENTION").as_deref())
    }

    /// The policy for a device type with the given override values (an unknown one is an
    /// error): register-blocked kernels on CPU adapters, shared-memory tiling elsewhere.
    pub fn new(device_type: wgpu::DeviceType, kernels: Option<&str>, attention: Option<&str>) -> Result<Self> {
        let family = match kernels {
            Some("register") => KernelFamily::RegisterBlocked,
            Some("tiled") => KernelFamily::Tiled,
            Some(other) => bail!("RAGDRIVE_KERNELS must be `register` or `tiled`, got `{other}`"),
            None if device_type == wgpu::DeviceType::Cpu => KernelFamily::RegisterBlocked,
            None => KernelFamily::Tiled,
        };
        let forced_attention = match attention {
            Some("per-query") => Some(AttentionKernel::PerQuery),
            Some("tiled") => Some(AttentionKernel::QueryTiled),
            Some(other) => bail!("RAGDRIVE_ATTENTION must be `per-query` or `tiled`, got `{other}`"),
            None => None,
        };
        Ok(Self { family, forced_attention, tiled_min_queries: TILED_MIN_QUERIES })
    }

    /// The attention kernel for `n_q` queries per sequence.
    pub fn attention_kernel(&self, n_q: usize) -> AttentionKernel {
        self.forced_attention.unwrap_or(if n_q >= self.tiled_min_queries {
            AttentionKernel::QueryTiled
        } else {
            AttentionKernel::PerQuery
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wgpu::DeviceType;

    #[test]
    fn defaults_follow_the_device_type() {
        let cpu = KernelPolicy::new(DeviceType::Cpu, None, None).unwrap();
        assert_eq!(cpu.family, KernelFamily::RegisterBlocked);
        for gpu in [DeviceType::DiscreteGpu, DeviceType::IntegratedGpu, DeviceType::VirtualGpu] {
            assert_eq!(KernelPolicy::new(gpu, None, None).unwrap().family, KernelFamily::Tiled);
        }
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES - 1), AttentionKernel::PerQuery);
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES), AttentionKernel::QueryTiled);
    }

    #[test]
    fn overrides_win_and_unknown_values_are_errors() {
        let p = KernelPolicy::new(DeviceType::Cpu, Some("tiled"), Some("per-query")).unwrap();
        assert_eq!(p.family, KernelFamily::Tiled);
        assert_eq!(p.attention_kernel(4096), AttentionKernel::PerQuery);
        let p = KernelPolicy::new(DeviceType::DiscreteGpu, Some("register"), Some("tiled")).unwrap();
        assert_eq!(p.family, KernelFamily::RegisterBlocked);
        assert_eq!(p.attention_kernel(1), AttentionKernel::QueryTiled);
        let err = KernelPolicy::new(DeviceType::Cpu, Some("fast"), None).unwrap_err().to_string();
        assert!(err.contains("RAGDRIVE_KERNELS") && err.contains("`fast`"), "{err}");
        let err = KernelPolicy::new(DeviceType::Cpu, None, Some("flash")).unwrap_err().to_string();
        assert!(err.contains("RAGDRIVE_ATTENTION") && err.contains("`flash`"), "{err}");
    }
}

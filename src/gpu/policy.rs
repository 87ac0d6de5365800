//! Which kernel variants run on a context: the kernel family, the matrix-vector reduction
//! and the attention kernel, chosen once when the context is created from the adapter's
//! device type and features and the environment (`RAGDRIVE_KERNELS`, `RAGDRIVE_MATVEC`,
//! `RAGDRIVE_ATTENTION`; docs/kernels.md).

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

/// How the matrix-vector kernel (one-row matmuls: decode) reduces its partial sums across
/// the workgroup.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatvecReduction {
    /// `subgroupAdd` within each subgroup, then the subgroups' sums in workgroup memory
    /// (needs the adapter's SUBGROUP feature).
    Subgroup,
    /// A tree in workgroup memory, for adapters without subgroups.
    Tree,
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

/// Values of the environment variables that override the policy (None: the default).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub kernels: Option<String>,
    pub matvec: Option<String>,
    pub attention: Option<String>,
}

/// The kernel choices of one context.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelPolicy {
    pub family: KernelFamily,
    pub matvec: MatvecReduction,
    /// One attention kernel for every shape (`RAGDRIVE_ATTENTION`), else chosen by shape.
    pub forced_attention: Option<AttentionKernel>,
    /// From this many queries per sequence on, attention runs the query-tiled kernel.
    pub tiled_min_queries: usize,
}

impl KernelPolicy {
    /// The policy for a device type, with or without subgroups, with the overrides of the
    /// environment: `RAGDRIVE_KERNELS=register|tiled`, `RAGDRIVE_MATVEC=subgroup|tree` and
    /// `RAGDRIVE_ATTENTION=per-query|tiled`.
    pub fn from_env(device_type: wgpu::DeviceType, subgroups: bool) -> Result<Self> {
        let var = |name| std::env::var(name).ok();
        let overrides = Overrides {
            kernels: var("RAGDRIVE_KERNELS"),
            matvec: var("RAGDRIVE_MATVEC"),
            attention: var("RAGDRIVE_ATTENTION"),
        };
        Self::new(device_type, subgroups, &overrides)
    }

    /// The policy for a device type with the given override values (an unknown one is an
    /// error): register-blocked kernels on CPU adapters, shared-memory tiling elsewhere; the
    /// subgroup matrix-vector reduction where the device has subgroups, the tree elsewhere.
    pub fn new(device_type: wgpu::DeviceType, subgroups: bool, overrides: &Overrides) -> Result<Self> {
        let Overrides { kernels, matvec, attention } = overrides;
        let (kernels, matvec, attention) = (kernels.as_deref(), matvec.as_deref(), attention.as_deref());
        let family = match kernels {
            Some("register") => KernelFamily::RegisterBlocked,
            Some("tiled") => KernelFamily::Tiled,
            Some(other) => bail!("RAGDRIVE_KERNELS must be `register` or `tiled`, got `{other}`"),
            None if device_type == wgpu::DeviceType::Cpu => KernelFamily::RegisterBlocked,
            None => KernelFamily::Tiled,
        };
        let matvec = match matvec {
            Some("subgroup") if subgroups => MatvecReduction::Subgroup,
            Some("subgroup") => {
                bail!("RAGDRIVE_MATVEC=subgroup, but this adapter offers no subgroup operations: use `tree`")
            }
            Some("tree") => MatvecReduction::Tree,
            Some(other) => bail!("RAGDRIVE_MATVEC must be `subgroup` or `tree`, got `{other}`"),
            None if subgroups => MatvecReduction::Subgroup,
            None => MatvecReduction::Tree,
        };
        let forced_attention = match attention {
            Some("per-query") => Some(AttentionKernel::PerQuery),
            Some("tiled") => Some(AttentionKernel::QueryTiled),
            Some(other) => bail!("RAGDRIVE_ATTENTION must be `per-query` or `tiled`, got `{other}`"),
            None => None,
        };
        Ok(Self { family, matvec, forced_attention, tiled_min_queries: TILED_MIN_QUERIES })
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

    fn set(kernels: Option<&str>, matvec: Option<&str>, attention: Option<&str>) -> Overrides {
        let own = |v: Option<&str>| v.map(str::to_string);
        Overrides { kernels: own(kernels), matvec: own(matvec), attention: own(attention) }
    }

    #[test]
    fn defaults_follow_the_device_type_and_features() {
        let none = Overrides::default();
        let cpu = KernelPolicy::new(DeviceType::Cpu, true, &none).unwrap();
        assert_eq!(cpu.family, KernelFamily::RegisterBlocked);
        assert_eq!(cpu.matvec, MatvecReduction::Subgroup);
        assert_eq!(KernelPolicy::new(DeviceType::Cpu, false, &none).unwrap().matvec, MatvecReduction::Tree);
        for gpu in [DeviceType::DiscreteGpu, DeviceType::IntegratedGpu, DeviceType::VirtualGpu] {
            assert_eq!(KernelPolicy::new(gpu, true, &none).unwrap().family, KernelFamily::Tiled);
        }
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES - 1), AttentionKernel::PerQuery);
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES), AttentionKernel::QueryTiled);
    }

    #[test]
    fn overrides_win_and_unknown_values_are_errors() {
        let p = KernelPolicy::new(DeviceType::Cpu, true, &set(Some("tiled"), Some("tree"), Some("per-query"))).unwrap();
        assert_eq!(p.family, KernelFamily::Tiled);
        assert_eq!(p.matvec, MatvecReduction::Tree);
        assert_eq!(p.attention_kernel(4096), AttentionKernel::PerQuery);
        let p =
            KernelPolicy::new(DeviceType::DiscreteGpu, true, &set(Some("register"), Some("subgroup"), Some("tiled")))
                .unwrap();
        assert_eq!(p.family, KernelFamily::RegisterBlocked);
        assert_eq!(p.matvec, MatvecReduction::Subgroup);
        assert_eq!(p.attention_kernel(1), AttentionKernel::QueryTiled);
        let err = |device, subgroups, o: Overrides| KernelPolicy::new(device, subgroups, &o).unwrap_err().to_string();
        let e = err(DeviceType::Cpu, true, set(Some("fast"), None, None));
        assert!(e.contains("RAGDRIVE_KERNELS") && e.contains("`fast`"), "{e}");
        let e = err(DeviceType::Cpu, true, set(None, None, Some("flash")));
        assert!(e.contains("RAGDRIVE_ATTENTION") && e.contains("`flash`"), "{e}");
        let e = err(DeviceType::Cpu, true, set(None, Some("warp"), None));
        assert!(e.contains("RAGDRIVE_MATVEC") && e.contains("`warp`"), "{e}");
        let e = err(DeviceType::DiscreteGpu, false, set(None, Some("subgroup"), None));
        assert!(e.contains("no subgroup operations") && e.contains("`tree`"), "{e}");
    }
}

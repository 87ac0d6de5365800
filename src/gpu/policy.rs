//! Which kernel variants run on a context: the kernel family, the matrix-vector reduction,
//! where weights are stored and how f16 weights are loaded, and the attention kernel, chosen
//! once when the context is created from the adapter's device type, features and limits
//! and the environment (`RAGDRIVE_KERNELS`, `RAGDRIVE_MATVEC`, `RAGDRIVE_WEIGHT_STORAGE`,
//! `RAGDRIVE_F16`, `RAGDRIVE_ATTENTION`; docs/kernels.md).

use anyhow::{bail, Result};

use super::shaders::{WeightFormat, WeightStorage, F16_NATIVE_VARIANT};
use super::texture::{textures_fit, WEIGHT_TEXTURE_WIDTH};

/// Which kernel family to run. Measured on lavapipe: register blocking without barriers is
/// about 3x faster than shared-memory tiling, and register blocks that share their X values
/// through subgroup shuffles are 4-5x faster again; on real GPUs shared-memory tiling wins
/// (docs/lavapipe.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelFamily {
    /// No workgroup memory, no barriers: each invocation computes a register block.
    RegisterBlocked,
    /// [`KernelFamily::RegisterBlocked`], with the matmul's X values loaded once per subgroup
    /// and shared by shuffles (needs subgroups of at least [`BROADCAST_MIN_SUBGROUP`] lanes);
    /// kernels with no such variant run their register-blocked one.
    Broadcast,
    /// Shared-memory (workgroup) tiles with barriers.
    Tiled,
}

/// The fewest subgroup lanes the broadcast matmul takes its X values from
/// (`BC_STEP` in shaders/matmul_broadcast.wgsl).
pub const BROADCAST_MIN_SUBGROUP: u32 = 8;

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

/// Where the matrix-vector kernels (one-row matmuls: decode) read their input row from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatvecInput {
    /// The input's storage buffer, as every other kernel.
    Storage,
    /// A [`X_UNIFORM_BYTES`] uniform binding of the same buffer, where the row fits in one
    /// from an offset the device's alignment allows (else the storage kernel runs).
    Uniform,
}

/// Bytes of the matrix-vector kernels' uniform input binding (`X_UNIFORM_VEC4S` vec4s in
/// shaders/x_uniform.wgsl): rows of up to 16384 values less the alignment's slack.
pub const X_UNIFORM_BYTES: u64 = 64 << 10;

/// Whether a device whose uniform bindings reach `max_binding` bytes can take the
/// matrix-vector kernels' uniform input.
pub const fn uniform_input_fits(max_binding: u64) -> bool {
    max_binding >= X_UNIFORM_BYTES
}

/// How the matmul and matrix-vector kernels read f16 weights (the same packed words either
/// way, so the results are bit for bit the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum F16Loads {
    /// `array<u32>` words through `unpack2x16float` (core WGSL).
    Unpack,
    /// `array<vec2<f16>>` converted to f32 (WGSL `enable f16;`: the SHADER_F16 feature).
    Native,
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
    pub matvec_input: Option<String>,
    pub storage: Option<String>,
    pub f16: Option<String>,
    pub attention: Option<String>,
}

/// What the policy needs to know of the adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AdapterTraits {
    pub device_type: wgpu::DeviceType,
    /// The smallest subgroup size, where the device has the SUBGROUP feature.
    pub subgroup_min_size: Option<u32>,
    /// Whether the device has the SHADER_F16 feature.
    pub shader_f16: bool,
    /// The device's largest 2-D texture side (weight textures need
    /// [`WEIGHT_TEXTURE_WIDTH`]).
    pub max_texture_side: u32,
    /// The device's largest uniform binding (the uniform matrix-vector input needs
    /// [`X_UNIFORM_BYTES`]).
    pub max_uniform_binding: u64,
}

/// The kernel choices of one context.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelPolicy {
    pub family: KernelFamily,
    pub matvec: MatvecReduction,
    pub matvec_input: MatvecInput,
    /// Where weight matrices are uploaded (each matrix records its own, and kernels read it
    /// through that storage's loader).
    pub weight_storage: WeightStorage,
    pub f16_loads: F16Loads,
    /// One attention kernel for every shape (`RAGDRIVE_ATTENTION`), else chosen by shape.
    pub forced_attention: Option<AttentionKernel>,
    /// From this many queries per sequence on, attention runs the query-tiled kernel.
    pub tiled_min_queries: usize,
}

impl KernelPolicy {
    /// The policy for an adapter, with the overrides of the environment:
    /// `RAGDRIVE_KERNELS=broadcast|register|tiled`, `RAGDRIVE_MATVEC=subgroup|tree`,
    /// `RAGDRIVE_MATVEC_INPUT=uniform|storage`, `RAGDRIVE_WEIGHT_STORAGE=texture|buffer`, `RAGDRIVE_F16=native|unpack` and
    /// `RAGDRIVE_ATTENTION=per-query|tiled`.
    pub fn from_env(adapter: AdapterTraits) -> Result<Self> {
        let var = |name| std::env::var(name).ok();
        let overrides = Overrides {
            kernels: var("RAGDRIVE_KERNELS"),
            matvec: var("RAGDRIVE_MATVEC"),
            matvec_input: var("RAGDRIVE_MATVEC_INPUT"),
            storage: var("RAGDRIVE_WEIGHT_STORAGE"),
            f16: var("RAGDRIVE_F16"),
            attention: var("RAGDRIVE_ATTENTION"),
        };
        Self::new(adapter, &overrides)
    }

    /// The policy for an adapter with the given override values (an unknown one is an
    /// error): on CPU adapters the broadcast family where subgroups have at least
    /// [`BROADCAST_MIN_SUBGROUP`] lanes and register-blocked kernels otherwise, shared-memory
    /// tiling elsewhere; the subgroup matrix-vector reduction where the device has
    /// subgroups, the tree elsewhere; on CPU adapters the matrix-vector input through a
    /// uniform binding and weights in textures, storage buffers for both elsewhere; f16 weights through `unpack2x16float` (native f16 loads only when
    /// asked for, on a device with SHADER_F16, and from buffers, which then hold the weights).
    pub fn new(adapter: AdapterTraits, overrides: &Overrides) -> Result<Self> {
        let AdapterTraits { device_type, subgroup_min_size, shader_f16, max_texture_side, max_uniform_binding } =
            adapter;
        let Overrides { kernels, matvec, matvec_input, storage, f16, attention } = overrides;
        let (kernels, matvec, input, storage, f16, attention) = (
            kernels.as_deref(),
            matvec.as_deref(),
            matvec_input.as_deref(),
            storage.as_deref(),
            f16.as_deref(),
            attention.as_deref(),
        );
        let subgroups = subgroup_min_size.is_some();
        let broadcast_ok = subgroup_min_size.is_some_and(|s| s >= BROADCAST_MIN_SUBGROUP);
        let family = match kernels {
            Some("broadcast") if broadcast_ok => KernelFamily::Broadcast,
            Some("broadcast") => bail!(
                "RAGDRIVE_KERNELS=broadcast needs subgroups of at least {BROADCAST_MIN_SUBGROUP} lanes; this adapter's smallest is {}: use `register`",
                subgroup_min_size.map_or("none (no subgroup operations)".to_string(), |s| s.to_string())
            ),
            Some("register") => KernelFamily::RegisterBlocked,
            Some("tiled") => KernelFamily::Tiled,
            Some(other) => bail!("RAGDRIVE_KERNELS must be `broadcast`, `register` or `tiled`, got `{other}`"),
            None if device_type == wgpu::DeviceType::Cpu && broadcast_ok => KernelFamily::Broadcast,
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
        let uniform_fits = uniform_input_fits(max_uniform_binding);
        let matvec_input = match input {
            Some("uniform") if uniform_fits => MatvecInput::Uniform,
            Some("uniform") => bail!(
                "RAGDRIVE_MATVEC_INPUT=uniform needs uniform bindings of {X_UNIFORM_BYTES} bytes; this adapter's largest is {max_uniform_binding}: use `storage`"
            ),
            Some("storage") => MatvecInput::Storage,
            Some(other) => bail!("RAGDRIVE_MATVEC_INPUT must be `uniform` or `storage`, got `{other}`"),
            // A uniform load is one gather on lavapipe, a storage load a loop over the lanes
            // (docs/lavapipe.md, figures in benches/README.md); GPUs keep storage until
            // benches/gpu.sh has timed both.
            None if device_type == wgpu::DeviceType::Cpu && uniform_fits => MatvecInput::Uniform,
            None => MatvecInput::Storage,
        };
        let f16_loads = match f16 {
            Some("native") if shader_f16 => F16Loads::Native,
            Some("native") => bail!("RAGDRIVE_F16=native, but this adapter offers no SHADER_F16 feature: use `unpack`"),
            Some("unpack") => F16Loads::Unpack,
            Some(other) => bail!("RAGDRIVE_F16 must be `native` or `unpack`, got `{other}`"),
            // The one adapter measured (lavapipe) reads f16 natively at about 0.66-0.73x of
            // unpack2x16float (benches/README.md); benches/gpu.sh times both on every card with
            // SHADER_F16, and a GPU default other than unpack waits for those figures.
            None => F16Loads::Unpack,
        };
        let textures_fit = textures_fit(max_texture_side);
        let weight_storage = match storage {
            Some("texture") if f16_loads == F16Loads::Native => {
                bail!("RAGDRIVE_WEIGHT_STORAGE=texture and RAGDRIVE_F16=native: native f16 loads read storage buffers; drop one of the two")
            }
            Some("texture") if textures_fit => WeightStorage::Texture,
            Some("texture") => bail!(
                "RAGDRIVE_WEIGHT_STORAGE=texture needs 2-D textures of {WEIGHT_TEXTURE_WIDTH} texels a side; this adapter's largest is {max_texture_side}: use `buffer`"
            ),
            Some("buffer") => WeightStorage::Buffer,
            Some(other) => bail!("RAGDRIVE_WEIGHT_STORAGE must be `texture` or `buffer`, got `{other}`"),
            // Texel fetches read weights faster than storage loads on lavapipe (benches/README.md);
            // on GPUs storage buffers are the measured path until benches/gpu.sh times both.
            None if device_type == wgpu::DeviceType::Cpu && textures_fit && f16_loads == F16Loads::Unpack => {
                WeightStorage::Texture
            }
            None => WeightStorage::Buffer,
        };
        let forced_attention = match attention {
            Some("per-query") => Some(AttentionKernel::PerQuery),
            Some("tiled") => Some(AttentionKernel::QueryTiled),
            Some(other) => bail!("RAGDRIVE_ATTENTION must be `per-query` or `tiled`, got `{other}`"),
            None => None,
        };
        Ok(Self {
            family,
            matvec,
            matvec_input,
            weight_storage,
            f16_loads,
            forced_attention,
            tiled_min_queries: TILED_MIN_QUERIES,
        })
    }

    /// The weight-loader variant the matmul and matrix-vector kernels run for `format` in
    /// `storage` (a matrix's own): native f16 loads apply to buffers only, so f16 in a
    /// texture is always unpacked.
    pub fn weight_variant(&self, format: WeightFormat, storage: WeightStorage) -> &'static str {
        match (format, storage, self.f16_loads) {
            (WeightFormat::F16, WeightStorage::Buffer, F16Loads::Native) => F16_NATIVE_VARIANT,
            _ => format.loader_name(storage),
        }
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
        Overrides { kernels: own(kernels), matvec: own(matvec), attention: own(attention), ..Default::default() }
    }

    fn f16(value: &str) -> Overrides {
        Overrides { f16: Some(value.to_string()), ..Default::default() }
    }

    fn storage(value: &str) -> Overrides {
        Overrides { storage: Some(value.to_string()), ..Default::default() }
    }

    /// An adapter of `device_type` with subgroups of `subgroup_min_size` lanes, SHADER_F16,
    /// lavapipe's 16384-texel textures and 64 KiB uniform bindings.
    fn adapter(device_type: DeviceType, subgroup_min_size: Option<u32>) -> AdapterTraits {
        AdapterTraits {
            device_type,
            subgroup_min_size,
            shader_f16: true,
            max_texture_side: 16384,
            max_uniform_binding: X_UNIFORM_BYTES,
        }
    }

    fn policy(device_type: DeviceType, subgroups: Option<u32>, overrides: &Overrides) -> Result<KernelPolicy> {
        KernelPolicy::new(adapter(device_type, subgroups), overrides)
    }

    #[test]
    fn defaults_follow_the_device_type_and_features() {
        let none = Overrides::default();
        let cpu = policy(DeviceType::Cpu, Some(8), &none).unwrap();
        assert_eq!(cpu.family, KernelFamily::Broadcast);
        assert_eq!(cpu.matvec, MatvecReduction::Subgroup);
        assert_eq!(cpu.f16_loads, F16Loads::Unpack);
        assert_eq!(cpu.weight_storage, WeightStorage::Texture);
        assert_eq!(cpu.matvec_input, MatvecInput::Uniform);
        // Subgroups narrower than the broadcast step, or none: register blocks.
        let narrow = policy(DeviceType::Cpu, Some(4), &none).unwrap();
        assert_eq!((narrow.family, narrow.matvec), (KernelFamily::RegisterBlocked, MatvecReduction::Subgroup));
        let bare = policy(DeviceType::Cpu, None, &none).unwrap();
        assert_eq!((bare.family, bare.matvec), (KernelFamily::RegisterBlocked, MatvecReduction::Tree));
        // Native f16 loads only when asked for, even where SHADER_F16 is offered.
        for gpu in [DeviceType::DiscreteGpu, DeviceType::IntegratedGpu, DeviceType::VirtualGpu] {
            let p = policy(gpu, Some(32), &none).unwrap();
            assert_eq!((p.family, p.f16_loads), (KernelFamily::Tiled, F16Loads::Unpack));
            assert_eq!((p.weight_storage, p.matvec_input), (WeightStorage::Buffer, MatvecInput::Storage));
        }
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES - 1), AttentionKernel::PerQuery);
        assert_eq!(cpu.attention_kernel(TILED_MIN_QUERIES), AttentionKernel::QueryTiled);
    }

    #[test]
    fn native_f16_loads_change_only_the_f16_buffer_loader() {
        let native = policy(DeviceType::DiscreteGpu, Some(32), &f16("native")).unwrap();
        let unpack = policy(DeviceType::DiscreteGpu, Some(32), &f16("unpack")).unwrap();
        assert_eq!(native.weight_variant(WeightFormat::F16, WeightStorage::Buffer), F16_NATIVE_VARIANT);
        assert_eq!(unpack.weight_variant(WeightFormat::F16, WeightStorage::Buffer), "f16");
        for &format in WeightFormat::ALL {
            assert_eq!(
                native.weight_variant(format, WeightStorage::Texture),
                format.loader_name(WeightStorage::Texture)
            );
            if format != WeightFormat::F16 {
                assert_eq!(native.weight_variant(format, WeightStorage::Buffer), format.variant_name());
            }
            for &storage in WeightStorage::ALL {
                assert_eq!(unpack.weight_variant(format, storage), format.loader_name(storage));
            }
        }
    }

    #[test]
    fn uniform_matvec_input_defaults_on_cpu_adapters_where_it_fits() {
        let input = |traits: AdapterTraits, value: Option<&str>| {
            let o = Overrides { matvec_input: value.map(str::to_string), ..Default::default() };
            KernelPolicy::new(traits, &o).map(|p| p.matvec_input)
        };
        let small = AdapterTraits { max_uniform_binding: 16 << 10, ..adapter(DeviceType::Cpu, Some(8)) };
        assert_eq!(input(small, None).unwrap(), MatvecInput::Storage);
        let gpu = adapter(DeviceType::DiscreteGpu, Some(32));
        assert_eq!(input(gpu, Some("uniform")).unwrap(), MatvecInput::Uniform);
        assert_eq!(input(adapter(DeviceType::Cpu, Some(8)), Some("storage")).unwrap(), MatvecInput::Storage);
        let e = input(small, Some("uniform")).unwrap_err().to_string();
        assert!(e.contains("65536 bytes") && e.contains("16384") && e.contains("`storage`"), "{e}");
        let e = input(gpu, Some("push")).unwrap_err().to_string();
        assert!(e.contains("RAGDRIVE_MATVEC_INPUT") && e.contains("`push`"), "{e}");
    }

    #[test]
    fn weight_textures_default_on_cpu_adapters_where_they_fit() {
        let none = Overrides::default();
        let small = AdapterTraits { max_texture_side: 2048, ..adapter(DeviceType::Cpu, Some(8)) };
        assert_eq!(KernelPolicy::new(small, &none).unwrap().weight_storage, WeightStorage::Buffer);
        // Native f16 loads read buffers, so asking for them moves the default storage there.
        assert_eq!(policy(DeviceType::Cpu, Some(8), &f16("native")).unwrap().weight_storage, WeightStorage::Buffer);
        let gpu_textures = policy(DeviceType::DiscreteGpu, Some(32), &storage("texture")).unwrap();
        assert_eq!(gpu_textures.weight_storage, WeightStorage::Texture);
        assert_eq!(policy(DeviceType::Cpu, Some(8), &storage("buffer")).unwrap().weight_storage, WeightStorage::Buffer);
        let e = KernelPolicy::new(small, &storage("texture")).unwrap_err().to_string();
        assert!(e.contains("4096 texels") && e.contains("2048") && e.contains("`buffer`"), "{e}");
        let both = Overrides { storage: Some("texture".into()), f16: Some("native".into()), ..Default::default() };
        let e = policy(DeviceType::Cpu, Some(8), &both).unwrap_err().to_string();
        assert!(e.contains("RAGDRIVE_WEIGHT_STORAGE=texture") && e.contains("RAGDRIVE_F16=native"), "{e}");
        let e = policy(DeviceType::Cpu, Some(8), &storage("image")).unwrap_err().to_string();
        assert!(e.contains("RAGDRIVE_WEIGHT_STORAGE") && e.contains("`image`"), "{e}");
    }

    #[test]
    fn overrides_win_and_unknown_values_are_errors() {
        let p = policy(DeviceType::Cpu, Some(8), &set(Some("tiled"), Some("tree"), Some("per-query"))).unwrap();
        assert_eq!(p.family, KernelFamily::Tiled);
        assert_eq!(p.matvec, MatvecReduction::Tree);
        assert_eq!(p.attention_kernel(4096), AttentionKernel::PerQuery);
        let p =
            policy(DeviceType::DiscreteGpu, Some(32), &set(Some("register"), Some("subgroup"), Some("tiled"))).unwrap();
        assert_eq!(p.family, KernelFamily::RegisterBlocked);
        assert_eq!(p.matvec, MatvecReduction::Subgroup);
        assert_eq!(p.attention_kernel(1), AttentionKernel::QueryTiled);
        let p = policy(DeviceType::DiscreteGpu, Some(32), &set(Some("broadcast"), None, None)).unwrap();
        assert_eq!(p.family, KernelFamily::Broadcast);
        assert_eq!(policy(DeviceType::Cpu, Some(8), &f16("native")).unwrap().f16_loads, F16Loads::Native);
        assert_eq!(policy(DeviceType::DiscreteGpu, Some(32), &f16("unpack")).unwrap().f16_loads, F16Loads::Unpack);
        let err = |device, subgroups, o: Overrides| policy(device, subgroups, &o).unwrap_err().to_string();
        let e = err(DeviceType::Cpu, Some(8), set(Some("fast"), None, None));
        assert!(e.contains("RAGDRIVE_KERNELS") && e.contains("`fast`"), "{e}");
        let e = err(DeviceType::Cpu, Some(8), set(None, None, Some("flash")));
        assert!(e.contains("RAGDRIVE_ATTENTION") && e.contains("`flash`"), "{e}");
        let e = err(DeviceType::Cpu, Some(8), set(None, Some("warp"), None));
        assert!(e.contains("RAGDRIVE_MATVEC") && e.contains("`warp`"), "{e}");
        let e = err(DeviceType::Cpu, Some(8), f16("half"));
        assert!(e.contains("RAGDRIVE_F16") && e.contains("`half`"), "{e}");
        let e = err(DeviceType::DiscreteGpu, None, set(None, Some("subgroup"), None));
        assert!(e.contains("no subgroup operations") && e.contains("`tree`"), "{e}");
        let no_f16 = AdapterTraits { shader_f16: false, ..adapter(DeviceType::DiscreteGpu, Some(32)) };
        let e = KernelPolicy::new(no_f16, &f16("native")).unwrap_err().to_string();
        assert!(e.contains("SHADER_F16") && e.contains("`unpack`"), "{e}");
        for (smallest, says) in [(Some(4), "smallest is 4"), (None, "no subgroup operations")] {
            let e = err(DeviceType::Cpu, smallest, set(Some("broadcast"), None, None));
            assert!(e.contains("at least 8 lanes") && e.contains(says) && e.contains("`register`"), "{e}");
        }
    }
}

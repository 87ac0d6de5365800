//! GPU context: instance, adapter choice, device with the adapter's own limits.
//!
//! Adapter choice, in order: `--adapter <index|name substring>` (or `RAGDRIVE_ADAPTER`),
//! else the best discrete GPU, then integrated, then virtual, then CPU (lavapipe).
//! `WGPU_BACKEND` (e.g. `vulkan`, `metal`, `dx12`, `gl`) restricts the backends searched.

use anyhow::{anyhow, bail, Context as _, Result};
use serde::Serialize;

use super::policy::{uniform_input_fits, AdapterTraits, F16Loads, KernelPolicy, MatvecInput};
use super::shaders::WeightStorage;

/// What one adapter offers, as printed by `ragdrive adapters`.
#[derive(Debug, Clone, Serialize)]
pub struct AdapterSummary {
    pub index: usize,
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroups_per_dimension: u32,
    pub shader_f16: bool,
    /// `unpack2x16float` is available (DownlevelFlags::SHADER_F16_IN_F32): packed f16 weights.
    pub f16_weights: bool,
    pub subgroup: bool,
    /// The fewest lanes a subgroup may have on this adapter (meaningful with `subgroup`).
    pub subgroup_min_size: u32,
    pub timestamp_query: bool,
}

impl AdapterSummary {
    fn new(index: usize, adapter: &wgpu::Adapter) -> Self {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let features = adapter.features();
        Self {
            index,
            name: info.name,
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver,
            driver_info: info.driver_info,
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_buffer_size: limits.max_buffer_size,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            shader_f16: features.contains(wgpu::Features::SHADER_F16),
            f16_weights: adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::SHADER_F16_IN_F32),
            subgroup: features.contains(wgpu::Features::SUBGROUP),
            subgroup_min_size: info.subgroup_min_size,
            timestamp_query: features.contains(wgpu::Features::TIMESTAMP_QUERY),
        }
    }
}

/// An instance over `backends`, unless `WGPU_BACKEND` names others.
fn instance(backends: wgpu::Backends) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    wgpu::Instance::new(desc.with_env())
}

fn all_adapters(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
}

/// Every adapter the instance can see.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let instance = instance(wgpu::Backends::all());
    all_adapters(&instance).iter().enumerate().map(|(i, a)| AdapterSummary::new(i, a)).collect()
}

fn rank(device_type: wgpu::DeviceType) -> u8 {
    match device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Picks an adapter by `selector` (an index or a case-insensitive name substring) or, with
/// none, the best one by device type (Vulkan before GL for equal types).
fn choose(adapters: Vec<wgpu::Adapter>, selector: Option<&str>) -> Result<(usize, wgpu::Adapter)> {
    if adapters.is_empty() {
        bail!(
            "no GPU adapter found. On Linux without a GPU install lavapipe \
             (`apt-get install mesa-vulkan-drivers`); `ragdrive adapters` lists what is visible"
        );
    }
    let names: Vec<String> = adapters
        .iter()
        .enumerate()
        .map(|(i, a)| format!("{i}: {} ({:?})", a.get_info().name, a.get_info().backend))
        .collect();
    if let Some(sel) = selector {
        let found = match sel.parse::<usize>() {
            Ok(i) if i < adapters.len() => Some(i),
            Ok(i) => bail!("adapter index {i} out of range; adapters: {}", names.join(", ")),
            Err(_) => {
                let needle = sel.to_lowercase();
                adapters.iter().position(|a| a.get_info().name.to_lowercase().contains(&needle))
            }
        };
        let i = found.ok_or_else(|| anyhow!("no adapter matches `{sel}`; adapters: {}", names.join(", ")))?;
        return Ok((i, adapters.into_iter().nth(i).expect("index checked")));
    }
    let backend_rank = |b: wgpu::Backend| match b {
        wgpu::Backend::Gl => 1,
        _ => 0,
    };
    let best = adapters
        .iter()
        .enumerate()
        .min_by_key(|(i, a)| {
            let info = a.get_info();
            (rank(info.device_type), backend_rank(info.backend), *i)
        })
        .map(|(i, _)| i)
        .expect("non-empty");
    Ok((best, adapters.into_iter().nth(best).expect("index checked")))
}

/// The device and queue the engine runs on, with what it chose to use.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    pub limits: wgpu::Limits,
    /// Kernel family and attention kernel choice, with the environment's overrides.
    pub policy: KernelPolicy,
    /// Timestamp queries were offered and enabled.
    pub timestamps: bool,
    /// Keep naga's bounds checks in shaders (`RAGDRIVE_CHECKED_SHADERS=1`).
    pub checked_shaders: bool,
    pub(crate) pool: std::sync::Arc<super::buffer::BufferPool>,
    pub(crate) pipelines: super::pipelines::PipelineCache,
    /// Pending pass timestamps, when `timestamps` is on (`RAGDRIVE_GPU_TIMING=0` turns them off).
    pub(crate) timer: Option<super::timer::GpuTimer>,
    dummy: std::sync::OnceLock<super::buffer::GpuBuffer>,
}

impl GpuContext {
    /// Creates the context on the adapter named by `selector`, else `RAGDRIVE_ADAPTER`, else
    /// the best available one.
    pub fn new(selector: Option<&str>) -> Result<Self> {
        let env_sel = std::env::var("RAGDRIVE_ADAPTER").ok();
        let selector = selector.or(env_sel.as_deref());
        // An index selects from the same list as `ragdrive adapters` (all backends).
        // Otherwise Vulkan/Metal/DX12 come first and GL is searched only when none of them
        // has an adapter: probing GL through EGL is slow and noisy on headless machines.
        let by_index = selector.is_some_and(|s| s.parse::<usize>().is_ok());
        let mut adapters =
            all_adapters(&instance(if by_index { wgpu::Backends::all() } else { wgpu::Backends::PRIMARY }));
        if adapters.is_empty() && !by_index {
            adapters = all_adapters(&instance(wgpu::Backends::all()));
        }
        let (index, adapter) = choose(adapters, selector)?;
        let summary = AdapterSummary::new(index, &adapter);
        // Ask for the adapter's own limits: the 128 MiB defaults are too small for 7B weights.
        let limits = adapter.limits();
        let offered = adapter.features();
        // Weights are stored as f16 packed in u32 and unpacked with `unpack2x16float`, which is
        // core WGSL, so SHADER_F16 is not required; where offered, it lets the matmuls read
        // the same words as f16, and SUBGROUP serves the matrix-vector reduction and the
        // broadcast matmul (policy.rs).
        let wanted = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SUBGROUP | wgpu::Features::SHADER_F16;
        let features = offered & wanted;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ragdrive"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: Default::default(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .with_context(|| format!("creating a device on adapter `{}`", summary.name))?;
        let subgroup_min_size = features.contains(wgpu::Features::SUBGROUP).then_some(summary.subgroup_min_size);
        let policy = KernelPolicy::from_env(AdapterTraits {
            device_type: adapter.get_info().device_type,
            subgroup_min_size,
            shader_f16: features.contains(wgpu::Features::SHADER_F16),
            max_texture_side: limits.max_texture_dimension_2d,
            max_uniform_binding: limits.max_uniform_buffer_binding_size,
        })?;
        let timestamps = features.contains(wgpu::Features::TIMESTAMP_QUERY)
            && std::env::var("RAGDRIVE_GPU_TIMING").map_or(true, |v| v != "0");
        Ok(Self {
            device,
            queue,
            timestamps,
            timer: timestamps.then(Default::default),
            adapter: summary,
            limits,
            policy,
            checked_shaders: std::env::var("RAGDRIVE_CHECKED_SHADERS").is_ok_and(|v| v == "1"),
            pool: Default::default(),
            pipelines: Default::default(),
            dummy: Default::default(),
        })
    }

    /// The weight storages this device can hold: buffers, and textures where its textures
    /// are [`WEIGHT_TEXTURE_WIDTH`] texels wide or more (tests and benchmarks run each).
    pub fn weight_storages(&self) -> Vec<WeightStorage> {
        let mut s = vec![WeightStorage::Buffer];
        if self.max_texture_words() > 0 {
            s.push(WeightStorage::Texture);
        }
        s
    }

    /// The matrix-vector inputs this device can bind: storage, and a uniform where it allows
    /// [`X_UNIFORM_BYTES`](super::policy::X_UNIFORM_BYTES) bindings (tests and benchmarks run each).
    pub fn matvec_inputs(&self) -> Vec<MatvecInput> {
        let mut i = vec![MatvecInput::Storage];
        if uniform_input_fits(self.limits.max_uniform_buffer_binding_size) {
            i.push(MatvecInput::Uniform);
        }
        i
    }

    /// The largest byte range one binding may cover on this device.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size)
    }

    /// One line saying what the engine runs on and how.
    pub fn describe(&self) -> String {
        format!(
            "adapter {} `{}` ({}, {}), kernels: {:?}, matvec: {:?} from {:?} input, weights in {}s, f16 weights: {}, timestamps: {}",
            self.adapter.index,
            self.adapter.name,
            self.adapter.backend,
            self.adapter.device_type,
            self.policy.family,
            self.policy.matvec,
            self.policy.matvec_input,
            self.policy.weight_storage.name(),
            match (self.adapter.f16_weights, self.policy.f16_loads) {
                (false, _) => "unavailable (f32 only)",
                (true, F16Loads::Unpack) => "packed, unpack2x16float",
                (true, F16Loads::Native) => "packed, matmuls read them as f16 (shader-f16)",
            },
            if self.timestamps { "on" } else { "off" }
        )
    }

    /// A one-word buffer bound where a kernel's optional input is absent.
    pub fn dummy(&self) -> &super::buffer::GpuBuffer {
        self.dummy.get_or_init(|| self.zeros(1).expect("a 4-byte buffer always fits"))
    }

    /// Blocks until all submitted work has finished.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| anyhow!("waiting for the GPU: {e}"))
    }
}

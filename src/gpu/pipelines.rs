//! Compiled compute pipelines, cached by (kernel, variant, entry point).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::context::GpuContext;
use super::kernel::{Entry, KernelModule};

/// (kernel name, variant name): one shader module.
type ModuleKey = (&'static str, &'static str);

#[derive(Default)]
pub struct PipelineCache {
    modules: Mutex<HashMap<ModuleKey, Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<(ModuleKey, &'static str), Arc<wgpu::ComputePipeline>>>,
}

fn key(module: KernelModule) -> ModuleKey {
    (module.kernel.name, module.variant.name)
}

impl GpuContext {
    fn module(&self, module: KernelModule) -> Arc<wgpu::ShaderModule> {
        let mut modules = self.pipelines.modules.lock().expect("module cache lock");
        modules
            .entry(key(module))
            .or_insert_with(|| {
                let label = module.name();
                let desc = wgpu::ShaderModuleDescriptor {
                    label: Some(&label),
                    source: wgpu::ShaderSource::Wgsl(module.text().into()),
                };
                let shader = if self.checked_shaders {
                    self.device.create_shader_module(desc)
                } else {
                    // SAFETY: every kernel bounds-checks its own indices against the sizes in
                    // its parameters, and the Rust wrappers validate those sizes against the
                    // buffers before dispatch. Naga's injected checks cost up to a third of
                    // matmul throughput on lavapipe (docs/lavapipe.md).
                    // RAGDRIVE_CHECKED_SHADERS=1 turns them back on.
                    unsafe { self.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
                };
                Arc::new(shader)
            })
            .clone()
    }

    /// The pipeline for `entry` of `module`, compiled on first use.
    pub(crate) fn pipeline(&self, module: KernelModule, entry: &'static Entry) -> Arc<wgpu::ComputePipeline> {
        let cache_key = (key(module), entry.name);
        if let Some(p) = self.pipelines.pipelines.lock().expect("pipeline cache lock").get(&cache_key) {
            return p.clone();
        }
        let shader = self.module(module);
        let pipeline = Arc::new(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry.name),
            layout: None,
            module: &shader,
            entry_point: Some(entry.name),
            compilation_options: Default::default(),
            cache: None,
        }));
        self.pipelines.pipelines.lock().expect("pipeline cache lock").insert(cache_key, pipeline.clone());
        pipeline
    }
}

//! Compiled compute pipelines, cached by (module, entry point).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::context::GpuContext;
use super::shaders::ShaderSource;

#[derive(Default)]
pub struct PipelineCache {
    modules: Mutex<HashMap<&'static str, Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<(&'static str, &'static str), Arc<wgpu::ComputePipeline>>>,
}

impl GpuContext {
    fn module(&self, source: &'static ShaderSource) -> Arc<wgpu::ShaderModule> {
        let mut modules = self.pipelines.modules.lock().expect("module cache lock");
        modules
            .entry(source.name)
            .or_insert_with(|| {
                let desc = wgpu::ShaderModuleDescriptor {
                    label: Some(source.name),
                    source: wgpu::ShaderSource::Wgsl(source.text().into()),
                };
                let module = if self.checked_shaders {
                    self.device.create_shader_module(desc)
                } else {
                    // SAFETY: every kernel bounds-checks its own indices against the sizes in
                    // its parameters, and the Rust wrappers validate those sizes against the
                    // buffers before dispatch. Naga's injected checks cost up to a third of
                    // matmul throughput (REFERENCE.md section 11). RAGDRIVE_CHECKED_SHADERS=1
                    // turns them back on.
                    unsafe { self.device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
                };
                Arc::new(module)
            })
            .clone()
    }

    /// The pipeline for `entry` in `source`, compiled on first use.
    pub fn pipeline(&self, source: &'static ShaderSource, entry: &'static str) -> Arc<wgpu::ComputePipeline> {
        if let Some(p) = self.pipelines.pipelines.lock().expect("pipeline cache lock").get(&(source.name, entry)) {
            return p.clone();
        }
        let module = self.module(source);
        let pipeline = Arc::new(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        }));
        self.pipelines.pipelines.lock().expect("pipeline cache lock").insert((source.name, entry), pipeline.clone());
        pipeline
    }
}

//! Every shader module (each variant of each declared kernel) parses and validates with naga
//! (errors point at file and line) and translates to SPIR-V, MSL and HLSL, so the Vulkan,
//! Metal and DX12 back ends are checked here even though only lavapipe runs.

use naga::back::{hlsl, msl, spv};
use naga::valid::{Capabilities, ValidationFlags, Validator};
use ragdrive::gpu::shaders::{DEFINES_FILE, F16_NATIVE_VARIANT};
use ragdrive::gpu::KernelModule;
use ragdrive::kernels::ALL;

/// Every module the engine may compile.
pub fn modules() -> impl Iterator<Item = KernelModule> {
    ALL.iter().flat_map(|kernel| kernel.modules())
}

/// The parsed and validated module.
pub fn module_and_info(src: KernelModule) -> (naga::Module, naga::valid::ModuleInfo) {
    let name = src.name();
    let text = src.text();
    let composition = src.composition();
    let module = naga::front::wgsl::parse_str(&text).unwrap_or_else(|e| {
        let line = e.location(&text).map(|l| l.line_number as usize).unwrap_or(0);
        let (file, file_line) = composition.locate(line);
        panic!("{name} ({file}:{file_line}): {}", e.emit_to_string(&text))
    });
    // The capabilities beyond the WebGPU baseline: unpack2x16float for packed f16 weights
    // (wgpu DownlevelFlags::SHADER_F16_IN_F32, offered by Vulkan, Metal, DX12 and GL 4.2+),
    // subgroup arithmetic in compute shaders for the matrix-vector reduction where the
    // adapter offers SUBGROUP (the policy runs the tree elsewhere), and f16 values in shaders
    // and storage for the native f16 loader where it offers SHADER_F16 (the same).
    let capabilities = Capabilities::SHADER_FLOAT16_IN_FLOAT32 | Capabilities::SUBGROUP | Capabilities::SHADER_FLOAT16;
    let info = Validator::new(ValidationFlags::all(), capabilities)
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: validation failed: {}", e.emit_to_string(&text)));
    (module, info)
}

#[test]
fn every_shader_validates() {
    for src in modules() {
        module_and_info(src);
    }
}

#[test]
fn every_shader_translates_to_spirv_msl_hlsl() {
    for src in modules() {
        let name = src.name();
        let (module, info) = module_and_info(src);
        spv::write_vec(&module, &info, &spv::Options::default(), None)
            .unwrap_or_else(|e| panic!("{name}: SPIR-V: {e}"));
        for ep in &module.entry_points {
            let pipeline =
                msl::PipelineOptions { entry_point: Some((ep.stage, ep.name.clone())), ..Default::default() };
            msl::write_string(&module, &info, &msl::Options::default(), &pipeline)
                .unwrap_or_else(|e| panic!("{name} / {}: MSL: {e}", ep.name));
        }
        let mut out = String::new();
        // Shader model 6.2: what wgpu's DX12 back end needs to offer SHADER_F16 (and more than
        // the 6.0 of subgroup operations). naga's writer does not check it; DXC is not run.
        let options = hlsl::Options { shader_model: hlsl::ShaderModel::V6_2, ..Default::default() };
        let pipeline_options = hlsl::PipelineOptions::default();
        let mut writer = hlsl::Writer::new(&mut out, &options, &pipeline_options);
        writer.write(&module, &info, None).unwrap_or_else(|e| panic!("{name}: HLSL: {e}"));
    }
}

#[test]
fn line_mapping_points_into_the_right_file() {
    // A weight-format variant: the loader prelude, then the kernel's file.
    let src = ragdrive::kernels::matmul::MATMUL.variant("f16").composition();
    let first_len = src.files[0].text.lines().count();
    assert_eq!(src.locate(1), (src.files[0].name, 1));
    assert_eq!(src.locate(first_len + 2), (src.files[1].name, 2));
    // A variant with a WGSL extension: its `enable` line comes first, then the loader.
    let src = ragdrive::kernels::matmul::MATMUL.variant(F16_NATIVE_VARIANT).composition();
    assert!(src.text().starts_with("enable f16;\n"));
    assert_eq!(src.locate(1), (DEFINES_FILE, 1));
    assert_eq!(src.locate(2), (src.files[0].name, 1));
    // A define variant: the rendered defines come first.
    let src = ragdrive::kernels::attention::ATTENTION_TILED.variant("d64").composition();
    let defines = src.defines.len();
    assert_eq!(src.locate(defines), (DEFINES_FILE, defines));
    assert_eq!(src.locate(defines + 1), (src.files[0].name, 1));
}

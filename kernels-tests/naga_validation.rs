//! Every shader module parses and validates with naga (errors point at file and line) and
//! translates to SPIR-V, MSL and HLSL, so the Vulkan, Metal and DX12 back ends are checked
//! here even though only lavapipe runs.

use naga::back::{hlsl, msl, spv};
use naga::valid::{Capabilities, ValidationFlags, Validator};
use ragdrive::gpu::shaders::ALL;

fn module_and_info(src: &ragdrive::gpu::shaders::ShaderSource) -> (naga::Module, naga::valid::ModuleInfo) {
    let text = src.text();
    let module = naga::front::wgsl::parse_str(&text).unwrap_or_else(|e| {
        let line = e.location(&text).map(|l| l.line_number as usize).unwrap_or(0);
        let (file, file_line) = src.locate(line);
        panic!("{} ({file}:{file_line}): {}", src.name, e.emit_to_string(&text))
    });
    let info = // The one capability beyond the WebGPU baseline: unpack2x16float for packed f16 weights
    // (wgpu DownlevelFlags::SHADER_F16_IN_F32, offered by Vulkan, Metal, DX12 and GL 4.2+).
    Validator::new(ValidationFlags::all(), Capabilities::SHADER_FLOAT16_IN_FLOAT32)
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}: validation failed: {}", src.name, e.emit_to_string(&text)));
    (module, info)
}

#[test]
fn every_shader_validates() {
    for src in ALL {
        module_and_info(src);
    }
}

#[test]
fn every_shader_translates_to_spirv_msl_hlsl() {
    for src in ALL {
        let (module, info) = module_and_info(src);
        spv::write_vec(&module, &info, &spv::Options::default(), None)
            .unwrap_or_else(|e| panic!("{}: SPIR-V: {e}", src.name));
        for ep in &module.entry_points {
            let pipeline =
                msl::PipelineOptions { entry_point: Some((ep.stage, ep.name.clone())), ..Default::default() };
            msl::write_string(&module, &info, &msl::Options::default(), &pipeline)
                .unwrap_or_else(|e| panic!("{} / {}: MSL: {e}", src.name, ep.name));
        }
        let mut out = String::new();
        let options = hlsl::Options::default();
        let pipeline_options = hlsl::PipelineOptions::default();
        let mut writer = hlsl::Writer::new(&mut out, &options, &pipeline_options);
        writer.write(&module, &info, None).unwrap_or_else(|e| panic!("{}: HLSL: {e}", src.name));
    }
}

#[test]
fn line_mapping_points_into_the_right_file() {
    let src = &ragdrive::gpu::shaders::MATMUL_F16;
    let first_len = src.files[0].1.lines().count();
    assert_eq!(src.locate(1), (src.files[0].0, 1));
    assert_eq!(src.locate(first_len + 2), (src.files[1].0, 2));
}

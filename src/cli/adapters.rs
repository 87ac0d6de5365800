//! `ragdrive adapters [--json]`: every adapter wgpu can see, with the limits that matter.

use anyhow::Result;
use clap::Args;
use ragdrive_core::outln;

use ragdrive::gpu::context::list_adapters;

#[derive(Debug, Args)]
pub struct AdaptersArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn mib(bytes: u64) -> String {
    format!("{} MiB", bytes >> 20)
}

pub fn run(args: &AdaptersArgs) -> Result<()> {
    let adapters = list_adapters();
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&adapters)?);
        return Ok(());
    }
    if adapters.is_empty() {
        outln!("no adapters found (on Linux without a GPU: apt-get install mesa-vulkan-drivers)");
    }
    let yes = |b: bool| if b { "yes" } else { "no" };
    for a in adapters {
        outln!("[{}] {} ({}, {})", a.index, a.name, a.backend, a.device_type);
        outln!("    driver: {} {}", a.driver, a.driver_info);
        outln!(
            "    max storage binding {}, max buffer {}, workgroup storage {} KiB, invocations {}",
            mib(a.max_storage_buffer_binding_size),
            mib(a.max_buffer_size),
            a.max_compute_workgroup_storage_size / 1024,
            a.max_compute_invocations_per_workgroup
        );
        outln!(
            "    SHADER_F16: {}, SUBGROUP: {}, TIMESTAMP_QUERY: {}, packed f16 weights: {}",
            yes(a.shader_f16),
            yes(a.subgroup),
            yes(a.timestamp_query),
            yes(a.f16_weights)
        );
    }
    Ok(())
}

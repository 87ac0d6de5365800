//! The host memory a model load should stay under (docs/benchmarks.md): the weights' bytes
//! on the GPU x 1.3 + 1 GB where device memory is host memory (CPU and integrated adapters:
//! the weights live there once, plus at most a bounded share in flight), and x 0.3 + 1 GB on
//! a discrete GPU (where they only pass through the host on their way to device buffers).

/// The fixed part of the bound: the process, the driver and the pieces in flight.
const BASE_BYTES: f64 = 1e9;

/// Bytes the host may hold per weight byte on the GPU, for an adapter of `device_type`.
pub fn per_weight_byte(device_type: &str) -> f64 {
    match device_type {
        "Cpu" | "IntegratedGpu" => 1.3,
        _ => 0.3,
    }
}

/// The bound on peak RSS while loading `weight_bytes` onto an adapter of `device_type`
/// (wgpu's `DeviceType` as `{:?}` writes it).
pub fn rss_limit_bytes(weight_bytes: u64, device_type: &str) -> u64 {
    (weight_bytes as f64 * per_weight_byte(device_type) + BASE_BYTES) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_memory_adapters_hold_the_weights_discrete_ones_pass_them_through() {
        assert_eq!(rss_limit_bytes(1_000_000_000, "Cpu"), 2_300_000_000);
        assert_eq!(rss_limit_bytes(1_000_000_000, "IntegratedGpu"), 2_300_000_000);
        assert_eq!(rss_limit_bytes(1_000_000_000, "DiscreteGpu"), 1_300_000_000);
    }
}

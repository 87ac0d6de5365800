// Weight loader for f32 storage: `w` holds rows of `stride` f32 values.
// Composed in front of a kernel that reads weights through w1/w4 (`WEIGHT_VARIANTS` in
// src/gpu/shaders.rs; such a kernel declares the binding `w` at slot 1).
@group(0) @binding(1) var<storage, read> w: array<f32>;

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    return w[row * stride + k];
}

// Four consecutive values starting at k (k + 3 must be inside the row).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let i = row * stride + k;
    return vec4<f32>(w[i], w[i + 1u], w[i + 2u], w[i + 3u]);
}

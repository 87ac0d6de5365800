// X of linear_io.wgsl from a uniform buffer, for the matrix-vector kernels (one row): the
// binding is X_UNIFORM_VEC4S vec4s (64 KiB, `X_UNIFORM_BYTES` in src/kernels/matmul.rs)
// of the X buffer from a byte offset the uniform-offset alignment allows, and `x_offset`
// counts from there, so value k is element x_offset + k of the binding, at any alignment.
// On lavapipe a uniform load at a per-lane index is one gather, where a storage load is a
// bounds-checked loop over the lanes (docs/lavapipe.md).
const X_UNIFORM_VEC4S: u32 = 4096u;
@group(0) @binding(2) var<uniform> x: array<vec4<f32>, X_UNIFORM_VEC4S>;

fn x_at(i: u32) -> f32 {
    return x[i >> 2u][i & 3u];
}

fn x4(row: u32, k: u32) -> vec4<f32> {
    let i = p.x_offset + row * p.x_stride + k;
    return vec4<f32>(x_at(i), x_at(i + 1u), x_at(i + 2u), x_at(i + 3u));
}

fn x1(row: u32, k: u32) -> f32 {
    return x_at(p.x_offset + row * p.x_stride + k);
}

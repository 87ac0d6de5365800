// X of linear_io.wgsl from a uniform buffer, for the matrix-vector kernels (one row): the
// binding is X_UNIFORM_VEC4S vec4s (64 KiB, `X_UNIFORM_BYTES` in src/gpu/policy.rs) of
// the X buffer from a byte offset the uniform-offset alignment allows, and `x_offset`
// counts from there, so element i of the binding, at any alignment, is component i % 4 of
// vec4 i / 4. On lavapipe a uniform load at a per-lane index is one gather, where a
// storage load is a bounds-checked loop over the lanes (docs/lavapipe.md).
const X_UNIFORM_VEC4S: u32 = 4096u;
@group(0) @binding(2) var<uniform> x: array<vec4<f32>, X_UNIFORM_VEC4S>;

fn x_at(i: u32) -> f32 {
    return x[i >> 2u][i & 3u];
}

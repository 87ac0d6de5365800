// X of linear_io.wgsl from a storage buffer: value k of row `row` is
// x[x_offset + row * x_stride + k].
@group(0) @binding(2) var<storage, read> x: array<f32>;

fn x4(row: u32, k: u32) -> vec4<f32> {
    let i = p.x_offset + row * p.x_stride + k;
    return vec4<f32>(x[i], x[i + 1u], x[i + 2u], x[i + 3u]);
}

fn x1(row: u32, k: u32) -> f32 {
    return x[p.x_offset + row * p.x_stride + k];
}

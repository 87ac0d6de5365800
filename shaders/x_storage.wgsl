// X of linear_io.wgsl from a storage buffer: element i of the binding is x[i].
@group(0) @binding(2) var<storage, read> x: array<f32>;

fn x_at(i: u32) -> f32 {
    return x[i];
}

// Rotary position embedding in place, HF rotate-half convention (LlamaRotaryEmbedding):
// for i < d/2: (x_i, x_{i+d/2}) -> (x_i cos - x_{i+d/2} sin, x_{i+d/2} cos + x_i sin),
// angle = position * inv_freq_i. cos/sin come from a table [max_positions, d/2] computed on
// the host exactly as HF does (inv_freq and the product in f32), so results match bit-closely.
// x: rows of `heads * head_dim` values (row stride `stride`) starting at x_offset; row t has
// position pos0 + t (the KV-cache offset during decode).
struct Params {
    rows: u32,
    heads: u32,
    head_dim: u32,
    stride: u32,
    x_offset: u32,
    pos0: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> cos_table: array<f32>;
@group(0) @binding(2) var<storage, read> sin_table: array<f32>;
@group(0) @binding(3) var<storage, read_write> x: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn rope(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let half_dim = p.head_dim / 2u;
    let id = gid.x + gid.y * nwg.x * 64u;
    if (id >= p.rows * p.heads * half_dim) {
        return;
    }
    let i = id % half_dim;
    let h = (id / half_dim) % p.heads;
    let t = id / (half_dim * p.heads);
    let base = p.x_offset + t * p.stride + h * p.head_dim;
    let table = (p.pos0 + t) * half_dim + i;
    let c = cos_table[table];
    let s = sin_table[table];
    let x1 = x[base + i];
    let x2 = x[base + i + half_dim];
    x[base + i] = x1 * c - x2 * s;
    x[base + i + half_dim] = x2 * c + x1 * s;
}

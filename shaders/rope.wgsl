// Rotary position embedding, HF rotate-half convention (LlamaRotaryEmbedding), fused with
// the KV-cache write: for i < d/2, (x_i, x_{i+d/2}) -> (x_i cos - x_{i+d/2} sin,
// x_{i+d/2} cos + x_i sin), angle = position * inv_freq_i. cos/sin come from a table
// [max_positions, d/2] computed on the host exactly as HF does (inv_freq and the product in
// f32), so results match bit-closely.
//
// qkv: rows of the stacked projection, `heads` query heads, then `kv_heads` key heads, then
// `kv_heads` value heads, each `head_dim` values (row stride `stride`, from x_offset); row t
// has position pos0 + t. Queries are rotated in place; keys are rotated into row pos0 + t of
// k_cache and values copied into row pos0 + t of v_cache (cache rows are kv_heads *
// head_dim values). One invocation per pair (i, i + d/2) of every head.
struct Params {
    rows: u32,
    heads: u32,
    kv_heads: u32,
    head_dim: u32,
    stride: u32,
    x_offset: u32,
    pos0: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> cos_table: array<f32>;
@group(0) @binding(2) var<storage, read> sin_table: array<f32>;
@group(0) @binding(3) var<storage, read_write> qkv: array<f32>;
@group(0) @binding(4) var<storage, read_write> k_cache: array<f32>;
@group(0) @binding(5) var<storage, read_write> v_cache: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn rope_qkv(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let half_dim = p.head_dim / 2u;
    let per_row = (p.heads + 2u * p.kv_heads) * half_dim;
    let id = gid.x + gid.y * nwg.x * 64u;
    if (id >= p.rows * per_row) {
        return;
    }
    let t = id / per_row;
    let head = (id % per_row) / half_dim;
    let i = id % half_dim;
    let src = p.x_offset + t * p.stride + head * p.head_dim + i;
    let x1 = qkv[src];
    let x2 = qkv[src + half_dim];
    // Element i of head h in the cache row of position pos0 + t.
    let cache_row = (p.pos0 + t) * p.kv_heads * p.head_dim + i;
    if (head >= p.heads + p.kv_heads) {
        let dst = cache_row + (head - p.heads - p.kv_heads) * p.head_dim;
        v_cache[dst] = x1;
        v_cache[dst + half_dim] = x2;
        return;
    }
    let table = (p.pos0 + t) * half_dim + i;
    let c = cos_table[table];
    let s = sin_table[table];
    let r1 = x1 * c - x2 * s;
    let r2 = x2 * c + x1 * s;
    if (head < p.heads) {
        qkv[src] = r1;
        qkv[src + half_dim] = r2;
    } else {
        let dst = cache_row + (head - p.heads) * p.head_dim;
        k_cache[dst] = r1;
        k_cache[dst + half_dim] = r2;
    }
}

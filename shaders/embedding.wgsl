// Embedding gather: out[t, :] = table[ids[ids_offset + t], :] for the ids that fall in this dispatch's
// row-chunk [row0, row0 + rows) of a table that may be split over several chunks.
// The table loader (w1) is the weight format's (weights_*.wgsl), over the word source that
// binds the chunk at slot 1 (a buffer or a texture: words_*.wgsl).
struct Params {
    tokens: u32,
    width: u32,
    w_stride: u32,
    row0: u32,
    rows: u32,
    ids_offset: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(2) var<storage, read> ids: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn embedding(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * 64u;
    if (id >= p.tokens * p.width) {
        return;
    }
    let t = id / p.width;
    let c = id % p.width;
    let token = ids[p.ids_offset + t];
    if (token >= p.row0 && token < p.row0 + p.rows) {
        out[id] = w1(token - p.row0, p.w_stride, c);
    }
}

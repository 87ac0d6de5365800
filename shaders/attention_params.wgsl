// Parameters and bindings shared by attention.wgsl and attention_tiled.wgsl (composed in
// front of both; the layout they describe is documented in attention.wgsl and mirrored by
// `Params` in src/kernels/attention.rs).
struct Params {
    n_q: u32,
    n_kv: u32,
    heads: u32,
    kv_heads: u32,
    head_dim: u32,
    batches: u32,
    causal: u32,
    pos0: u32,
    q_offset: u32,
    k_offset: u32,
    v_offset: u32,
    o_offset: u32,
    q_seq_stride: u32,
    q_batch_stride: u32,
    kv_seq_stride: u32,
    kv_batch_stride: u32,
    o_seq_stride: u32,
    o_batch_stride: u32,
    scale: f32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> q: array<f32>;
@group(0) @binding(2) var<storage, read> k: array<f32>;
@group(0) @binding(3) var<storage, read> v: array<f32>;
@group(0) @binding(4) var<storage, read_write> o: array<f32>;

// Scaled dot-product attention, one workgroup of 64 invocations per (query, head, batch).
// Element (batch b, position t, head h, dim j) of Q lives at
//   q_offset + b * q_batch_stride + t * q_seq_stride + h * head_dim + j
// and likewise for K, V (kv strides) and O (o strides). This one layout covers LLaMA
// prefill/decode against a KV cache [positions, kv_heads, head_dim] (b = 0), CLIP
// self-attention over the tokens of each frame (b = frame) and LanguageBind's temporal
// attention over the frames at each token position (b = token, seq stride = tokens * D).
// Grouped-query heads: query head h reads kv head h / (heads / kv_heads).
// Causal: query t (absolute position pos0 + t) sees keys 0 ..= pos0 + t.
// Keys are processed in blocks of 256 with an online softmax (running max and sum);
// the workgroup reductions come from reduce.wgsl and Params and the bindings from
// attention_params.wgsl, both composed in front.
const BLOCK: u32 = 256u;
const MAX_DIMS_PER_THREAD: u32 = 4u; // head_dim <= 256
const NEG: f32 = -3.0e38;
var<workgroup> scores: array<f32, 256>;
@compute @workgroup_size(64, 1, 1)
fn attention(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let item = wg.x + wg.y * nwg.x;
    if (item >= p.n_q * p.heads * p.batches) {
        return;
    }
    let t = item % p.n_q;
    let h = (item / p.n_q) % p.heads;
    let b = item / (p.n_q * p.heads);
    let kvh = h / (p.heads / p.kv_heads);
    let q_base = p.q_offset + b * p.q_batch_stride + t * p.q_seq_stride + h * p.head_dim;
    let k_base = p.k_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    let v_base = p.v_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    var n_keys = p.n_kv;
    if (p.causal != 0u) {
        n_keys = min(p.n_kv, p.pos0 + t + 1u);
    }
    var m = NEG;
    var l = 0.0;
    var acc: array<f32, 4>;
    for (var k0 = 0u; k0 < n_keys; k0 += BLOCK) {
        var local_max = NEG;
        for (var kk = tid; kk < BLOCK; kk += 64u) {
            let key = k0 + kk;
            var s = NEG;
            if (key < n_keys) {
                let kb = k_base + key * p.kv_seq_stride;
                var d = 0.0;
                for (var j = 0u; j < p.head_dim; j++) {
                    d += q[q_base + j] * k[kb + j];
                }
                s = d * p.scale;
            }
            scores[kk] = s;
            local_max = max(local_max, s);
        }
        let new_m = max(m, reduce_max(tid, local_max));
        let correction = exp(m - new_m);
        var local_sum = 0.0;
        for (var kk = tid; kk < BLOCK; kk += 64u) {
            var e = 0.0;
            if (k0 + kk < n_keys) {
                e = exp(scores[kk] - new_m);
            }
            scores[kk] = e;
            local_sum += e;
        }
        l = l * correction + reduce_sum(tid, local_sum);
        let block_len = min(BLOCK, n_keys - k0);
        for (var r = 0u; r < MAX_DIMS_PER_THREAD; r++) {
            let j = tid + r * 64u;
            if (j < p.head_dim) {
                var s = 0.0;
                for (var kk = 0u; kk < block_len; kk++) {
                    s += scores[kk] * v[v_base + (k0 + kk) * p.kv_seq_stride + j];
                }
                acc[r] = acc[r] * correction + s;
            }
        }
        m = new_m;
        workgroupBarrier();
    }
    let o_base = p.o_offset + b * p.o_batch_stride + t * p.o_seq_stride + h * p.head_dim;
    for (var r = 0u; r < MAX_DIMS_PER_THREAD; r++) {
        let j = tid + r * 64u;
        if (j < p.head_dim) {
            o[o_base + j] = acc[r] / l;
        }
    }
}

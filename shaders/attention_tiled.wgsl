// Query-tiled scaled dot-product attention, for n_q > 1 (prefill, CLIP, temporal attention).
// Params and bindings come from attention_params.wgsl, the strided layouts are those of
// attention.wgsl (see there). MAX_D, the head-dim bucket (head_dim padded with zeros up to
// it), is a define rendered in front: one variant per bucket (`ATTENTION_TILED` in
// src/kernels/attention.rs).
//
// One workgroup of TILE = 64 invocations per (tile of 64 queries, head, batch). Invocation i
// owns query t0 + i: its scaled query, running max and sum and the output accumulator stay
// in registers. `attention_tiled_2rows` (used when n_q > 64) gives each invocation two
// queries, t0 + i and t0 + 64 + i, of a 128-query tile, so every K/V element read from
// workgroup memory feeds two queries: on lavapipe 1.6-3x faster than one query per
// invocation at head_dim 16, 32, 64, 128 and 256 (benches/README.md).
// Each block of keys and values is staged once in workgroup memory and read by the whole
// tile (every invocation reads the same element at the same time, a broadcast). Within a
// block, keys go in groups of 8 (4 in the two-query variant) with one online-softmax rescale
// per group; scores are kept in base 2 (the query is scaled by scale * log2 e, then exp2).
// Causal tiles stop at the last key their last query sees, so fully masked blocks are never
// loaded; the diagonal blocks mask per query. No early return and no branch around the
// loops: workgroups past the grid and queries past n_q compute a clamped copy and store
// nothing.

const D4: u32 = MAX_D / 4u;
const BLOCK_KEYS: u32 = 2048u / MAX_D; // keys per staged block: one K and one V block fill 8 KiB each
const TILE: u32 = 64u;
const QT: u32 = 128u; // queries per workgroup of attention_tiled_2rows
const NEG: f32 = -3.0e38;
const LOG2E: f32 = 1.4426950408889634; // scores are kept in base 2: exp2(s log2 e) = exp(s)
var<workgroup> ks: array<vec4<f32>, 512>;
var<workgroup> vs: array<vec4<f32>, 512>;

// Element x of the row starting at `base`, zero past head_dim (the index stays in the row).
fn q_at(base: u32, x: u32) -> f32 {
    return select(0.0, q[base + min(x, p.head_dim - 1u)], x < p.head_dim);
}
fn k_at(base: u32, x: u32) -> f32 {
    return select(0.0, k[base + min(x, p.head_dim - 1u)], x < p.head_dim);
}
fn v_at(base: u32, x: u32) -> f32 {
    return select(0.0, v[base + min(x, p.head_dim - 1u)], x < p.head_dim);
}

// Stages keys/values kb .. kb + n into ks/vs ([key][chunk of 4 dims]), zeros from n up to
// the next multiple of 8 (the key groups read that far); the rest of a short block is not
// touched.
fn stage(lid: u32, k_base: u32, v_base: u32, kb: u32, n: u32) {
    workgroupBarrier(); // the previous block is no longer read
    let staged = min(BLOCK_KEYS, (n + 7u) & ~7u);
    for (var i = lid; i < staged * D4; i += TILE) {
        let j = i / D4;
        let x = (i % D4) * 4u;
        let row = min(kb + j, p.n_kv - 1u) * p.kv_seq_stride;
        let live = j < n;
        let kr = k_base + row;
        let vr = v_base + row;
        ks[i] = select(vec4<f32>(0.0), vec4<f32>(k_at(kr, x), k_at(kr, x + 1u), k_at(kr, x + 2u), k_at(kr, x + 3u)), live);
        vs[i] = select(vec4<f32>(0.0), vec4<f32>(v_at(vr, x), v_at(vr, x + 1u), v_at(vr, x + 2u), v_at(vr, x + 3u)), live);
    }
    workgroupBarrier();
}

@compute @workgroup_size(64, 1, 1)
fn attention_tiled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n_tiles = (p.n_q + TILE - 1u) / TILE;
    let total = n_tiles * p.heads * p.batches;
    let item = wg.x + wg.y * nwg.x;
    let it = min(item, total - 1u);
    let tile = it % n_tiles;
    let h = (it / n_tiles) % p.heads;
    let b = it / (n_tiles * p.heads);
    let kvh = h / (p.heads / p.kv_heads);
    let t0 = tile * TILE;
    let t = t0 + lid;
    let tq = min(t, p.n_q - 1u);
    let last = min(t0 + TILE, p.n_q) - 1u;
    let causal = p.causal != 0u;
    // Keys seen by this query and by the tile's last query (causal: pos0 + t + 1).
    let row_end = select(p.n_kv, min(p.n_kv, p.pos0 + tq + 1u), causal);
    let tile_end = select(p.n_kv, min(p.n_kv, p.pos0 + last + 1u), causal);

    let q_base = p.q_offset + b * p.q_batch_stride + tq * p.q_seq_stride + h * p.head_dim;
    let k_base = p.k_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    let v_base = p.v_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    var qv: array<vec4<f32>, D4>;
    var acc: array<vec4<f32>, D4>;
    for (var c = 0u; c < D4; c++) {
        let x = c * 4u;
        qv[c] = vec4<f32>(q_at(q_base, x), q_at(q_base, x + 1u), q_at(q_base, x + 2u), q_at(q_base, x + 3u)) * (p.scale * LOG2E);
        acc[c] = vec4<f32>(0.0);
    }
    var m = NEG;
    var l = 0.0;
    let re = vec4<u32>(row_end);
    for (var kb = 0u; kb < tile_end; kb += BLOCK_KEYS) {
        let n = min(BLOCK_KEYS, tile_end - kb);
        stage(lid, k_base, v_base, kb, n);
        for (var g = 0u; g < n; g += 8u) {
            var s0 = vec4<f32>(0.0);
            var s1 = vec4<f32>(0.0);
            for (var c = 0u; c < D4; c++) {
                let qc = qv[c];
                let r = g * D4 + c;
                s0 += vec4<f32>(dot(qc, ks[r]), dot(qc, ks[r + D4]), dot(qc, ks[r + 2u * D4]), dot(qc, ks[r + 3u * D4]));
                s1 += vec4<f32>(dot(qc, ks[r + 4u * D4]), dot(qc, ks[r + 5u * D4]), dot(qc, ks[r + 6u * D4]), dot(qc, ks[r + 7u * D4]));
            }
            let i0 = vec4<u32>(kb + g) + vec4<u32>(0u, 1u, 2u, 3u);
            let i1 = i0 + vec4<u32>(4u);
            let ok0 = i0 < re;
            let ok1 = i1 < re;
            s0 = select(vec4<f32>(NEG), s0, ok0);
            s1 = select(vec4<f32>(NEG), s1, ok1);
            let s = max(s0, s1);
            let m_new = max(m, max(max(s.x, s.y), max(s.z, s.w)));
            let corr = exp2(m - m_new);
            let p0 = select(vec4<f32>(0.0), exp2(s0 - vec4<f32>(m_new)), ok0);
            let p1 = select(vec4<f32>(0.0), exp2(s1 - vec4<f32>(m_new)), ok1);
            l = l * corr + dot(p0 + p1, vec4<f32>(1.0));
            for (var c = 0u; c < D4; c++) {
                let r = g * D4 + c;
                var a = acc[c] * corr;
                a += p0.x * vs[r] + p0.y * vs[r + D4] + p0.z * vs[r + 2u * D4] + p0.w * vs[r + 3u * D4];
                a += p1.x * vs[r + 4u * D4] + p1.y * vs[r + 5u * D4] + p1.z * vs[r + 6u * D4] + p1.w * vs[r + 7u * D4];
                acc[c] = a;
            }
            m = m_new;
        }
    }
    if (item < total && t < p.n_q) {
        let o_base = p.o_offset + b * p.o_batch_stride + t * p.o_seq_stride + h * p.head_dim;
        for (var c = 0u; c < D4; c++) {
            let a = acc[c] / l;
            for (var i = 0u; i < 4u; i++) {
                let x = c * 4u + i;
                if (x < p.head_dim) {
                    o[o_base + x] = a[i];
                }
            }
        }
    }
}

// Two queries per invocation (see the header); same structure, keys in groups of 4.
@compute @workgroup_size(64, 1, 1)
fn attention_tiled_2rows(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n_tiles = (p.n_q + QT - 1u) / QT;
    let total = n_tiles * p.heads * p.batches;
    let item = wg.x + wg.y * nwg.x;
    let it = min(item, total - 1u);
    let tile = it % n_tiles;
    let h = (it / n_tiles) % p.heads;
    let b = it / (n_tiles * p.heads);
    let kvh = h / (p.heads / p.kv_heads);
    let t0 = tile * QT;
    let ta = t0 + lid;
    let tb = ta + TILE;
    let tqa = min(ta, p.n_q - 1u);
    let tqb = min(tb, p.n_q - 1u);
    let last = min(t0 + QT, p.n_q) - 1u;
    let causal = p.causal != 0u;
    let rea = vec4<u32>(select(p.n_kv, min(p.n_kv, p.pos0 + tqa + 1u), causal));
    let reb = vec4<u32>(select(p.n_kv, min(p.n_kv, p.pos0 + tqb + 1u), causal));
    let tile_end = select(p.n_kv, min(p.n_kv, p.pos0 + last + 1u), causal);
    let qa_base = p.q_offset + b * p.q_batch_stride + tqa * p.q_seq_stride + h * p.head_dim;
    let qb_base = p.q_offset + b * p.q_batch_stride + tqb * p.q_seq_stride + h * p.head_dim;
    let k_base = p.k_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    let v_base = p.v_offset + b * p.kv_batch_stride + kvh * p.head_dim;
    var qa: array<vec4<f32>, D4>;
    var qb: array<vec4<f32>, D4>;
    var acca: array<vec4<f32>, D4>;
    var accb: array<vec4<f32>, D4>;
    for (var c = 0u; c < D4; c++) {
        let x = c * 4u;
        qa[c] = vec4<f32>(q_at(qa_base, x), q_at(qa_base, x + 1u), q_at(qa_base, x + 2u), q_at(qa_base, x + 3u)) * (p.scale * LOG2E);
        qb[c] = vec4<f32>(q_at(qb_base, x), q_at(qb_base, x + 1u), q_at(qb_base, x + 2u), q_at(qb_base, x + 3u)) * (p.scale * LOG2E);
        acca[c] = vec4<f32>(0.0);
        accb[c] = vec4<f32>(0.0);
    }
    var ma = NEG;
    var mb = NEG;
    var la = 0.0;
    var lb = 0.0;
    for (var kb = 0u; kb < tile_end; kb += BLOCK_KEYS) {
        let n = min(BLOCK_KEYS, tile_end - kb);
        stage(lid, k_base, v_base, kb, n);
        for (var g = 0u; g < n; g += 4u) {
            var sa = vec4<f32>(0.0);
            var sb = vec4<f32>(0.0);
            for (var c = 0u; c < D4; c++) {
                let r = g * D4 + c;
                let k0 = ks[r];
                let k1 = ks[r + D4];
                let k2 = ks[r + 2u * D4];
                let k3 = ks[r + 3u * D4];
                let xa = qa[c];
                let xb = qb[c];
                sa += vec4<f32>(dot(xa, k0), dot(xa, k1), dot(xa, k2), dot(xa, k3));
                sb += vec4<f32>(dot(xb, k0), dot(xb, k1), dot(xb, k2), dot(xb, k3));
            }
            let i0 = vec4<u32>(kb + g) + vec4<u32>(0u, 1u, 2u, 3u);
            let oka = i0 < rea;
            let okb = i0 < reb;
            sa = select(vec4<f32>(NEG), sa, oka);
            sb = select(vec4<f32>(NEG), sb, okb);
            let mna = max(ma, max(max(sa.x, sa.y), max(sa.z, sa.w)));
            let mnb = max(mb, max(max(sb.x, sb.y), max(sb.z, sb.w)));
            let ca = exp2(ma - mna);
            let cb = exp2(mb - mnb);
            let pa = select(vec4<f32>(0.0), exp2(sa - vec4<f32>(mna)), oka);
            let pb = select(vec4<f32>(0.0), exp2(sb - vec4<f32>(mnb)), okb);
            la = la * ca + dot(pa, vec4<f32>(1.0));
            lb = lb * cb + dot(pb, vec4<f32>(1.0));
            for (var c = 0u; c < D4; c++) {
                let r = g * D4 + c;
                let v0 = vs[r];
                let v1 = vs[r + D4];
                let v2 = vs[r + 2u * D4];
                let v3 = vs[r + 3u * D4];
                acca[c] = acca[c] * ca + pa.x * v0 + pa.y * v1 + pa.z * v2 + pa.w * v3;
                accb[c] = accb[c] * cb + pb.x * v0 + pb.y * v1 + pb.z * v2 + pb.w * v3;
            }
            ma = mna;
            mb = mnb;
        }
    }
    if (item < total) {
        for (var c = 0u; c < D4; c++) {
            let a = acca[c] / la;
            let bb = accb[c] / lb;
            for (var i = 0u; i < 4u; i++) {
                let x = c * 4u + i;
                if (x < p.head_dim && ta < p.n_q) {
                    o[p.o_offset + b * p.o_batch_stride + ta * p.o_seq_stride + h * p.head_dim + x] = a[i];
                }
                if (x < p.head_dim && tb < p.n_q) {
                    o[p.o_offset + b * p.o_batch_stride + tb * p.o_seq_stride + h * p.head_dim + x] = bb[i];
                }
            }
        }
    }
}

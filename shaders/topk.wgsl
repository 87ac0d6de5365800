// Exact cosine top-k over a matrix of unit-norm embeddings, in two phases.
// The row loader (w1/w4) is the storage format's (weights_*.wgsl), over the word source
// that binds the chunk at slot 1 (a buffer or a texture: words_*.wgsl).
// Order: higher score first; equal scores: lower global index first.
// Phase 1 (topk_candidates): each invocation scans `rows_per_thread` rows of one chunk for
// one query (wg.y = query) and writes its own top-k into the candidate buffer at
//   cand[query * cand_stride + cand_offset + thread * k + j].
// Phase 2 (topk_merge): one workgroup per query merges all candidate lists.
struct Params {
    rows: u32,
    dim: u32,
    w_stride: u32,
    k: u32,
    row_base: u32,
    rows_per_thread: u32,
    cand_offset: u32,
    cand_stride: u32,
    n_candidates: u32,
    n_exclude: u32,
    threads: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(2) var<storage, read> queries: array<f32>;
@group(0) @binding(3) var<storage, read> exclude: array<u32>;
@group(0) @binding(4) var<storage, read_write> cand_score: array<f32>;
@group(0) @binding(5) var<storage, read_write> cand_index: array<u32>;

const MAX_K: u32 = 32u;
const NONE: u32 = 0xffffffffu;
const NEG: f32 = -3.4e38;

fn better(s1: f32, i1: u32, s2: f32, i2: u32) -> bool {
    return s1 > s2 || (s1 == s2 && i1 < i2);
}

var<private> best_s: array<f32, 32>;
var<private> best_i: array<u32, 32>;

fn reset() {
    for (var j = 0u; j < MAX_K; j++) {
        best_s[j] = NEG;
        best_i[j] = NONE;
    }
}

// Insertion into the sorted private list of length p.k.
fn offer(s: f32, i: u32) {
    let last = p.k - 1u;
    if (!better(s, i, best_s[last], best_i[last])) {
        return;
    }
    var j = last;
    while (j > 0u && better(s, i, best_s[j - 1u], best_i[j - 1u])) {
        best_s[j] = best_s[j - 1u];
        best_i[j] = best_i[j - 1u];
        j--;
    }
    best_s[j] = s;
    best_i[j] = i;
}

fn excluded(query: u32, index: u32) -> bool {
    for (var e = 0u; e < p.n_exclude; e++) {
        if (exclude[query * p.n_exclude + e] == index) {
            return true;
        }
    }
    return false;
}

@compute @workgroup_size(64, 1, 1)
fn topk_candidates(@builtin(global_invocation_id) gid: vec3<u32>) {
    let thread = gid.x;
    let query = gid.y;
    if (thread >= p.threads) {
        return;
    }
    reset();
    let q_base = query * p.dim;
    let d4 = p.dim & ~3u;
    let start = thread * p.rows_per_thread;
    let end = min(start + p.rows_per_thread, p.rows);
    for (var r = start; r < end; r++) {
        let global = p.row_base + r;
        if (excluded(query, global)) {
            continue;
        }
        var acc = vec4<f32>(0.0);
        for (var c = 0u; c < d4; c += 4u) {
            acc += vec4<f32>(queries[q_base + c], queries[q_base + c + 1u], queries[q_base + c + 2u], queries[q_base + c + 3u]) * w4(r, p.w_stride, c);
        }
        var s = acc.x + acc.y + acc.z + acc.w;
        for (var c = d4; c < p.dim; c++) {
            s += queries[q_base + c] * w1(r, p.w_stride, c);
        }
        offer(s, global);
    }
    let out = query * p.cand_stride + p.cand_offset + thread * p.k;
    for (var j = 0u; j < p.k; j++) {
        cand_score[out + j] = best_s[j];
        cand_index[out + j] = best_i[j];
    }
}

// Phase 2 writes the final top-k of query q at cand_*[q * cand_stride + n_candidates + j]
// (a reserved tail of the candidate buffers), so no extra bindings are needed.
var<workgroup> merged_s: array<f32, 2048>;
var<workgroup> merged_i: array<u32, 2048>;

@compute @workgroup_size(64, 1, 1)
fn topk_merge(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let query = wg.x;
    reset();
    let base = query * p.cand_stride;
    for (var c = tid; c < p.n_candidates; c += 64u) {
        offer(cand_score[base + c], cand_index[base + c]);
    }
    for (var j = 0u; j < p.k; j++) {
        merged_s[tid * p.k + j] = best_s[j];
        merged_i[tid * p.k + j] = best_i[j];
    }
    workgroupBarrier();
    if (tid == 0u) {
        reset();
        for (var c = 0u; c < 64u * p.k; c++) {
            offer(merged_s[c], merged_i[c]);
        }
        for (var j = 0u; j < p.k; j++) {
            cand_score[base + p.n_candidates + j] = best_s[j];
            cand_index[base + p.n_candidates + j] = best_i[j];
        }
    }
}

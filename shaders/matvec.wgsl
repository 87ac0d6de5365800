// Matrix-vector product for one-row decode (M = 1) over the operands of linear_io.wgsl: a
// workgroup of MV_LANES invocations computes MV_ROWS consecutive outputs. This file holds
// what both ways of stepping over K share; the step file composed after it defines
// `mv_partial` (matvec_span.wgsl: MV_SPAN values per invocation and step, for any K;
// matvec_blocks.wgsl: one 32-value block per invocation and step, for K of at least one
// block per invocation). Either way consecutive invocations read consecutive words of a
// row and each value of x is read once for all MV_ROWS rows. The per-invocation partial
// sums are reduced across the workgroup by the entry point composed last
// (matvec_subgroup.wgsl or matvec_tree.wgsl); workgroups are numbered linearly,
// `wg.x + wg.y * nwg.x`.
const MV_LANES: u32 = 64u;
// Tuned on lavapipe (benches/README.md): 8 rows beat 1, 2 and 4; 16 gained nothing more.
const MV_ROWS: u32 = 8u;

// The workgroup's first output row.
fn mv_row0(wg: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return (wg.x + wg.y * nwg.x) * MV_ROWS;
}

// The rows row0 .. row0 + MV_ROWS; rows past the edge read the last row (valid memory)
// and are not stored.
fn mv_rows(row0: u32) -> array<u32, MV_ROWS> {
    var rows: array<u32, MV_ROWS>;
    for (var r = 0u; r < MV_ROWS; r++) {
        rows[r] = min(row0 + r, p.n - 1u);
    }
    return rows;
}

// `acc` plus the values from k_done on (k_done a multiple of 4, fewer than 32 values left):
// at most 7 groups of 4 (invocations 0..6), then at most 3 single values.
fn mv_tail(acc: array<f32, MV_ROWS>, rows: array<u32, MV_ROWS>, k_done: u32, tid: u32) -> array<f32, MV_ROWS> {
    var out = acc;
    let k4 = p.k & ~3u;
    let kg = k_done + 4u * tid;
    if (kg < k4) {
        let a = x4(0u, kg);
        for (var r = 0u; r < MV_ROWS; r++) {
            out[r] += dot(a, w4(rows[r], p.w_stride, kg));
        }
    }
    let k = k4 + tid;
    if (k < p.k) {
        let a = x1(0u, k);
        for (var r = 0u; r < MV_ROWS; r++) {
            out[r] += a * w1(rows[r], p.w_stride, k);
        }
    }
    return out;
}

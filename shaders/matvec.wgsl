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

// `acc` plus the K % 4 values past the last group of 4 (at most 3: invocations 0..2).
fn mv_tail(acc: array<f32, MV_ROWS>, rows: array<u32, MV_ROWS>, tid: u32) -> array<f32, MV_ROWS> {
    var out = acc;
    let k = (p.k & ~3u) + tid;
    if (k < p.k) {
        let a = x1(0u, k);
        for (var r = 0u; r < MV_ROWS; r++) {
            out[r] += a * w1(rows[r], p.w_stride, k);
        }
    }
    return out;
}

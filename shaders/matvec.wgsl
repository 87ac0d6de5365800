// Matrix-vector product for one-row decode (M = 1) over the operands of linear_io.wgsl: a
// workgroup of MV_LANES invocations computes MV_ROWS consecutive outputs. Each step of the
// workgroup covers MV_LANES * 32 consecutive values of K: invocation t reads the 32-value
// block t of the step (through w_block, one quant block with its scale loaded once) in each
// of the workgroup's rows, so consecutive invocations read consecutive blocks of a row, and
// each value of x is read once for all MV_ROWS rows. Fewer than 32 values left over go 4 at a
// time (w4), then one at a time (w1). The per-invocation partial sums are reduced across the
// workgroup by the entry point composed after this file (matvec_subgroup.wgsl or
// matvec_tree.wgsl); workgroups are numbered linearly, `wg.x + wg.y * nwg.x`.
const MV_LANES: u32 = 64u;
// Tuned on lavapipe (benches/README.md): 8 rows beat 1, 2 and 4; 16 gained nothing more.
// A step of one 32-value block per invocation reads each q8_0 / q4_0 scale once per block
// instead of once per 4 values (docs/lavapipe.md).
const MV_ROWS: u32 = 8u;
const MV_BLOCK: u32 = 32u;

// The workgroup's first output row.
fn mv_row0(wg: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return (wg.x + wg.y * nwg.x) * MV_ROWS;
}

// Invocation `tid`'s partial dot products of rows row0 .. row0 + MV_ROWS with x. Rows past
// the edge read the last row (valid memory) and are not stored.
fn mv_partial(row0: u32, tid: u32) -> array<f32, MV_ROWS> {
    var rows: array<u32, MV_ROWS>;
    for (var r = 0u; r < MV_ROWS; r++) {
        rows[r] = min(row0 + r, p.n - 1u);
    }
    var acc: array<f32, MV_ROWS>;
    let k_blocks = p.k - p.k % MV_BLOCK;
    for (var k = tid * MV_BLOCK; k < k_blocks; k += MV_LANES * MV_BLOCK) {
        var a: array<vec4<f32>, 8>;
        for (var g = 0u; g < 8u; g++) {
            a[g] = x4(0u, k + 4u * g);
        }
        for (var r = 0u; r < MV_ROWS; r++) {
            let b = w_block(rows[r], p.w_stride, k);
            for (var g = 0u; g < 8u; g++) {
                acc[r] += dot(a[g], b[g]);
            }
        }
    }
    // Fewer than 32 values remain: at most 7 groups of 4 (invocations 0..6), then at most 3
    // single values.
    let k4 = p.k & ~3u;
    let kg = k_blocks + 4u * tid;
    if (kg < k4) {
        let a = x4(0u, kg);
        for (var r = 0u; r < MV_ROWS; r++) {
            acc[r] += dot(a, w4(rows[r], p.w_stride, kg));
        }
    }
    let k = k4 + tid;
    if (k < p.k) {
        let a = x1(0u, k);
        for (var r = 0u; r < MV_ROWS; r++) {
            acc[r] += a * w1(rows[r], p.w_stride, k);
        }
    }
    return acc;
}

// Matrix-vector product for one-row decode (M = 1) over the operands of linear_io.wgsl: a
// workgroup of MV_LANES invocations computes MV_ROWS consecutive outputs. Each step of the
// workgroup covers MV_LANES * MV_SPAN consecutive values of K: invocation t reads values
// t * MV_SPAN .. (t + 1) * MV_SPAN of the step (through w4, 4 at a time) in each of the
// workgroup's rows, so consecutive invocations read consecutive words of a row, and each
// value of x is read once for all MV_ROWS rows. The per-invocation partial sums are reduced across the workgroup by
// the entry point composed after this file (matvec_subgroup.wgsl or matvec_tree.wgsl);
// workgroups are numbered linearly, `wg.x + wg.y * nwg.x`.
const MV_LANES: u32 = 64u;
// Tuned on lavapipe (benches/README.md): 8 rows and 8 values per invocation and step beat
// 1, 2 and 4 rows and 4 values; 16 rows or 16 values gained nothing more.
const MV_ROWS: u32 = 8u;
const MV_SPAN: u32 = 8u;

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
    let k4 = p.k & ~3u;
    for (var k0 = tid * MV_SPAN; k0 < k4; k0 += MV_LANES * MV_SPAN) {
        for (var g = 0u; g < MV_SPAN; g += 4u) {
            let k = k0 + g;
            if (k < k4) {
                let a = x4(0u, k);
                for (var r = 0u; r < MV_ROWS; r++) {
                    acc[r] += dot(a, w4(rows[r], p.w_stride, k));
                }
            }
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

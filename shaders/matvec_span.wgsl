// The matrix-vector step for any K (composed after matvec.wgsl): each step of the workgroup
// covers MV_LANES * MV_SPAN consecutive values of K, invocation t reading values
// t * MV_SPAN .. (t + 1) * MV_SPAN of the step through one w8 in each of its rows (one w4
// for a last group of 4 when K % 8 >= 4). 8 values beat 4 and 16 on lavapipe
// (benches/README.md).
const MV_SPAN: u32 = 8u;

// Invocation `tid`'s partial dot products of rows row0 .. row0 + MV_ROWS with x.
fn mv_partial(row0: u32, tid: u32) -> array<f32, MV_ROWS> {
    let rows = mv_rows(row0);
    var acc: array<f32, MV_ROWS>;
    let k4 = p.k & ~3u;
    let k8 = p.k & ~7u;
    for (var k = tid * MV_SPAN; k < k4; k += MV_LANES * MV_SPAN) {
        let a0 = x4(0u, k);
        if (k < k8) {
            let a1 = x4(0u, k + 4u);
            for (var r = 0u; r < MV_ROWS; r++) {
                let b = w8(rows[r], p.w_stride, k);
                acc[r] += dot(a0, b[0]);
                acc[r] += dot(a1, b[1]);
            }
        } else {
            for (var r = 0u; r < MV_ROWS; r++) {
                acc[r] += dot(a0, w4(rows[r], p.w_stride, k));
            }
        }
    }
    return mv_tail(acc, rows, tid);
}

// The matrix-vector step for any K (composed after matvec.wgsl): each step of the workgroup
// covers MV_LANES * MV_SPAN consecutive values of K, invocation t reading values
// t * MV_SPAN .. (t + 1) * MV_SPAN of the step through w4 in each of its rows. 8 values
// beat 4 and 16 on lavapipe (benches/README.md).
const MV_SPAN: u32 = 8u;

// Invocation `tid`'s partial dot products of rows row0 .. row0 + MV_ROWS with x.
fn mv_partial(row0: u32, tid: u32) -> array<f32, MV_ROWS> {
    let rows = mv_rows(row0);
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
    return mv_tail(acc, rows, tid);
}

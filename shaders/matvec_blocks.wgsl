// The matrix-vector step for K of at least one 32-value block per invocation (composed
// after matvec.wgsl; smaller K would leave invocations idle and runs matvec_span.wgsl): each
// step of the workgroup covers MV_LANES * 32 consecutive values of K, invocation t reading
// block t of the step through w_block_dot in each of its rows, so each q8_0 / q4_0 scale is
// loaded and applied once per block instead of once per 4 values (docs/kernels.md).
const MV_BLOCK: u32 = 32u;

// Invocation `tid`'s partial dot products of rows row0 .. row0 + MV_ROWS with x.
fn mv_partial(row0: u32, tid: u32) -> array<f32, MV_ROWS> {
    let rows = mv_rows(row0);
    var acc: array<f32, MV_ROWS>;
    let k_blocks = p.k - p.k % MV_BLOCK;
    for (var k = tid * MV_BLOCK; k < k_blocks; k += MV_LANES * MV_BLOCK) {
        var a: array<vec4<f32>, 8>;
        for (var g = 0u; g < 8u; g++) {
            a[g] = x4(0u, k + 4u * g);
        }
        for (var r = 0u; r < MV_ROWS; r++) {
            acc[r] += w_block_dot(rows[r], p.w_stride, k, a);
        }
    }
    // Fewer than 32 values remain: at most 7 groups of 4 (invocations 0..6), then the K % 4
    // tail.
    let kg = k_blocks + 4u * tid;
    if (kg < (p.k & ~3u)) {
        let a = x4(0u, kg);
        for (var r = 0u; r < MV_ROWS; r++) {
            acc[r] += dot(a, w4(rows[r], p.w_stride, kg));
        }
    }
    return mv_tail(acc, rows, tid);
}

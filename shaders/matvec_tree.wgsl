// The matrix-vector entry point (matvec.wgsl) with a workgroup-memory tree reduction, for
// adapters without subgroup operations.
var<workgroup> mv_partials: array<array<f32, MV_ROWS>, MV_LANES>;

@compute @workgroup_size(64, 1, 1)
fn matvec(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row0 = mv_row0(wg, nwg);
    mv_partials[tid] = mv_partial(row0, tid);
    workgroupBarrier();
    for (var s = MV_LANES / 2u; s > 0u; s >>= 1u) {
        if (tid < s) {
            for (var r = 0u; r < MV_ROWS; r++) {
                mv_partials[tid][r] += mv_partials[tid + s][r];
            }
        }
        workgroupBarrier();
    }
    if (tid < MV_ROWS) {
        store(0u, row0 + tid, mv_partials[0][tid]);
    }
}

// The matrix-vector entry point (matvec.wgsl) reduced with subgroupAdd (wgpu feature
// SUBGROUP): each subgroup sums its invocations' partials, then the first MV_ROWS
// invocations add the subgroups' sums from workgroup memory. The subgroup size is the
// adapter's (8 on lavapipe on AVX2 hosts, docs/lavapipe.md), never assumed: the number of
// subgroups comes from `num_subgroups`. wgpu allows sizes from 4 to 128; 64 is a multiple
// of each size up to 64, and a larger subgroup simply holds the whole workgroup.
var<workgroup> mv_sums: array<array<f32, MV_ROWS>, MV_LANES>;

@compute @workgroup_size(64, 1, 1)
fn matvec(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) tid: u32,
    @builtin(subgroup_id) sg: u32,
    @builtin(num_subgroups) n_sg: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let row0 = mv_row0(wg, nwg);
    let acc = mv_partial(row0, tid);
    for (var r = 0u; r < MV_ROWS; r++) {
        let s = subgroupAdd(acc[r]);
        if (lane == 0u) {
            mv_sums[sg][r] = s;
        }
    }
    workgroupBarrier();
    if (tid < MV_ROWS) {
        var total = 0.0;
        for (var i = 0u; i < n_sg; i++) {
            total += mv_sums[i][tid];
        }
        store(0u, row0 + tid, total);
    }
}

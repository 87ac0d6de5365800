// Workgroup reductions for kernels that run 64 invocations per row/item. Composed in front
// of norm.wgsl, l2norm.wgsl, attention.wgsl and triplet.wgsl. Every invocation of the
// workgroup must call them (they contain barriers); each returns the reduced value to all
// invocations.
var<workgroup> red: array<f32, 64>;

fn reduce_sum(tid: u32, v: f32) -> f32 {
    red[tid] = v;
    workgroupBarrier();
    for (var s = 32u; s > 0u; s >>= 1u) {
        if (tid < s) {
            red[tid] += red[tid + s];
        }
        workgroupBarrier();
    }
    let total = red[0];
    workgroupBarrier();
    return total;
}

fn reduce_max(tid: u32, v: f32) -> f32 {
    red[tid] = v;
    workgroupBarrier();
    for (var s = 32u; s > 0u; s >>= 1u) {
        if (tid < s) {
            red[tid] = max(red[tid], red[tid + s]);
        }
        workgroupBarrier();
    }
    let total = red[0];
    workgroupBarrier();
    return total;
}

// Two sums at once, one scalar reduction per component (the same additions in the same
// order as a vec2 tree).
fn reduce_sum2(tid: u32, v: vec2<f32>) -> vec2<f32> {
    let x = reduce_sum(tid, v.x);
    return vec2<f32>(x, reduce_sum(tid, v.y));
}

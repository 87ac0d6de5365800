// Triplet margin loss (PyTorch nn.TripletMarginLoss(margin, p=2)) and its gradient.
// e: dense [3 * triplets, width]: anchors, then positives, then negatives.
// d(x, y) = ||x - y + distance_eps||_2 (torch.pairwise_distance adds eps to the difference);
// loss[i] = max(d(a_i, p_i) - d(a_i, n_i) + margin, 0);
// grad (same layout as e) = d mean_i(loss[i]) / d e (grad_scale = 1 / triplets).
// Where the hinge is <= 0 the gradient is 0 (as torch's clamp_min,
// which passes no gradient below its bound); a zero distance has a zero gradient.
// One workgroup of 64 invocations per triplet (reductions from reduce.wgsl, composed in
// front).
struct Params {
    triplets: u32,
    width: u32,
    margin: f32,
    distance_eps: f32,
    grad_scale: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> e: array<f32>;
@group(0) @binding(2) var<storage, read_write> loss: array<f32>;
@group(0) @binding(3) var<storage, read_write> grad: array<f32>;

fn inv_or_zero(d: f32) -> f32 {
    if (d > 0.0) {
        return 1.0 / d;
    }
    return 0.0;
}

@compute @workgroup_size(64, 1, 1)
fn triplet_margin(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let i = wg.x + wg.y * nwg.x;
    if (i >= p.triplets) {
        return;
    }
    let anchor = i * p.width;
    let positive = (p.triplets + i) * p.width;
    let negative = (2u * p.triplets + i) * p.width;
    var sq = vec2<f32>(0.0);
    for (var c = tid; c < p.width; c += 64u) {
        let dp = e[anchor + c] - e[positive + c] + p.distance_eps;
        let dn = e[anchor + c] - e[negative + c] + p.distance_eps;
        sq += vec2<f32>(dp * dp, dn * dn);
    }
    let dist = sqrt(reduce_sum2(tid, sq));
    let hinge = dist.x - dist.y + p.margin;
    if (tid == 0u) {
        loss[i] = max(hinge, 0.0);
    }
    var sp = 0.0;
    var sn = 0.0;
    if (hinge > 0.0) {
        sp = p.grad_scale * inv_or_zero(dist.x);
        sn = p.grad_scale * inv_or_zero(dist.y);
    }
    for (var c = tid; c < p.width; c += 64u) {
        let gp = (e[anchor + c] - e[positive + c] + p.distance_eps) * sp;
        let gn = (e[anchor + c] - e[negative + c] + p.distance_eps) * sn;
        grad[anchor + c] = gp - gn;
        grad[positive + c] = -gp;
        grad[negative + c] = gn;
    }
}

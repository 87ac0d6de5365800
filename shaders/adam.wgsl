// One Adam step in place (torch.optim.Adam, single-tensor path, no weight decay, no
// amsgrad), for step t >= 1 with m and v starting at zero:
//   m = lerp(m, g, 1 - beta1)            (torch: exp_avg.lerp_(grad, 1 - beta1))
//   v = beta2 v + (1 - beta2) g^2        (exp_avg_sq.mul_(beta2).addcmul_(grad, grad, 1 - beta2))
//   param -= step_size * m / (sqrt(v) / bias2_sqrt + eps)
// with step_size = lr / (1 - beta1^t), bias2_sqrt = sqrt(1 - beta2^t), one_minus_beta1 and
// one_minus_beta2 computed on the host in double precision, as PyTorch does.
struct Params {
    n: u32,
    step_size: f32,
    bias2_sqrt: f32,
    one_minus_beta1: f32,
    beta2: f32,
    one_minus_beta2: f32,
    eps: f32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> g: array<f32>;
@group(0) @binding(2) var<storage, read_write> param: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn adam_step(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    if (i >= p.n) {
        return;
    }
    let grad = g[i];
    let m1 = m[i] + p.one_minus_beta1 * (grad - m[i]);
    let v1 = p.beta2 * v[i] + p.one_minus_beta2 * grad * grad;
    m[i] = m1;
    v[i] = v1;
    param[i] -= p.step_size * (m1 / (sqrt(v1) / p.bias2_sqrt + p.eps));
}

// Gradients of element-wise activations. Composed after elementwise.wgsl: same parameter
// block and bindings (a, b, out), and its erf.

// Derivative of erf GELU (PyTorch nn.GELU() backward):
// out = b * (Phi(a) + a * phi(a)), with a the activation's input and b the gradient of its
// output; Phi(x) = 0.5 (1 + erf(x / sqrt 2)), phi(x) = exp(-x^2 / 2) / sqrt(2 pi).
@compute @workgroup_size(256, 1, 1)
fn gelu_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        let x = a[p.a_offset + i];
        let cdf = 0.5 * (1.0 + erf(x * 0.70710678118654752));
        let pdf = exp(-0.5 * x * x) * 0.39894228040143268;
        out[p.out_offset + i] = b[p.b_offset + i] * (cdf + x * pdf);
    }
}

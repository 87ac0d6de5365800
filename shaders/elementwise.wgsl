// Element-wise kernels over `n` values. out[i] = f(a[i], b[i]) with element offsets, so
// that views into larger buffers (e.g. the two halves of a fused projection) need no copy.
// Dispatch: 256 values per workgroup, linearised over a 2D grid (wg.x + wg.y * nwg.x).
struct Params {
    n: u32,
    a_offset: u32,
    b_offset: u32,
    out_offset: u32,
    scalar: f32,
    // Row width for the broadcast kernels and silu_mul.
    width: u32,
    // Row strides of a / b and of out for silu_mul.
    in_stride: u32,
    out_stride: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

fn index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// erf with |error| < 1.5e-7 (Abramowitz & Stegun 7.1.26); WGSL has no erf builtin.
fn erf(v: f32) -> f32 {
    let s = sign(v);
    let z = abs(v);
    let t = 1.0 / (1.0 + 0.3275911 * z);
    let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    return s * (1.0 - poly * exp(-z * z));
}

// GELU, erf form (PyTorch nn.GELU() / HF "gelu"): x * 0.5 * (1 + erf(x / sqrt(2))).
fn gelu_erf(v: f32) -> f32 {
    return 0.5 * v * (1.0 + erf(v * 0.70710678118654752));
}

@compute @workgroup_size(256, 1, 1)
fn gelu(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        out[p.out_offset + i] = gelu_erf(a[p.a_offset + i]);
    }
}

// quick_gelu (HF CLIP): x * sigmoid(1.702 x).
@compute @workgroup_size(256, 1, 1)
fn quick_gelu(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        let v = a[p.a_offset + i];
        out[p.out_offset + i] = v / (1.0 + exp(-1.702 * v));
    }
}

// SwiGLU: silu(a) * b, with a = gate projection and b = up projection (LLaMA MLP), over
// rows of `width` values: value i is column i % width of row i / width, rows `in_stride`
// apart in a and b (the two halves of one stacked projection) and `out_stride` in out.
@compute @workgroup_size(256, 1, 1)
fn silu_mul(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        let r = i / p.width;
        let c = i % p.width;
        let g = a[p.a_offset + r * p.in_stride + c];
        out[p.out_offset + r * p.out_stride + c] = g / (1.0 + exp(-g)) * b[p.b_offset + r * p.in_stride + c];
    }
}

// out = a + b
@compute @workgroup_size(256, 1, 1)
fn add(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        out[p.out_offset + i] = a[p.a_offset + i] + b[p.b_offset + i];
    }
}

// out = a * scalar
@compute @workgroup_size(256, 1, 1)
fn scale(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        out[p.out_offset + i] = a[p.a_offset + i] * p.scalar;
    }
}

// Residual in place: out += a
@compute @workgroup_size(256, 1, 1)
fn add_inplace(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        out[p.out_offset + i] += a[p.a_offset + i];
    }
}

// Broadcast add in place: out[i] += a[i % width], e.g. a [tokens, D] position embedding
// added to every frame of a [frames, tokens, D] block.
@compute @workgroup_size(256, 1, 1)
fn add_rows_inplace(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i < p.n) {
        out[p.out_offset + i] += a[p.a_offset + i % p.width];
    }
}

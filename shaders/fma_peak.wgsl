// Arithmetic peak: each invocation runs 8 independent chains of vec4 multiply-adds,
// a <- a * mul + add, `iterations` times, and writes the sum of its 32 lanes, so no chain
// can be folded away and the chains keep the ALUs busy without waiting on one another.
// out: [invocations]; chain j of invocation i starts at (i % 1024) / 1024 + j / 8 + lane / 32.
struct Params {
    invocations: u32,
    iterations: u32,
    mul: f32,
    add: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(256, 1, 1)
fn fma_peak(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    if (i >= p.invocations) {
        return;
    }
    let base = f32(i % 1024u) / 1024.0 + vec4<f32>(0.0, 1.0, 2.0, 3.0) / 32.0;
    var a0 = base;
    var a1 = base + 0.125;
    var a2 = base + 0.25;
    var a3 = base + 0.375;
    var a4 = base + 0.5;
    var a5 = base + 0.625;
    var a6 = base + 0.75;
    var a7 = base + 0.875;
    let m = vec4<f32>(p.mul);
    let c = vec4<f32>(p.add);
    for (var t = 0u; t < p.iterations; t++) {
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a2 = fma(a2, m, c);
        a3 = fma(a3, m, c);
        a4 = fma(a4, m, c);
        a5 = fma(a5, m, c);
        a6 = fma(a6, m, c);
        a7 = fma(a7, m, c);
    }
    let s = (a0 + a1) + (a2 + a3) + ((a4 + a5) + (a6 + a7));
    out[i] = (s.x + s.y) + (s.z + s.w);
}

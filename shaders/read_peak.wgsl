// Weight-read peak: the fastest a kernel reads weight words through the word source composed
// in front (words_buffer.wgsl or words_texture.wgsl), with next to no arithmetic. The words
// are read 4 at a time (texel t is words 4t .. 4t + 3); invocation i reads texels i,
// i + invocations, i + 2 invocations, ... (consecutive invocations read consecutive
// texels, as the matrix-vector kernels' lanes do) into four independent sums and writes
// their wrapping u32 total, so no read can be dropped. out: [invocations].
struct Params {
    texels: u32,
    invocations: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

@compute @workgroup_size(256, 1, 1)
fn read_peak(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    if (i >= p.invocations) {
        return;
    }
    let n = p.invocations;
    var a0 = vec4<u32>(0u);
    var a1 = vec4<u32>(0u);
    var a2 = vec4<u32>(0u);
    var a3 = vec4<u32>(0u);
    var t = i;
    // Four texels per pass while all four exist (t + 3 n < texels, without overflow).
    for (; t < p.texels && p.texels - t > 3u * n; t += 4u * n) {
        a0 += w_words4(4u * t);
        a1 += w_words4(4u * (t + n));
        a2 += w_words4(4u * (t + 2u * n));
        a3 += w_words4(4u * (t + 3u * n));
    }
    for (; t < p.texels; t += n) {
        a0 += w_words4(4u * t);
    }
    let s = (a0 + a1) + (a2 + a3);
    out[i] = (s.x + s.y) + (s.z + s.w);
}

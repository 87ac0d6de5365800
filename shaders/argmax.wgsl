// Greedy sampling: index of the largest logit of one row (first index on ties, as
// torch.argmax), written to out[slot] so that only a token id comes back to the host.
struct Params {
    width: u32,
    x_offset: u32,
    slot: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

var<workgroup> best_v: array<f32, 256>;
var<workgroup> best_i: array<u32, 256>;

@compute @workgroup_size(256, 1, 1)
fn argmax(@builtin(local_invocation_index) tid: u32) {
    var v = -3.4e38;
    var i = 0xffffffffu;
    for (var c = tid; c < p.width; c += 256u) {
        let xv = x[p.x_offset + c];
        if (xv > v) {
            v = xv;
            i = c;
        }
    }
    best_v[tid] = v;
    best_i[tid] = i;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if (tid < s) {
            let ov = best_v[tid + s];
            let oi = best_i[tid + s];
            if (ov > best_v[tid] || (ov == best_v[tid] && oi < best_i[tid])) {
                best_v[tid] = ov;
                best_i[tid] = oi;
            }
        }
        workgroupBarrier();
    }
    if (tid == 0u) {
        out[p.slot] = best_i[0];
    }
}

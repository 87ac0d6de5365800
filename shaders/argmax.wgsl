// Greedy sampling: index of the largest logit of one row (first index on ties, as
// torch.argmax), written to out[slot] so that only a token id comes back to the host. A row
// holding any NaN or infinity gives NON_FINITE instead (broken weights or config): no id
// can be that large, so the host tells it from a token with the same read.
struct Params {
    width: u32,
    x_offset: u32,
    slot: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

const NON_FINITE: u32 = 0xffffffffu;
// f32 exponent bits: all ones for NaN and both infinities. Tested on the bits, since
// float comparisons may assume finite values.
const EXPONENT: u32 = 0x7f800000u;

var<workgroup> best_v: array<f32, 256>;
var<workgroup> best_i: array<u32, 256>;
// Set by any invocation that met a NaN or infinity (workgroup memory starts zeroed).
var<workgroup> non_finite: atomic<u32>;

@compute @workgroup_size(256, 1, 1)
fn argmax(@builtin(local_invocation_index) tid: u32) {
    var v = -3.4e38;
    var i = 0xffffffffu;
    var bad = false;
    for (var c = tid; c < p.width; c += 256u) {
        let xv = x[p.x_offset + c];
        if ((bitcast<u32>(xv) & EXPONENT) == EXPONENT) {
            bad = true;
        } else if (xv > v) {
            v = xv;
            i = c;
        }
    }
    if (bad) {
        atomicOr(&non_finite, 1u);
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
        out[p.slot] = select(best_i[0], NON_FINITE, atomicLoad(&non_finite) != 0u);
    }
}

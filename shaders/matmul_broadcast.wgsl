// Y = X W^T + b over the operands of linear_io.wgsl, for CPU adapters (lavapipe): register
// blocks whose X values are shared across the lanes of a subgroup instead of loaded by each
// lane. On lavapipe every storage load is a per-lane loop, but a subgroupShuffle with an
// index that is constant after unrolling is one vector shuffle, so each lane loads one
// value of X per row and step and takes the other seven from its neighbours
// (docs/lavapipe.md). Needs subgroups of at least BC_STEP lanes.
//
// A workgroup of 64 invocations covers BC_ROWS rows of Y (the same rows for every lane) and
// 64 * BC_COLS columns, BC_COLS consecutive ones per invocation. K advances BC_STEP values at
// a time: lane l of each subgroup loads value k + l of every row (lanes past BC_STEP load a
// duplicate), then every lane takes the BC_STEP values from lanes 0 .. BC_STEP - 1. Each
// column's BC_STEP weights of a step are one `w8` (one fetch and, quantised, one scale).
const BC_ROWS: u32 = 16u;
const BC_COLS: u32 = 8u;
const BC_STEP: u32 = 8u;

// Values 4h .. 4h + 3 of the step, from lanes 4h .. 4h + 3.
fn bc_quad(v: f32, h: u32) -> vec4<f32> {
    let l = 4u * h;
    return vec4<f32>(subgroupShuffle(v, l), subgroupShuffle(v, l + 1u), subgroupShuffle(v, l + 2u), subgroupShuffle(v, l + 3u));
}

@compute @workgroup_size(64, 1, 1)
fn mm_broadcast(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_index) tid: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let col0 = (wg.x * 64u + tid) * BC_COLS;
    let row0 = wg.y * BC_ROWS;
    // Rows and columns past the edge read a clamped (valid) one and are not stored; no lane
    // returns early, since every lane of a subgroup takes part in the shuffles.
    var c: array<u32, BC_COLS>;
    for (var j = 0u; j < BC_COLS; j++) {
        c[j] = min(col0 + j, p.n - 1u);
    }
    var r: array<u32, BC_ROWS>;
    for (var i = 0u; i < BC_ROWS; i++) {
        r[i] = min(row0 + i, p.m - 1u);
    }
    let own = lane % BC_STEP;
    var acc: array<array<f32, BC_COLS>, BC_ROWS>;
    let k_steps = p.k - p.k % BC_STEP;
    for (var k = 0u; k < k_steps; k += BC_STEP) {
        var xv: array<f32, BC_ROWS>;
        for (var i = 0u; i < BC_ROWS; i++) {
            xv[i] = x1(r[i], k + own);
        }
        var b: array<array<vec4<f32>, 2>, BC_COLS>;
        for (var j = 0u; j < BC_COLS; j++) {
            b[j] = w8(c[j], p.w_stride, k);
        }
        for (var h = 0u; h < BC_STEP / 4u; h++) {
            for (var i = 0u; i < BC_ROWS; i++) {
                let a = bc_quad(xv[i], h);
                for (var j = 0u; j < BC_COLS; j++) {
                    acc[i][j] += dot(a, b[j][h]);
                }
            }
        }
    }
    for (var k = k_steps; k < p.k; k++) {
        for (var i = 0u; i < BC_ROWS; i++) {
            let a = x1(r[i], k);
            for (var j = 0u; j < BC_COLS; j++) {
                acc[i][j] += a * w1(c[j], p.w_stride, k);
            }
        }
    }
    for (var i = 0u; i < BC_ROWS; i++) {
        for (var j = 0u; j < BC_COLS; j++) {
            store(row0 + i, col0 + j, acc[i][j]);
        }
    }
}

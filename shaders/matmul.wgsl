// Matrix products Y = X W^T + b over the operands of linear_io.wgsl (composed in front).

// ---- Register-blocked variant: no workgroup memory, no barriers (fastest on lavapipe).
// 8x8 invocations, each computing a 4x4 block of Y: a workgroup covers 32 rows x 32 cols.
@compute @workgroup_size(8, 8, 1)
fn mm_register(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row0 = (wg.y * 8u + lid.y) * 4u;
    let col0 = (wg.x * 8u + lid.x) * 4u;
    if (row0 >= p.m || col0 >= p.n) {
        return;
    }
    // Rows/cols past the edge load a clamped (valid) row and are not stored.
    var r: array<u32, 4>;
    var c: array<u32, 4>;
    for (var i = 0u; i < 4u; i++) {
        r[i] = min(row0 + i, p.m - 1u);
        c[i] = min(col0 + i, p.n - 1u);
    }
    var acc: array<vec4<f32>, 4>;
    let k4 = p.k & ~3u;
    for (var k = 0u; k < k4; k += 4u) {
        let b0 = w4(c[0], p.w_stride, k);
        let b1 = w4(c[1], p.w_stride, k);
        let b2 = w4(c[2], p.w_stride, k);
        let b3 = w4(c[3], p.w_stride, k);
        for (var i = 0u; i < 4u; i++) {
            let a = x4(r[i], k);
            acc[i] += vec4<f32>(dot(a, b0), dot(a, b1), dot(a, b2), dot(a, b3));
        }
    }
    for (var k = k4; k < p.k; k++) {
        let b = vec4<f32>(w1(c[0], p.w_stride, k), w1(c[1], p.w_stride, k), w1(c[2], p.w_stride, k), w1(c[3], p.w_stride, k));
        for (var i = 0u; i < 4u; i++) {
            acc[i] += x1(r[i], k) * b;
        }
    }
    for (var i = 0u; i < 4u; i++) {
        for (var j = 0u; j < 4u; j++) {
            store(row0 + i, col0 + j, acc[i][j]);
        }
    }
}

// ---- Shared-memory tiled variant (fastest on real GPUs): a 64x64 tile of Y per workgroup
// of 16x16 invocations, each computing 4x4, K staged through workgroup memory 16 at a time.
const TILE: u32 = 64u;
const TK: u32 = 16u;
var<workgroup> xs: array<array<f32, 16>, 64>;
var<workgroup> ws: array<array<f32, 16>, 64>;

@compute @workgroup_size(16, 16, 1)
fn mm_tiled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let tid = lid.y * 16u + lid.x;
    let row_base = wg.y * TILE;
    let col_base = wg.x * TILE;
    var acc: array<vec4<f32>, 4>;
    for (var k0 = 0u; k0 < p.k; k0 += TK) {
        // 256 invocations stage 64x16 values of X and of W, four each.
        for (var e = 0u; e < 4u; e++) {
            let idx = tid * 4u + e;
            let rr = idx / TK;
            let kk = idx % TK;
            let k = k0 + kk;
            let xr = row_base + rr;
            let wr = col_base + rr;
            var xv = 0.0;
            var wv = 0.0;
            if (xr < p.m && k < p.k) {
                xv = x1(xr, k);
            }
            if (wr < p.n && k < p.k) {
                wv = w1(wr, p.w_stride, k);
            }
            xs[rr][kk] = xv;
            ws[rr][kk] = wv;
        }
        workgroupBarrier();
        for (var kk = 0u; kk < TK; kk++) {
            let b = vec4<f32>(ws[lid.x * 4u][kk], ws[lid.x * 4u + 1u][kk], ws[lid.x * 4u + 2u][kk], ws[lid.x * 4u + 3u][kk]);
            for (var i = 0u; i < 4u; i++) {
                acc[i] += xs[lid.y * 4u + i][kk] * b;
            }
        }
        workgroupBarrier();
    }
    for (var i = 0u; i < 4u; i++) {
        for (var j = 0u; j < 4u; j++) {
            store(row_base + lid.y * 4u + i, col_base + lid.x * 4u + j, acc[i][j]);
        }
    }
}

// ---- Matrix-vector paths for one-row decode (M = 1); `wg.x + wg.y * nwg.x` covers N.
// Register variant: one invocation per output value, a plain loop over K.
@compute @workgroup_size(64, 1, 1)
fn mv_register(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let col = gid.x + gid.y * nwg.x * 64u;
    if (col >= p.n) {
        return;
    }
    var acc = vec4<f32>(0.0);
    let k4 = p.k & ~3u;
    for (var k = 0u; k < k4; k += 4u) {
        acc += x4(0u, k) * w4(col, p.w_stride, k);
    }
    var tail = 0.0;
    for (var k = k4; k < p.k; k++) {
        tail += x1(0u, k) * w1(col, p.w_stride, k);
    }
    store(0u, col, acc.x + acc.y + acc.z + acc.w + tail);
}

// Tiled variant: a workgroup of 64 reduces 4 output values; invocations stride over K.
var<workgroup> partial: array<vec4<f32>, 64>;

@compute @workgroup_size(64, 1, 1)
fn mv_tiled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let col0 = (wg.x + wg.y * nwg.x) * 4u;
    var c: array<u32, 4>;
    for (var j = 0u; j < 4u; j++) {
        c[j] = min(col0 + j, p.n - 1u);
    }
    var acc = vec4<f32>(0.0);
    let k4 = p.k & ~3u;
    for (var k = tid * 4u; k < k4; k += 256u) {
        let a = x4(0u, k);
        acc += vec4<f32>(dot(a, w4(c[0], p.w_stride, k)), dot(a, w4(c[1], p.w_stride, k)), dot(a, w4(c[2], p.w_stride, k)), dot(a, w4(c[3], p.w_stride, k)));
    }
    for (var k = k4 + tid; k < p.k; k += 64u) {
        acc += x1(0u, k) * vec4<f32>(w1(c[0], p.w_stride, k), w1(c[1], p.w_stride, k), w1(c[2], p.w_stride, k), w1(c[3], p.w_stride, k));
    }
    partial[tid] = acc;
    workgroupBarrier();
    for (var s = 32u; s > 0u; s >>= 1u) {
        if (tid < s) {
            partial[tid] += partial[tid + s];
        }
        workgroupBarrier();
    }
    if (tid < 4u && col0 < p.n) {
        store(0u, col0 + tid, partial[0][tid]);
    }
}

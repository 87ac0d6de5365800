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
        // 256 invocations stage 64x16 values of X and of W, four consecutive values of one
        // row each (one w4 and one x4 where the four lie inside K; zeros past the edges).
        let rr = tid / 4u;
        let kq = (tid % 4u) * 4u;
        let k = k0 + kq;
        let xr = row_base + rr;
        let wr = col_base + rr;
        var xv = vec4<f32>(0.0);
        var wv = vec4<f32>(0.0);
        if (k + 4u <= p.k) {
            if (xr < p.m) {
                xv = x4(xr, k);
            }
            if (wr < p.n) {
                wv = w4(wr, p.w_stride, k);
            }
        } else {
            for (var e = 0u; e < 4u; e++) {
                if (k + e < p.k) {
                    if (xr < p.m) {
                        xv[e] = x1(xr, k + e);
                    }
                    if (wr < p.n) {
                        wv[e] = w1(wr, p.w_stride, k + e);
                    }
                }
            }
        }
        for (var e = 0u; e < 4u; e++) {
            xs[rr][kq + e] = xv[e];
            ws[rr][kq + e] = wv[e];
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

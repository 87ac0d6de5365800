// Patch extraction for a Conv2d whose stride equals its kernel (CLIP patch embedding).
// pixels [frames, channels, height, width] -> patches [frames * gh * gw, channels * P * P],
// each row flattened in (c, py, px) order, i.e. the flattening of PyTorch's conv weight
// [D, C, P, P]; a matmul with that weight then equals the convolution (bias=False in CLIP).
struct Params {
    frames: u32,
    channels: u32,
    height: u32,
    width: u32,
    patch_size: u32,
    grid_h: u32,
    grid_w: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> pixels: array<f32>;
@group(0) @binding(2) var<storage, read_write> patches: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn im2col(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * 64u;
    let row_len = p.channels * p.patch_size * p.patch_size;
    let n_patches = p.grid_h * p.grid_w;
    if (id >= p.frames * n_patches * row_len) {
        return;
    }
    let col = id % row_len;
    let row = id / row_len;
    let f = row / n_patches;
    let patch_index = row % n_patches;
    let gy = patch_index / p.grid_w;
    let gx = patch_index % p.grid_w;
    let c = col / (p.patch_size * p.patch_size);
    let py = (col / p.patch_size) % p.patch_size;
    let px = col % p.patch_size;
    let yy = gy * p.patch_size + py;
    let xx = gx * p.patch_size + px;
    patches[id] = pixels[((f * p.channels + c) * p.height + yy) * p.width + xx];
}

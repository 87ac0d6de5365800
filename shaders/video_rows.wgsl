// A video's LLM input rows from the tower's selected hidden state, under a video-token
// budget (src/models/video_features.rs): per video, the kept frames in the order of
// `frame_ids`; per frame, its CLS row (when kept) then the averages of the pool x pool
// windows of the patch grid, row-major (avg_pool2d with kernel = stride = pool).
// hidden [videos * frames_per_video, 1 + grid^2, width] -> rows [videos * kept * rows_per_frame, width].
// Each window is summed in f32 row by row, left to right, then scaled by `scale`
// (1 / pool^2, computed on the host), so the result is bit-identical to that loop on the CPU.
struct Params {
    total: u32,
    width: u32,
    rows_per_frame: u32,
    kept: u32,
    frames_per_video: u32,
    grid: u32,
    pool: u32,
    keep_cls: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> hidden: array<f32>;
@group(0) @binding(2) var<storage, read> frame_ids: array<u32>;
@group(0) @binding(3) var<storage, read_write> rows: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn video_rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = gid.x + gid.y * nwg.x * 64u;
    if (id >= p.total) {
        return;
    }
    let c = id % p.width;
    let row = id / p.width;
    let r = row % p.rows_per_frame;
    let k = (row / p.rows_per_frame) % p.kept;
    let video = row / (p.rows_per_frame * p.kept);
    let tokens = 1u + p.grid * p.grid;
    // Column c of the frame's CLS token; patch (y, x) is token 1 + y * grid + x.
    let frame = video * p.frames_per_video + frame_ids[k];
    let base = frame * tokens * p.width + c;
    if (p.keep_cls == 1u && r == 0u) {
        rows[id] = hidden[base];
        return;
    }
    let window = r - p.keep_cls;
    let side = p.grid / p.pool;
    let y0 = (window / side) * p.pool;
    let x0 = (window % side) * p.pool;
    var acc: f32 = 0.0;
    for (var y = y0; y < y0 + p.pool; y += 1u) {
        for (var x = x0; x < x0 + p.pool; x += 1u) {
            acc += hidden[base + (1u + y * p.grid + x) * p.width];
        }
    }
    rows[id] = acc * p.scale;
}

//! The video-rows kernel (frame selection, CLS policy, pool x pool averaging of the patch
//! grid) against the CPU loop it replaces, bit for bit, over awkward shapes and every
//! policy.

use ragdrive::gpu::Recorder;
use ragdrive::kernels::video_rows::{video_rows, VideoRowsLayout};

use crate::common::*;

/// hidden [videos * frames, 1 + grid^2, width] -> [videos * kept * rows_per_frame, width]:
/// per video, the kept frames in order; per frame, CLS (if kept) then each window's sum
/// (row by row, left to right, in f32) times 1 / pool^2.
fn cpu_video_rows(l: &VideoRowsLayout, hidden: &[f32]) -> Vec<f32> {
    let (g, p, d) = (l.grid, l.pool, l.width);
    let frame_len = (1 + g * g) * d;
    let scale = 1.0 / (p * p) as f32;
    let mut out = Vec::new();
    for video in hidden.chunks_exact(l.frames_per_video * frame_len).take(l.videos) {
        for &f in l.frame_ids {
            let frame = &video[f * frame_len..(f + 1) * frame_len];
            if l.keep_cls {
                out.extend_from_slice(&frame[..d]);
            }
            let patch = |y: usize, x: usize| &frame[(1 + y * g + x) * d..(2 + y * g + x) * d];
            for wy in 0..g / p {
                for wx in 0..g / p {
                    let mut acc = vec![0.0f32; d];
                    for y in wy * p..(wy + 1) * p {
                        for x in wx * p..(wx + 1) * p {
                            for (a, v) in acc.iter_mut().zip(patch(y, x)) {
                                *a += v;
                            }
                        }
                    }
                    out.extend(acc.iter().map(|a| a * scale));
                }
            }
        }
    }
    out
}

fn gpu_video_rows(l: &VideoRowsLayout, hidden: &[f32]) -> Vec<f32> {
    let ctx = ctx();
    let input = ctx.upload(hidden).unwrap();
    let n = l.rows() * l.width;
    let out = ctx.zeros(n).unwrap();
    let mut rec = Recorder::new(ctx);
    video_rows(&mut rec, l, &input, &out).unwrap();
    rec.submit().unwrap();
    ctx.read(&out, 0, n).unwrap()
}

/// (videos, frames per video, frame ids, grid, pool, width)
type Case = (usize, usize, &'static [usize], usize, usize, usize);

#[test]
fn video_rows_match_the_cpu_loop_bit_for_bit() {
    let mut rng = Rng::new(71);
    let cases: [Case; 9] = [
        (1, 1, &[0], 1, 1, 1),
        (1, 8, &[0, 1, 2, 3, 4, 5, 6, 7], 2, 2, 32),
        (2, 8, &[0, 2, 4, 7], 4, 2, 3),
        (3, 5, &[4, 0, 4], 6, 3, 67),
        (2, 4, &[3], 6, 2, 65),
        (1, 2, &[1, 0], 5, 5, 7),
        (2, 3, &[0, 1, 2], 9, 1, 2),
        (1, 8, &[0, 7], 16, 4, 130),
        // The 7B geometry with two videos: more than 65535 workgroups (a 2-D grid).
        (2, 8, &[0, 1, 2, 3, 4, 5, 6, 7], 16, 1, 1024),
    ];
    for (videos, frames_per_video, frame_ids, grid, pool, width) in cases {
        let hidden = rng.vec(videos * frames_per_video * (1 + grid * grid) * width, 4.0);
        for keep_cls in [true, false] {
            let layout = VideoRowsLayout { videos, frames_per_video, frame_ids, grid, pool, keep_cls, width };
            let want = cpu_video_rows(&layout, &hidden);
            assert_eq!(want.len(), layout.rows() * width);
            let got = gpu_video_rows(&layout, &hidden);
            let what = format!("{videos} videos x {frame_ids:?} of {frames_per_video}, grid {grid}, pool {pool}, width {width}, cls {keep_cls}");
            if let Some(i) = (0..want.len()).find(|&i| got[i].to_bits() != want[i].to_bits()) {
                panic!("{what}: value {i} is {} on the GPU, {} on the CPU", got[i], want[i]);
            }
        }
    }
}

#[test]
fn video_rows_refuse_bad_layouts() {
    let ctx = ctx();
    let hidden = ctx.upload(&vec![0.0f32; 2 * 17 * 4]).unwrap();
    let (out, small) = (ctx.zeros(2 * 17 * 4).unwrap(), ctx.zeros(16).unwrap());
    let ok = VideoRowsLayout {
        videos: 1,
        frames_per_video: 2,
        frame_ids: &[0, 1],
        grid: 4,
        pool: 2,
        keep_cls: true,
        width: 4,
    };
    let mut rec = Recorder::new(ctx);
    video_rows(&mut rec, &ok, &hidden, &out).expect("a fitting layout");
    for (bad, out, needle) in [
        (VideoRowsLayout { pool: 3, ..ok }, &out, "windows"),
        (VideoRowsLayout { pool: 0, ..ok }, &out, "windows"),
        (VideoRowsLayout { frame_ids: &[2], ..ok }, &out, "frame 2"),
        (VideoRowsLayout { frame_ids: &[], ..ok }, &out, "empty"),
        (VideoRowsLayout { videos: 2, ..ok }, &out, "hidden state"),
        (ok, &small, "output"),
    ] {
        let err = video_rows(&mut rec, &bad, &hidden, out).expect_err(needle).to_string();
        assert!(err.contains(needle), "{needle}: {err}");
    }
    rec.submit().unwrap();
}

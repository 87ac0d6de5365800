//! Frame preprocessing against LanguageBind's video transform (pytorchvideo
//! `ShortSideScale` + torchvision `CenterCropVideo`), fixture written by
//! `tools/data/gen_preprocess_fixture.py`.

use ragdrive_data::frames::{load_clip, PreprocessConfig, PreprocessedClip};
use ragdrive_data::manifest::ClipSource;
use safetensors::SafeTensors;
use std::path::PathBuf;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/preprocess");
const CLIPS: [&str; 3] = ["road_640x360", "highway_1280x720", "portrait_300x500"];

fn tensor(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<f32>) {
    let view = st.tensor(name).unwrap_or_else(|e| panic!("fixture tensor {name}: {e}"));
    assert_eq!(view.dtype(), safetensors::Dtype::F32, "{name}");
    let data = view.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
    (view.shape().to_vec(), data)
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// `[T, 3, S, S]` values at rows/cols 3, 10, 17, ... (the fixture's `[:, :, 3::7, 3::7]`).
fn strided_subset(values: &[f32], t: usize, s: usize) -> Vec<f32> {
    let mut out = Vec::new();
    for plane in 0..t * 3 {
        for y in (3..s).step_by(7) {
            for x in (3..s).step_by(7) {
                out.push(values[plane * s * s + y * s + x]);
            }
        }
    }
    out
}

fn plane_means(values: &[f32], t: usize, s: usize) -> Vec<f32> {
    values
        .chunks_exact(s * s)
        .take(t * 3)
        .map(|p| p.iter().map(|v| *v as f64).sum::<f64>() as f32 / (s * s) as f32)
        .collect()
}

/// Preprocesses `clip` and returns (float path, u8-storage path) normalised values.
fn both_paths(clip: &str, config: &PreprocessConfig) -> (Vec<f32>, Vec<f32>) {
    let source = ClipSource::FrameDir(PathBuf::from(FIXTURE).join(clip));
    let pre = load_clip(&source, config).unwrap_or_else(|e| panic!("{clip}: {e:#}"));
    let stored = PreprocessedClip::from_u8(pre.frames_u8().to_vec(), config).unwrap();
    (pre.normalised(), stored.normalised())
}

#[test]
fn matches_reference_pipeline_on_rendered_frames() {
    let bytes = std::fs::read(PathBuf::from(FIXTURE).join("reference.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let default = PreprocessConfig::default();
    let small = PreprocessConfig { num_frames: 4, size: 64, mean: [0.5; 3], std: [0.25; 3] };
    for clip in CLIPS {
        let (float_path, u8_path) = both_paths(clip, &default);
        let (shape, expected) = tensor(&st, &format!("{clip}.default.subset"));
        assert_eq!(shape, [8, 3, 32, 32]);
        let float_err = max_abs_diff(&strided_subset(&float_path, 8, 224), &expected);
        let u8_err = max_abs_diff(&strided_subset(&u8_path, 8, 224), &expected);
        let (_, expected_means) = tensor(&st, &format!("{clip}.default.mean"));
        let mean_err = max_abs_diff(&plane_means(&float_path, 8, 224), &expected_means);
        eprintln!(
            "{clip} default: float max err {float_err:.2e}, u8 max err {u8_err:.2e}, plane-mean err {mean_err:.2e}"
        );
        assert!(float_err < 1e-5, "{clip}: float path differs by {float_err}");
        assert!(u8_err < 1e-2, "{clip}: u8 path differs by {u8_err}");
        assert!(mean_err < 1e-5, "{clip}: plane means differ by {mean_err}");

        let (float_path, u8_path) = both_paths(clip, &small);
        let (shape, expected) = tensor(&st, &format!("{clip}.small.full"));
        assert_eq!(shape, [4, 3, 64, 64]);
        let float_err = max_abs_diff(&float_path, &expected);
        let u8_err = max_abs_diff(&u8_path, &expected);
        eprintln!("{clip} small: float max err {float_err:.2e}, u8 max err {u8_err:.2e}");
        assert!(float_err < 1e-5, "{clip}: float path differs by {float_err}");
        // 0.5 / 255 / 0.25 = 0.0078 is the rounding bound for std 0.25.
        assert!(u8_err < 1e-2, "{clip}: u8 path differs by {u8_err}");
    }
}

//! The retriever against PyTorch fixtures (`tools/fixtures_retriever/`): embeddings with
//! and without the LayerNorm, one and two Adam steps of triplet training with the loss on
//! the normalised and on the raw output, and the errors for bad retriever directories.

mod common;
use common::{ctx, fixture, scratch};

use std::path::{Path, PathBuf};

use ragdrive::kernels::train::adam::Adam;
use ragdrive::models::retriever::train::network::{LossOn, Objective, TrainableRetriever, TripletBatch};
use ragdrive::models::retriever::{param_specs, Retriever, RetrieverConfig, RetrieverParams};
use ragdrive::weights::{write_f32_tensors, WeightStore};

fn tensor(store: &WeightStore, name: &str) -> Vec<f32> {
    let shape = store.shape(name).unwrap_or_else(|| panic!("fixture tensor `{name}` missing"));
    store.f32(name, &shape).unwrap()
}

/// max |got - want| / max |want|, asserted <= rel; returns the measured ratio.
fn assert_rel(what: &str, got: &[f32], want: &[f32], rel: f64) -> f64 {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0.0f64, |m, &w| m.max(w.abs() as f64)).max(1e-30);
    let worst = got.iter().zip(want).map(|(&g, &w)| (g as f64 - w as f64).abs()).fold(0.0, f64::max);
    assert!(worst <= rel * scale, "{what}: max |diff| {worst:e} > {rel:e} x max|want| {scale:e}");
    worst / scale
}

fn check_embed(dir: &str) {
    let ctx = ctx();
    let retriever = Retriever::load(ctx, &fixture(&format!("retriever/{dir}"))).unwrap();
    let reference =
        WeightStore::open_files(&[fixture(&format!("retriever/{dir}")).join("reference.safetensors")]).unwrap();
    let input = tensor(&reference, "input");
    let want = tensor(&reference, "embedding");
    let n = input.len() / retriever.config.input_dim();
    let got = retriever.embed(ctx, &input, n).unwrap();
    let rel = assert_rel(&format!("{dir} embedding"), &got, &want, 1e-4);
    eprintln!("{dir}: embed max relative error {rel:.2e} over {n} rows");
}

#[test]
fn embed_matches_pytorch_with_layer_norm() {
    check_embed("tiny");
}

#[test]
fn embed_matches_pytorch_without_layer_norm() {
    check_embed("ln-off");
}

/// Tensors of a step fixture whose names start with `prefix`, as parameters.
fn fixture_params(store: &WeightStore, config: &RetrieverConfig, prefix: &str) -> RetrieverParams {
    RetrieverParams::from_fn(config, |spec| store.f32(&format!("{prefix}{}", spec.name), &spec.shape)).unwrap()
}

/// Tolerance rule for a parameter or gradient tensor; the raw variant's last bias has an
/// exactly zero true gradient, which f32 turns into noise that Adam scales to about lr
/// per step (fixture README), so that tensor is checked with absolute tolerances.
/// Returns the largest relative error of the other tensors.
fn compare_params(what: &str, got: &RetrieverParams, want: &RetrieverParams, noise_bias: Option<(&str, f64)>) -> f64 {
    let mut worst_rel = 0.0f64;
    for (spec, (g, w)) in param_specs(&got.config).iter().zip(got.values.iter().zip(&want.values)) {
        match noise_bias {
            Some((name, abs_tol)) if spec.name == name => {
                let worst = g.iter().zip(w).map(|(&a, &b)| (a as f64 - b as f64).abs()).fold(0.0, f64::max);
                assert!(worst <= abs_tol, "{what} {}: max |diff| {worst:e} > {abs_tol:e}", spec.name);
            }
            _ => worst_rel = worst_rel.max(assert_rel(&format!("{what} {}", spec.name), g, w, 1e-4)),
        }
    }
    worst_rel
}

fn check_two_steps(file: &str, loss_on: LossOn) {
    let ctx = ctx();
    let initial = RetrieverParams::load(&fixture("retriever/tiny")).unwrap();
    let config = initial.config.clone();
    let reference = WeightStore::open_files(&[fixture("retriever/tiny").join(file)]).unwrap();
    let batch = TripletBatch::from_parts(
        &tensor(&reference, "anchor"),
        &tensor(&reference, "positive"),
        &tensor(&reference, "negative"),
        config.input_dim(),
    )
    .unwrap();
    let adam = Adam::default();
    let mut net = TrainableRetriever::new(ctx, &initial, Objective { margin: 1.0, loss_on }, adam).unwrap();
    let last_bias = format!("layers.{}.bias", config.dims.len() - 1);
    for (step, (loss_key, grad_prefix, updated_prefix)) in
        [("loss", "grad.", "updated."), ("loss2", "grad2.", "updated2.")].into_iter().enumerate()
    {
        let loss = net.step(&batch).unwrap();
        let want_loss = tensor(&reference, loss_key)[0] as f64;
        let rel = (loss - want_loss).abs() / want_loss.abs();
        assert!(rel <= 1e-4, "{file} step {}: loss {loss} vs {want_loss}", step + 1);
        let grads = net.gradients().unwrap();
        let params = net.params().unwrap();
        // Raw variant: the gradient of the last bias is 0 up to f32 noise of the summed
        // output gradients; each Adam step moves it by up to lr either way.
        let (grad_tol, update_tol) = match loss_on {
            LossOn::Raw => {
                (Some((last_bias.as_str(), 1e-6)), Some((last_bias.as_str(), 2.0 * adam.lr * (step + 1) as f64)))
            }
            LossOn::Normalised => (None, None),
        };
        let grad_rel = compare_params(
            &format!("{file} step {} grad", step + 1),
            &grads,
            &fixture_params(&reference, &config, grad_prefix),
            grad_tol,
        );
        let param_rel = compare_params(
            &format!("{file} step {} updated", step + 1),
            &params,
            &fixture_params(&reference, &config, updated_prefix),
            update_tol,
        );
        eprintln!(
            "{file} step {}: loss {loss:.7} (PyTorch {want_loss:.7}), relative errors: loss {rel:.2e}, gradients {grad_rel:.2e}, updated weights {param_rel:.2e}",
            step + 1
        );
    }
}

#[test]
fn two_adam_steps_match_pytorch_loss_on_normalised_output() {
    check_two_steps("step_reference.safetensors", LossOn::Normalised);
}

#[test]
fn two_adam_steps_match_pytorch_loss_on_raw_output() {
    check_two_steps("step_reference_raw.safetensors", LossOn::Raw);
}

/// A scratch copy of the `tiny` retriever directory to break in a test.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = scratch(&format!("retriever-{name}"));
    for file in ["retriever.json", "retriever.safetensors"] {
        std::fs::copy(fixture("retriever/tiny").join(file), dir.join(file)).unwrap();
    }
    dir
}

/// Rewrites the scratch directory's weights with `edit` applied to (name, shape, values).
fn rewrite_weights(dir: &Path, edit: impl Fn(&mut Vec<(String, Vec<usize>, Vec<f32>)>)) {
    let params = RetrieverParams::load(&fixture("retriever/tiny")).unwrap();
    let mut tensors: Vec<(String, Vec<usize>, Vec<f32>)> =
        param_specs(&params.config).into_iter().zip(params.values).map(|(s, v)| (s.name, s.shape, v)).collect();
    edit(&mut tensors);
    let views: Vec<(&str, Vec<usize>, &[f32])> =
        tensors.iter().map(|(n, s, v)| (n.as_str(), s.clone(), v.as_slice())).collect();
    write_f32_tensors(&dir.join("retriever.safetensors"), &views).unwrap();
}

fn load_error(dir: &Path) -> String {
    let err = Retriever::load(ctx(), dir).err().expect("loading must fail");
    format!("{err:#}")
}

#[test]
fn missing_tensor_is_named() {
    let dir = scratch_dir("missing");
    rewrite_weights(&dir, |t| t.retain(|(n, _, _)| n != "layers.1.bias"));
    let msg = load_error(&dir);
    assert!(msg.contains("`layers.1.bias`") && msg.contains("missing"), "{msg}");
}

#[test]
fn wrong_shape_is_named() {
    let dir = scratch_dir("shape");
    rewrite_weights(&dir, |t| {
        let w = t.iter_mut().find(|(n, _, _)| n == "layers.0.weight").unwrap();
        w.1 = vec![44, 24];
    });
    let msg = load_error(&dir);
    assert!(msg.contains("`layers.0.weight`") && msg.contains("[44, 24]") && msg.contains("[24, 44]"), "{msg}");
}

#[test]
fn unexpected_tensor_is_named() {
    let dir = scratch_dir("extra");
    rewrite_weights(&dir, |t| t.push(("layers.3.weight".into(), vec![2, 12], vec![0.0; 24])));
    let msg = load_error(&dir);
    assert!(msg.contains("unexpected tensor `layers.3.weight`"), "{msg}");
}

#[test]
fn bad_configs_are_errors_naming_the_file() {
    let cases = [
        ("{\"video_dim\": 16, \"signal_dim\": 28, \"dims\": [24, 20, 12]", "parsing"),
        (
            "{\"video_dim\": 16, \"signal_dim\": 28, \"dims\": [24, 20, 12], \"layer_nrom\": true}",
            "unknown field `layer_nrom`",
        ),
        ("{\"video_dim\": 16, \"signal_dim\": 28, \"dims\": []}", "at least one layer"),
        ("{\"video_dim\": 16, \"signal_dim\": 28, \"dims\": [24, 20, 12], \"activation\": \"relu\"}", "\"relu\""),
    ];
    for (i, (json, expected)) in cases.iter().enumerate() {
        let dir = scratch_dir(&format!("json{i}"));
        std::fs::write(dir.join("retriever.json"), json).unwrap();
        let msg = load_error(&dir);
        assert!(msg.contains("retriever.json") && msg.contains(expected), "case {i}: {msg}");
    }
}

#[test]
fn config_widths_must_match_the_weights() {
    let dir = scratch_dir("widths");
    std::fs::write(dir.join("retriever.json"), r#"{"video_dim": 16, "signal_dim": 28, "dims": [24, 20, 16]}"#).unwrap();
    let msg = load_error(&dir);
    assert!(msg.contains("`layers.2.weight`") && msg.contains("[16, 20]"), "{msg}");
}

#[test]
fn embed_rejects_bad_input() {
    let ctx = ctx();
    let retriever = Retriever::load(ctx, &fixture("retriever/tiny")).unwrap();
    let msg = retriever.embed(ctx, &[0.0; 43], 1).unwrap_err().to_string();
    assert!(msg.contains("43 values are not 1 rows of 44"), "{msg}");
    let mut input = vec![0.5f32; 88];
    input[50] = f32::NAN;
    let msg = retriever.embed(ctx, &input, 2).unwrap_err().to_string();
    assert!(msg.contains("row 1, column 6"), "{msg}");
}

#[test]
fn saved_parameters_load_back_identically() {
    let params = RetrieverParams::load(&fixture("retriever/ln-off")).unwrap();
    let dir = std::env::temp_dir().join(format!("ragdrive-retriever-test-save-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    params.save(&dir).unwrap();
    assert_eq!(RetrieverParams::load(&dir).unwrap(), params);
}

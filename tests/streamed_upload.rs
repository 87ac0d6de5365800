//! Weight matrices streamed from their source in pieces of rows (`Matrix::stream`, as
//! `VarBuilder::matrix` loads them) hold on the GPU exactly the words the whole tensor packs
//! to on the CPU: every format, every stored dtype (F32, F16, BF16 safetensors, and a torch
//! `.bin` with strided views), rows that are not a multiple of the piece or of the binding
//! chunk, columns that are not a multiple of 32; random weights the same. Both storages:
//! buffers, and textures (rows padded to 4 words, texture rows of 16384 words that pieces
//! do not align with).

mod common;
use common::{ctx, fixture, scratch};

use half::{bf16, f16};
use ragdrive::gpu::{WeightFormat, WeightStorage};
use ragdrive::kernels::matrix::pack_f16_rows;
use ragdrive::kernels::{quant, Matrix};
use ragdrive::models::var_builder::VarBuilder;
use ragdrive::weights::random::RandomWeights;
use ragdrive::weights::WeightStore;
use ragdrive_core::rng::SplitMix64;
use safetensors::Dtype;

/// Rows of 2^20 + 7 values: the streamed upload converts 3 at a time (16 MiB of f32), and
/// 2^20 + 7 is not a multiple of 32.
const WIDE: usize = (1 << 20) + 7;

/// The words a [rows, cols] matrix of `values` holds in `format`, packed on the CPU whole.
fn packed_whole(format: WeightFormat, values: &[f32], rows: usize, cols: usize) -> Vec<u32> {
    match format {
        WeightFormat::F32 => values.iter().map(|v| v.to_bits()).collect(),
        WeightFormat::F16 => pack_f16_rows(values, rows, cols, 0).unwrap(),
        WeightFormat::Q8_0 | WeightFormat::Q4_0 => quant::pack_rows(format, values, rows, cols, 0).unwrap(),
    }
}

/// Every chunk of `m` holds its rows of `want` (from [`packed_whole`]), word for word, each
/// row followed by zeros up to the matrix's stride (textures pad rows).
fn assert_holds(m: &Matrix, want: &[u32], what: &str) {
    let words = m.format.row_words(m.cols);
    assert_eq!(m.stride, m.storage().row_stride(m.format, m.cols), "{what}: stride");
    let mut rows = 0;
    for chunk in &m.chunks {
        assert_eq!(chunk.row0, rows, "{what}: chunks in order");
        let got = chunk.read_words(ctx(), m.stride).unwrap();
        assert!(got.len() >= chunk.rows * m.stride, "{what}: chunk at row {} holds {} words", chunk.row0, got.len());
        for r in 0..chunk.rows {
            let (got, want) = (&got[r * m.stride..(r + 1) * m.stride], &want[(chunk.row0 + r) * words..][..words]);
            if let Some(i) = got[..words].iter().zip(want).position(|(g, w)| g != w) {
                panic!("{what}: row {} differs at word {i}: {:#x} != {:#x}", chunk.row0 + r, got[i], want[i]);
            }
            assert!(got[words..].iter().all(|&w| w == 0), "{what}: row {} is padded with zeros", chunk.row0 + r);
        }
        rows += chunk.rows;
    }
    assert_eq!(rows, m.rows, "{what}: the chunks cover the matrix");
}

/// Bytes of `rows` rows of a `cols`-wide matrix in `format` and `storage`: a chunk limit.
fn rows_bytes(format: WeightFormat, storage: WeightStorage, rows: usize, cols: usize) -> u64 {
    (rows * storage.row_stride(format, cols) * 4) as u64
}

/// `values` stored as `dtype`, and the f32 values they then hold.
fn stored_as(dtype: Dtype, values: &[f32]) -> (Vec<u8>, Vec<f32>) {
    match dtype {
        Dtype::F32 => (bytemuck::cast_slice(values).to_vec(), values.to_vec()),
        Dtype::F16 => {
            let h: Vec<f16> = values.iter().map(|&v| f16::from_f32(v)).collect();
            (h.iter().flat_map(|x| x.to_le_bytes()).collect(), h.iter().map(|x| x.to_f32()).collect())
        }
        Dtype::BF16 => {
            let h: Vec<bf16> = values.iter().map(|&v| bf16::from_f32(v)).collect();
            (h.iter().flat_map(|x| x.to_le_bytes()).collect(), h.iter().map(|x| x.to_f32()).collect())
        }
        other => unreachable!("{other:?} is not a weight dtype"),
    }
}

/// Streams `name` of `store` into `format` in chunks of `chunk_rows` rows in `storage` (the
/// adapter's limit and the policy's storage through `VarBuilder::matrix` where None).
fn streamed(
    store: &WeightStore,
    name: &str,
    shape: &[usize],
    format: WeightFormat,
    chunk_rows: Option<(usize, WeightStorage)>,
) -> Matrix {
    let (rows, cols) = (shape[0], shape[1..].iter().product());
    match chunk_rows {
        None => VarBuilder::new(ctx(), store, format).matrix(name, shape).unwrap(),
        Some((n, storage)) => {
            Matrix::stream(ctx(), rows, cols, format, storage, rows_bytes(format, storage, n, cols), |row0, out| {
                store.rows(name, shape, row0, out)
            })
            .unwrap()
        }
    }
}

#[test]
fn safetensors_of_every_dtype_stream_to_the_whole_tensors_words() {
    let dir = scratch("streamed-upload");
    let mut rng = SplitMix64::new(11);
    // (rows, cols, chunk rows): one value; odd rows and columns in one chunk or chunks of 7
    // rows; wide rows in chunks of 5 (pieces of 3, 2 | 2 rows).
    let cases = [(1, 1, None), (300, 61, None), (300, 61, Some(7)), (37, 64, Some(36)), (7, WIDE, Some(5))];
    for dtype in [Dtype::F32, Dtype::F16, Dtype::BF16] {
        // Tensor `w{i}` is case i: its bytes as stored and the values they hold.
        let stored: Vec<(Vec<u8>, Vec<f32>)> = (cases.iter())
            .map(|&(rows, cols, _)| {
                let values: Vec<f32> = (0..rows * cols).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
                stored_as(dtype, &values)
            })
            .collect();
        let views = cases.iter().zip(&stored).enumerate().map(|(i, (&(rows, cols, _), (bytes, _)))| {
            (format!("w{i}"), safetensors::tensor::TensorView::new(dtype, vec![rows, cols], bytes).unwrap())
        });
        let path = dir.join(format!("{dtype:?}.safetensors"));
        std::fs::write(&path, safetensors::serialize(views, None).unwrap()).unwrap();
        let store = WeightStore::open_files(&[path]).unwrap();
        for (i, (&(rows, cols, chunk_rows), (_, held))) in cases.iter().zip(&stored).enumerate() {
            let (name, shape) = (format!("w{i}"), [rows, cols]);
            for &format in WeightFormat::ALL {
                let ways: Vec<_> = match chunk_rows {
                    None => vec![None],
                    Some(n) => ctx().weight_storages().into_iter().map(|s| Some((n, s))).collect(),
                };
                for way in ways {
                    let m = streamed(&store, &name, &shape, format, way);
                    let what = format!("{dtype:?} {rows}x{cols} as {format:?}, chunks of {way:?} rows");
                    assert_holds(&m, &packed_whole(format, held, rows, cols), &what);
                }
            }
            // The pages given back are read again from the file.
            store.release(&name, 0..rows);
            assert!(store.f32(&name, &shape).unwrap() == *held, "{dtype:?} {name} after its release");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The video tower's torch `.bin` twin: q/k/v weights are slices of one fused storage, fc2
/// weights transposed views of theirs (tools/fixtures_torch/generate.py), and the patch
/// embedding a 4-D conv weight; streamed in chunks of 3 rows and whole.
#[test]
fn strided_torch_views_stream_to_the_whole_tensors_words() {
    let store = WeightStore::open_dir(&fixture("torch_bin/original/video_tower")).unwrap();
    let mut names: Vec<&str> = store.names().filter(|n| store.shape(n).unwrap().len() >= 2).collect();
    names.sort_unstable();
    assert!(names.iter().any(|n| n.ends_with("fc2.weight")), "the fixture has transposed views: {names:?}");
    for name in names {
        let shape = store.shape(name).unwrap();
        let (rows, cols) = (shape[0], shape[1..].iter().product());
        let whole = store.f32(name, &shape).unwrap();
        for &format in WeightFormat::ALL {
            for chunk_rows in [None, Some((3, ctx().policy.weight_storage))] {
                let m = streamed(&store, name, &shape, format, chunk_rows);
                let what = format!("{name} {shape:?} as {format:?}, chunks of {chunk_rows:?} rows");
                assert_holds(&m, &packed_whole(format, &whole, rows, cols), &what);
            }
        }
    }
}

/// Random weights streamed by rows hold what the whole tensor made at once packs to.
#[test]
fn random_weights_stream_to_the_whole_tensors_words() {
    let shapes = [vec![7, WIDE], vec![300, 61]];
    let weights = RandomWeights::new(shapes.iter().enumerate().map(|(i, s)| (format!("w{i}"), s.clone())), 3).unwrap();
    for (i, shape) in shapes.iter().enumerate() {
        let name = format!("w{i}");
        let whole = weights.f32(&name, shape).unwrap();
        for &format in WeightFormat::ALL {
            let m = VarBuilder::random(ctx(), &weights, format).matrix(&name, shape).unwrap();
            assert_holds(&m, &packed_whole(format, &whole, shape[0], shape[1]), &format!("{name} as {format:?}"));
        }
    }
}

/// Matrices stacked by rows (`VarBuilder::matrix_stacked`, the decoder's q/k/v and gate/up)
/// hold the parts' words one after the other: wide rows read 3 at a time, so pieces start
/// inside a part and straddle two (rows 0-2: part 0 and the first row of part 1), and narrow
/// rows where one piece holds every part.
#[test]
fn stacked_matrices_stream_to_their_parts_words_in_order() {
    for (rows, cols) in [(vec![2, 4, 3], WIDE), (vec![300, 5, 1], 61)] {
        let names: Vec<String> = (0..rows.len()).map(|i| format!("p{i}")).collect();
        let weights = RandomWeights::new(names.iter().zip(&rows).map(|(n, &r)| (n.clone(), vec![r, cols])), 5).unwrap();
        let whole: Vec<f32> = names.iter().zip(&rows).flat_map(|(n, &r)| weights.f32(n, &[r, cols]).unwrap()).collect();
        let parts: Vec<(&str, usize)> = names.iter().map(String::as_str).zip(rows.iter().copied()).collect();
        let total = rows.iter().sum();
        for &format in WeightFormat::ALL {
            let m = VarBuilder::random(ctx(), &weights, format).matrix_stacked(&parts, cols).unwrap();
            assert_eq!((m.rows, m.cols), (total, cols));
            assert_holds(&m, &packed_whole(format, &whole, total, cols), &format!("{rows:?} x {cols} as {format:?}"));
        }
    }
}

use ragdrive::gpu::{Recorder, WeightFormat};
use ragdrive::kernels::embedding::embedding;
use ragdrive::kernels::Matrix;

use crate::common::*;

#[test]
fn embedding_gather_every_format_split() {
    let ctx = ctx();
    let mut rng = Rng::new(40);
    for (vocab, width, chunk_bytes) in
        [(1, 1, u64::MAX), (300, 61, u64::MAX), (300, 61, 31 * 4 * 7), (1000, 64, 64 * 4 * 128)]
    {
        let table = rng.vec(vocab * width, 1.0);
        let ids: Vec<u32> = (0..37).map(|_| rng.below(vocab) as u32).collect();
        for (&format, storage) in
            WeightFormat::ALL.iter().flat_map(|f| ctx.weight_storages().into_iter().map(move |s| (f, s)))
        {
            let stored = stored(format, &table, vocab, width);
            let m = Matrix::upload_split(ctx, &table, vocab, width, format, storage, chunk_bytes).unwrap();
            let idb = ctx.upload(&ids).unwrap();
            let out = ctx.scratch(ids.len() * width).unwrap();
            let mut rec = Recorder::new(ctx);
            embedding(&mut rec, &idb, 0, ids.len(), &m, &out).unwrap();
            rec.submit().unwrap();
            let want: Vec<f32> =
                ids.iter().flat_map(|&i| stored[i as usize * width..(i as usize + 1) * width].to_vec()).collect();
            assert_close(
                &format!("embedding {vocab}x{width} {format:?} in {storage:?} chunks={}", m.chunks.len()),
                &ctx.read(&out, 0, want.len()).unwrap(),
                &want,
                0.0,
            );
        }
    }
}

/// The 32000 x 4096 f16 table (250 MiB) exceeds lavapipe's 128 MiB binding and is split (in
/// the policy's storage).
#[test]
fn embedding_7b_table_is_split() {
    let ctx = ctx();
    let (vocab, width) = (32000, 4096);
    let mut rng = Rng::new(41);
    let table: Vec<f32> = rng.vec(vocab * width, 0.02);
    let m = Matrix::upload(ctx, &table, vocab, width, WeightFormat::F16).unwrap();
    if ctx.max_binding_bytes() < 250 << 20 {
        assert!(m.chunks.len() >= 2, "the table must be split on this adapter");
    }
    let ids: Vec<u32> = vec![0, 31999, 16000, 1, 24000];
    let idb = ctx.upload(&ids).unwrap();
    let out = ctx.scratch(ids.len() * width).unwrap();
    let mut rec = Recorder::new(ctx);
    embedding(&mut rec, &idb, 0, ids.len(), &m, &out).unwrap();
    rec.submit().unwrap();
    let want: Vec<f32> =
        ids.iter().flat_map(|&i| round_f16(&table[i as usize * width..(i as usize + 1) * width])).collect();
    assert_close("7B embedding", &ctx.read(&out, 0, want.len()).unwrap(), &want, 0.0);
}

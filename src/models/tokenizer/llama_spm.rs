//! A LLaMA SentencePiece BPE model as a `tokenizers::Tokenizer`, built as transformers'
//! `LlamaConverter` (`convert_slow_tokenizer.py`, legacy mode) builds `LlamaTokenizerFast`:
//! a BPE model with byte fallback whose merges are derived from the vocabulary ordered by
//! piece score, `▁` for spaces with a dummy prefix `▁` (normalizers Prepend + Replace), the
//! decoders Replace + ByteFallback + Fuse + Strip (two leading spaces where the converter
//! strips one: the slow tokenizer's decode, see [`build`]), the control and user-defined pieces as
//! added tokens, `<unk>` `<s>` `</s>` (ids 0, 1, 2) as special tokens and BOS / EOS added per
//! `tokenizer_config.json` (`add_bos_token`, default true; `add_eos_token`, default false).
//! Like the converter, it applies neither the normalizer's rule nor
//! `remove_extra_whitespaces` (LLaMA's are `identity` and off), see docs/checkpoints.md.

use std::collections::HashMap;

use anyhow::{anyhow, bail, Result};
use tokenizers::decoders::byte_fallback::ByteFallback;
use tokenizers::decoders::fuse::Fuse;
use tokenizers::decoders::sequence::Sequence as DecoderSequence;
use tokenizers::decoders::strip::Strip;
use tokenizers::models::bpe::{Merges, Vocab, BPE};
use tokenizers::normalizers::{Prepend, Replace, Sequence as NormalizerSequence};
use tokenizers::processors::template::TemplateProcessing;
use tokenizers::{AddedToken, DecoderWrapper, NormalizerWrapper, Tokenizer};

use super::spm_proto::{ModelType, PieceType, SpmModel};

/// SentencePiece's whitespace symbol.
const SPACE: &str = "\u{2581}";

/// Which special tokens the tokenizer adds around a text (`tokenizer_config.json`).
#[derive(Clone, Copy, Debug)]
pub struct SpecialTokensAdded {
    pub bos: bool,
    pub eos: bool,
}

/// transformers' `generate_merges`: every split of a piece into two pieces of the
/// vocabulary is a merge with the piece's score; the merges of one piece ordered by the ids
/// of their halves, then all merges by (score, left length, right length) descending, a
/// stable sort (lengths in characters).
fn merges(vocab: &[(String, f32)], ids: &HashMap<&str, u32>) -> Merges {
    let mut all: Vec<(&str, &str, f32)> = Vec::new();
    for (piece, score) in vocab {
        let mut local: Vec<(&str, &str, f32)> = piece
            .char_indices()
            .skip(1)
            .map(|(at, _)| piece.split_at(at))
            .filter(|(l, r)| ids.contains_key(l) && ids.contains_key(r))
            .map(|(l, r)| (l, r, *score))
            .collect();
        local.sort_by_key(|(l, r, _)| (ids[l], ids[r]));
        all.extend(local);
    }
    let key = |m: &(&str, &str, f32)| (m.2, m.0.chars().count(), m.1.chars().count());
    all.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        kb.0.total_cmp(&ka.0).then(kb.1.cmp(&ka.1)).then(kb.2.cmp(&ka.2))
    });
    all.into_iter().map(|(l, r, _)| (l.to_string(), r.to_string())).collect()
}

/// The tokenizer of a parsed model (errors say what is wrong; the caller names the file).
pub fn build(model: &SpmModel, added: SpecialTokensAdded) -> Result<Tokenizer> {
    match model.model_type {
        ModelType::Bpe => {}
        ModelType::Unigram => bail!("a Unigram SentencePiece model; only BPE models (LLaMA's) are supported"),
        other => bail!("a {other:?} SentencePiece model; only BPE models (LLaMA's) are supported"),
    }
    if model.pieces.len() < 3 {
        bail!("{} pieces; a LLaMA model has <unk>, <s> and </s> as pieces 0, 1, 2", model.pieces.len());
    }
    // LlamaConverter.vocab: the first three pieces with score 0.
    let vocab: Vec<(String, f32)> =
        model.pieces.iter().enumerate().map(|(i, p)| (p.piece.clone(), if i < 3 { 0.0 } else { p.score })).collect();
    let mut ids: HashMap<&str, u32> = HashMap::with_capacity(vocab.len());
    for (id, (piece, _)) in vocab.iter().enumerate() {
        if ids.insert(piece, id as u32).is_some() {
            bail!("piece {piece:?} appears twice");
        }
    }
    let merges = merges(&vocab, &ids);
    let [unk, bos, eos] = [0, 1, 2].map(|i| vocab[i].0.clone());
    let bpe = BPE::builder()
        .vocab_and_merges(ids.iter().map(|(p, &id)| (p.to_string(), id)).collect::<Vocab>(), merges)
        .unk_token(unk.clone())
        .fuse_unk(true)
        .byte_fallback(model.byte_fallback)
        .build()
        .map_err(|e| anyhow!("building the BPE model: {e}"))?;
    let mut tokenizer = Tokenizer::new(bpe);

    let mut normalizers: Vec<NormalizerWrapper> = Vec::new();
    if model.add_dummy_prefix {
        normalizers.push(Prepend::new(SPACE.into()).into());
    }
    normalizers.push(Replace::new(" ", SPACE).map_err(|e| anyhow!("{e}"))?.into());
    tokenizer.with_normalizer(Some(NormalizerSequence::new(normalizers)));

    let mut decoders: Vec<DecoderWrapper> = vec![
        Replace::new(SPACE, " ").map_err(|e| anyhow!("{e}"))?.into(),
        ByteFallback::new().into(),
        Fuse::new().into(),
    ];
    if model.add_dummy_prefix {
        // LlamaConverter strips one leading space; the slow `LlamaTokenizer` (legacy), which
        // the original checkpoints used, strips the first token's `▁` and then sentencepiece's
        // decode strips the dummy prefix again, so up to two leading spaces go. This follows
        // the slow tokenizer.
        decoders.push(Strip::new(' ', 2, 0).into());
    }
    tokenizer.with_decoder(Some(DecoderSequence::new(decoders)));

    // SpmConverter: control and user-defined pieces match in raw text, in id order.
    let pieces_added: Vec<AddedToken> = model
        .pieces
        .iter()
        .filter(|p| matches!(p.kind, PieceType::Control | PieceType::UserDefined))
        .map(|p| AddedToken::from(p.piece.clone(), p.kind == PieceType::Control).normalized(false))
        .collect();
    tokenizer.add_tokens(&pieces_added);
    let specials: Vec<AddedToken> =
        [&unk, &bos, &eos].iter().map(|t| AddedToken::from(t.to_string(), true).normalized(false)).collect();
    tokenizer.add_special_tokens(&specials);

    // LlamaTokenizerFast.update_post_processor.
    let single = |seq: &str, type_id: u32| {
        let mut parts = Vec::new();
        if added.bos {
            parts.push(format!("{bos}:{type_id}"));
        }
        parts.push(format!("${seq}:{type_id}"));
        if added.eos {
            parts.push(format!("{eos}:{type_id}"));
        }
        parts.join(" ")
    };
    let mut special_ids = Vec::new();
    if added.bos {
        special_ids.push((bos.clone(), 1));
    }
    if added.eos {
        special_ids.push((eos.clone(), 2));
    }
    let template = TemplateProcessing::builder()
        .try_single(single("A", 0))
        .map_err(|e| anyhow!("post-processor template: {e}"))?
        .try_pair(format!("{} {}", single("A", 0), single("B", 1)))
        .map_err(|e| anyhow!("post-processor template: {e}"))?
        .special_tokens(special_ids)
        .build()
        .map_err(|e| anyhow!("post-processor: {e}"))?;
    tokenizer.with_post_processor(Some(template));
    Ok(tokenizer)
}

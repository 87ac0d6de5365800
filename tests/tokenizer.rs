//! The LLaMA SentencePiece tokenizer read from `tokenizer.model` alone
//! (`ragdrive::models::tokenizer`), against the ids and decodes of transformers' slow
//! `LlamaTokenizer` in `fixtures/tokenizer/expected.json` (tools/fixtures_tokenizer), the
//! `ragdrive tokenize` command, and the errors for a Unigram model and corrupt files.

mod common;

use std::path::Path;

use common::{copy_dir, ctx, fixture, ragdrive_fails, ragdrive_ok, scratch};
use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::LanguageModel;
use ragdrive::models::tokenizer::{self, TokenizerFile};
use ragdrive::progress::Silent;
use serde::Deserialize;
use tokenizers::Tokenizer;

#[derive(Deserialize)]
struct Case {
    text: String,
    /// The slow tokenizer's ids, BOS included.
    ids: Vec<u32>,
    /// The slow tokenizer's decode of `ids` (special tokens skipped).
    decoded: String,
    /// The fast tokenizer's ids, where they differ from the slow ones.
    fast_ids: Option<Vec<u32>>,
    /// The fast tokenizer's decode, where it differs from the slow one.
    fast_decoded: Option<String>,
}

#[derive(Deserialize)]
struct Expected {
    vocab_size: usize,
    cases: Vec<Case>,
}

fn expected() -> Expected {
    let text = std::fs::read_to_string(fixture("tokenizer/expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn load(dir: &Path) -> Tokenizer {
    tokenizer::load_dir(dir).unwrap().expect("a tokenizer file in the directory")
}

fn ids(tok: &Tokenizer, text: &str) -> Vec<u32> {
    tok.encode(text, true).unwrap().get_ids().to_vec()
}

#[test]
fn tokenizer_model_gives_the_slow_tokenizers_ids_and_decodes() {
    let expected = expected();
    assert!(expected.cases.len() > 150, "{} cases", expected.cases.len());
    let dir = fixture("tokenizer/spm");
    assert_eq!(TokenizerFile::find(&dir), Some(TokenizerFile::SentencePiece(dir.join("tokenizer.model"))));
    let tok = load(&dir);
    assert_eq!(tok.get_vocab_size(true), expected.vocab_size);
    let mut wrong = Vec::new();
    for case in &expected.cases {
        let got = ids(&tok, &case.text);
        if got != case.ids {
            wrong.push(format!("{:?}: got {got:?}, slow {:?}", case.text, case.ids));
            continue;
        }
        let decoded = tok.decode(&got, true).unwrap();
        if decoded != case.decoded {
            wrong.push(format!("{:?}: decoded {decoded:?}, slow {:?}", case.text, case.decoded));
        }
    }
    assert!(wrong.is_empty(), "{} of {} cases differ:\n{}", wrong.len(), expected.cases.len(), wrong.join("\n"));
}

/// The converted `tokenizer.json` (what transformers writes for LlamaTokenizerFast) gives
/// the fast tokenizer's ids and decodes, and the one built from `tokenizer.model` agrees with
/// it on the vocabulary and on the ids of every fixture string (the decodes differ where a
/// text starts with a space, see `llama_spm`).
#[test]
fn tokenizer_model_matches_the_converted_tokenizer_json() {
    let spm = load(&fixture("tokenizer/spm"));
    let json_dir = fixture("tokenizer/json");
    assert_eq!(TokenizerFile::find(&json_dir), Some(TokenizerFile::Json(json_dir.join("tokenizer.json"))));
    let json = load(&json_dir);
    assert_eq!(spm.get_vocab(true), json.get_vocab(true));
    for case in &expected().cases {
        let fast = case.fast_ids.as_ref().unwrap_or(&case.ids);
        assert_eq!(&ids(&json, &case.text), fast, "tokenizer.json on {:?}", case.text);
        let fast_decoded = case.fast_decoded.as_ref().unwrap_or(&case.decoded);
        assert_eq!(&json.decode(fast, true).unwrap(), fast_decoded, "tokenizer.json decoding {:?}", case.text);
        assert_eq!(
            ids(&spm, &case.text),
            ids(&json, &case.text),
            "tokenizer.model vs tokenizer.json on {:?}",
            case.text
        );
    }
}

/// `tokenizer.json` wins where a directory has both.
#[test]
fn tokenizer_json_is_preferred_over_tokenizer_model() {
    let dir = scratch("tok-both");
    copy_dir(&fixture("tokenizer/json"), &dir);
    std::fs::copy(fixture("tokenizer/spm/tokenizer.model"), dir.join("tokenizer.model")).unwrap();
    assert_eq!(TokenizerFile::find(&dir), Some(TokenizerFile::Json(dir.join("tokenizer.json"))));
    assert_eq!(TokenizerFile::find(&scratch("tok-none")), None);
    assert!(tokenizer::load_dir(&scratch("tok-none")).unwrap().is_none());
}

#[test]
fn add_bos_and_eos_follow_tokenizer_config() {
    let dir = scratch("tok-bos");
    std::fs::copy(fixture("tokenizer/spm/tokenizer.model"), dir.join("tokenizer.model")).unwrap();
    // No tokenizer_config.json: LlamaTokenizer's defaults, BOS and no EOS.
    assert_eq!(ids(&load(&dir), "The car."), [1, 277, 271, 350]);
    std::fs::write(dir.join("tokenizer_config.json"), r#"{"add_bos_token": false, "add_eos_token": true}"#).unwrap();
    assert_eq!(ids(&load(&dir), "The car."), [277, 271, 350, 2]);
    std::fs::write(dir.join("tokenizer_config.json"), r#"{"add_bos_token": "yes"}"#).unwrap();
    let err = format!("{:#}", tokenizer::load_dir(&dir).unwrap_err());
    assert!(err.contains("tokenizer_config.json") && err.contains("add_bos_token"), "{err}");
}

/// A decoder directory that ships only `tokenizer.model` (as the original Video-LLaVA does)
/// tokenizes its prompts through `LanguageModel`.
#[test]
fn language_model_loads_tokenizer_model_without_tokenizer_json() {
    let dir = scratch("tok-lm");
    copy_dir(&fixture("llama/f32-gqa"), &dir);
    std::fs::remove_file(dir.join("tokenizer.json")).unwrap();
    for file in ["tokenizer.model", "tokenizer_config.json"] {
        std::fs::copy(fixture("tokenizer/spm").join(file), dir.join(file)).unwrap();
    }
    let lm = LanguageModel::open(ctx(), &dir, WeightFormat::F32, &Silent).unwrap();
    assert_eq!(lm.encode("The car.", true).unwrap(), [1, 277, 271, 350]);
    assert_eq!(lm.decode(&[1, 277, 271, 350, 2]).unwrap(), "The car.");
}

#[test]
fn tokenize_cli_prints_ids_and_tokens() {
    let case = expected().cases.into_iter().find(|c| c.text.contains("</s>") && c.text.len() > 20).unwrap();
    let want: Vec<String> = case.ids.iter().map(u32::to_string).collect();
    for model in ["tokenizer/spm", "tokenizer/json"] {
        let model = fixture(model);
        let model = model.to_str().unwrap();
        let out = ragdrive_ok(&["tokenize", "--model", model, "--text", &case.text]);
        assert_eq!(out, format!("{}\n", want.join(",")), "{model}");

        let file = scratch("tok-cli").join("text.txt");
        std::fs::write(&file, &case.text).unwrap();
        let out = ragdrive_ok(&["tokenize", "--model", model, "--file", file.to_str().unwrap(), "--json"]);
        let json: serde_json::Value = serde_json::from_str(&out).unwrap();
        let ids: Vec<u32> = serde_json::from_value(json["ids"].clone()).unwrap();
        let tokens: Vec<String> = serde_json::from_value(json["tokens"].clone()).unwrap();
        assert_eq!(ids, case.ids, "{model}");
        assert_eq!(tokens.len(), ids.len());
        assert_eq!(tokens[0], "<s>");
        assert!(tokens.iter().any(|t| t == "</s>"), "{tokens:?}");
    }
    let emoji = ragdrive_ok(&["tokenize", "--model", fixture("tokenizer/spm").to_str().unwrap(), "--text", "👍"]);
    assert_eq!(emoji, "1,340,243,162,148,144\n");

    let err = ragdrive_fails(&["tokenize", "--model", scratch("tok-cli-none").to_str().unwrap(), "--text", "x"]);
    assert!(err.contains("no tokenizer.json or tokenizer.model"), "{err}");
    let err = ragdrive_fails(&["tokenize", "--model", fixture("tokenizer/spm").to_str().unwrap()]);
    assert!(err.contains("--text") || err.contains("--file"), "{err}");
}

#[test]
fn a_unigram_model_is_a_clear_error() {
    let dir = fixture("tokenizer/unigram");
    let err = format!("{:#}", tokenizer::load_dir(&dir).unwrap_err());
    assert!(err.contains("unigram/tokenizer.model") && err.contains("Unigram"), "{err}");
    let err = ragdrive_fails(&["tokenize", "--model", dir.to_str().unwrap(), "--text", "x"]);
    assert!(err.contains("tokenizer.model") && err.contains("Unigram"), "{err}");
}

/// Corrupt files are errors naming the file, never panics: truncations at every length
/// through the first pieces, every byte flipped in the head, and a few hand-made messages.
#[test]
fn corrupt_tokenizer_models_are_errors_naming_the_file() {
    let good = std::fs::read(fixture("tokenizer/spm/tokenizer.model")).unwrap();
    let dir = scratch("tok-corrupt");
    let path = dir.join("tokenizer.model");
    let check = |bytes: &[u8], what: &str| {
        std::fs::write(&path, bytes).unwrap();
        match std::panic::catch_unwind(|| tokenizer::load_dir(&dir)) {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => assert!(format!("{e:#}").contains("tokenizer.model"), "{what}: {e:#}"),
            Err(_) => panic!("{what}: panicked"),
        }
    };
    for len in 0..good.len().min(600) {
        check(&good[..len], &format!("truncated to {len} bytes"));
    }
    for at in 0..good.len().min(400) {
        let mut bytes = good.clone();
        bytes[at] ^= 0xff;
        check(&bytes, &format!("byte {at} flipped"));
    }
    let cases: [(&[u8], &str); 7] = [
        (b"", "no pieces"),
        // One piece and no trainer_spec: the proto's default model type, Unigram.
        (b"\x0a\x05\x0a\x03abc", "Unigram"),
        // One piece, trainer_spec { model_type: BPE }.
        (b"\x0a\x05\x0a\x03abc\x12\x02\x18\x02", "1 pieces"),
        (b"\x0a\x7f", "runs past the end"),
        (b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff", "varint"),
        (b"\x0b", "wire type 3"),
        (b"\x0a\x04\x0a\x02\xff\xfe", "not UTF-8"),
    ];
    for (bytes, want) in cases {
        std::fs::write(&path, bytes).unwrap();
        let err = format!("{:#}", tokenizer::load_dir(&dir).unwrap_err());
        assert!(err.contains("tokenizer.model") && err.contains(want), "{bytes:?}: {err}");
    }
}

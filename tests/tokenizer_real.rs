//! The real LLaMA vocabulary (32,000 pieces) against published expected ids: llama.cpp's
//! `ggml-vocab-llama-spm.gguf.inp` strings and the ids HF's Llama-2 tokenizer gives them
//! (`.gguf.out`, no BOS), for the vocabulary rebuilt as a SentencePiece `tokenizer.model`
//! and converted by transformers to `tokenizer.json` (tools/fixtures_tokenizer/real_vocab.py,
//! fixtures/tokenizer/llama-real/README.md), through the library and `ragdrive tokenize`;
//! and the decodes of those ids against transformers' slow (the `tokenizer.model`
//! directory) and fast (the `tokenizer.json` one) tokenizers.

mod common;

use std::path::PathBuf;

use common::{fixture, ragdrive_ok, scratch};
use ragdrive::models::tokenizer::{self, TokenizerFile};
use serde::Deserialize;
use tokenizers::Tokenizer;

const BOS: u32 = 1;

/// The tokenizer directories and which reference decode each must give.
const DIRS: [(&str, Reference); 2] = [("spm", Reference::Slow), ("hf", Reference::Fast)];

#[derive(Clone, Copy, Debug)]
enum Reference {
    Slow,
    Fast,
}

#[derive(Deserialize)]
struct Decoded {
    slow: String,
    fast: String,
}

#[derive(Deserialize)]
struct DecodedFile {
    decoded: Vec<Decoded>,
}

struct Case {
    text: String,
    ids: Vec<u32>,
    decoded: Decoded,
}

/// The strings and ids as llama.cpp's tests/test-tokenizer-0.cpp reads them: every string
/// ends with the separator, and line i of `.out` holds the ids of string i.
fn cases() -> Vec<Case> {
    const SEPARATOR: &str = "\n__ggml_vocab_test__\n";
    let root = fixture("tokenizer/llama-real");
    let inp = std::fs::read_to_string(root.join("ggml-vocab-llama-spm.gguf.inp")).unwrap();
    let out = std::fs::read_to_string(root.join("ggml-vocab-llama-spm.gguf.out")).unwrap();
    let texts: Vec<&str> = inp.strip_suffix(SEPARATOR).expect("a trailing separator").split(SEPARATOR).collect();
    let ids: Vec<Vec<u32>> =
        out.lines().map(|line| line.split_whitespace().map(|id| id.parse().unwrap()).collect()).collect();
    let decoded: DecodedFile =
        serde_json::from_str(&std::fs::read_to_string(root.join("decoded.json")).unwrap()).unwrap();
    assert_eq!((texts.len(), ids.len(), decoded.decoded.len()), (46, 46, 46));
    texts
        .into_iter()
        .zip(ids)
        .zip(decoded.decoded)
        .map(|((text, ids), decoded)| Case { text: text.to_string(), ids, decoded })
        .collect()
}

fn dir(name: &str) -> PathBuf {
    fixture("tokenizer/llama-real").join(name)
}

fn load(name: &str) -> Tokenizer {
    tokenizer::load_dir(&dir(name)).unwrap().expect("a tokenizer file")
}

/// The ids with the BOS the tokenizer adds removed (the `.out` ids have none).
fn without_bos(mut ids: Vec<u32>, what: &str) -> Vec<u32> {
    assert_eq!(ids.first(), Some(&BOS), "{what}: no BOS first");
    ids.remove(0);
    ids
}

#[test]
fn both_directories_load_the_32000_pieces() {
    assert_eq!(
        TokenizerFile::find(&dir("spm")),
        Some(TokenizerFile::SentencePiece(dir("spm").join("tokenizer.model")))
    );
    assert_eq!(TokenizerFile::find(&dir("hf")), Some(TokenizerFile::Json(dir("hf").join("tokenizer.json"))));
    let (spm, hf) = (load("spm"), load("hf"));
    assert_eq!(spm.get_vocab_size(true), 32000);
    assert_eq!(spm.get_vocab(true), hf.get_vocab(true));
    for (id, piece) in [(0, "<unk>"), (1, "<s>"), (2, "</s>"), (3, "<0x00>"), (258, "<0xFF>"), (29871, "\u{2581}")] {
        assert_eq!(spm.id_to_token(id).as_deref(), Some(piece), "id {id}");
    }
}

#[test]
fn library_gives_the_published_ids_and_the_references_decodes() {
    let cases = cases();
    for (name, reference) in DIRS {
        let tok = load(name);
        let mut wrong = Vec::new();
        let mut round_trips = 0;
        for case in &cases {
            let got = without_bos(tok.encode(case.text.as_str(), true).unwrap().get_ids().to_vec(), &case.text);
            if got != case.ids {
                wrong.push(format!("{:?}: got {got:?}, published {:?}", case.text, case.ids));
                continue;
            }
            let want = match reference {
                Reference::Slow => &case.decoded.slow,
                Reference::Fast => &case.decoded.fast,
            };
            let mut with_bos = vec![BOS];
            with_bos.extend(&case.ids);
            let decoded = tok.decode(&with_bos, true).unwrap();
            if &decoded != want {
                wrong.push(format!("{:?}: decoded {decoded:?}, {reference:?} tokenizer {want:?}", case.text));
            }
            round_trips += usize::from(decoded == case.text);
        }
        assert!(wrong.is_empty(), "{name}: {} of {} differ:\n{}", wrong.len(), cases.len(), wrong.join("\n"));
        // The fast tokenizer gives every text back; the slow one strips leading spaces
        // (docs/checkpoints.md, "Tokenizer").
        let want_round_trips = match reference {
            Reference::Slow => 31,
            Reference::Fast => 46,
        };
        assert_eq!(round_trips, want_round_trips, "{name}: texts decoded back exactly");
    }
}

#[derive(Deserialize)]
struct SpecialCase {
    text: String,
    legacy: Vec<u32>,
    non_legacy: Vec<u32>,
}

/// Around special tokens both directories follow transformers' legacy mode (a `▁` dummy
/// prefix after each special token: `</s>USER` is `</s> ▁US ER`), which `legacy=False`
/// does not (`</s> USER`); docs/checkpoints.md.
#[test]
fn special_tokens_follow_the_legacy_tokenizer() {
    let text = std::fs::read_to_string(fixture("tokenizer/llama-real/special.json")).unwrap();
    let cases: Vec<SpecialCase> = serde_json::from_str(&text).unwrap();
    assert_eq!(cases.len(), 5);
    for (name, _) in DIRS {
        let tok = load(name);
        for case in &cases {
            assert_eq!(tok.encode(case.text.as_str(), true).unwrap().get_ids(), case.legacy, "{name}: {:?}", case.text);
            assert_ne!(case.legacy, case.non_legacy, "{:?}", case.text);
        }
    }
}

#[derive(Deserialize)]
struct TokenizeJson {
    ids: Vec<u32>,
    tokens: Vec<String>,
}

#[test]
fn tokenize_cli_gives_the_published_ids() {
    let cases = cases();
    let file = scratch("tok-real").join("text.txt");
    for (name, _) in DIRS {
        let model = dir(name);
        for case in &cases {
            std::fs::write(&file, &case.text).unwrap();
            let out = ragdrive_ok(&[
                "tokenize",
                "--model",
                model.to_str().unwrap(),
                "--file",
                file.to_str().unwrap(),
                "--json",
            ]);
            let json: TokenizeJson = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
            assert_eq!(json.tokens.len(), json.ids.len());
            assert_eq!(json.tokens[0], "<s>");
            assert_eq!(without_bos(json.ids, &case.text), case.ids, "{name} on {:?}", case.text);
        }
    }
}

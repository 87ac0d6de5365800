// Rust side of the tokenizer check (verify.py): encodes a JSON list of [text, add_special_tokens]
// from stdin with the engine's `tokenizers` crate and prints [{"ids", "decoded"}] (decode skips specials).
use std::io::Read;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tok = tokenizers::Tokenizer::from_file(&args[1]).expect("load");
    let mut s = String::new();
    std::io::stdin().read_to_string(&mut s).unwrap();
    let items: Vec<(String, bool)> = serde_json::from_str(&s).unwrap();
    let mut out = Vec::new();
    for (text, special) in items {
        let e = tok.encode(text.as_str(), special).expect("encode");
        let ids: Vec<u32> = e.get_ids().to_vec();
        let dec = tok.decode(&ids, true).expect("decode");
        out.push(serde_json::json!({"ids": ids, "decoded": dec}));
    }
    println!("{}", serde_json::to_string(&out).unwrap());
}

//! PTB tokenization exactly as the COCO caption toolkit does it.
//!
//! pycocoevalcap's `PTBTokenizer` joins all captions of one side (all
//! references, or all predictions) with `\n` (after replacing `\n` inside a
//! caption by a space), runs Stanford CoreNLP 3.4.1's
//! `PTBTokenizer -preserveLines -lowerCase` over the whole text, and then
//! drops the tokens in [`PUNCTUATIONS`] from every output line.
//!
//! Because the lexer looks across line ends (`etc.` followed by a line that
//! starts with a capital becomes `etc. .`, `U.S.` before ` The ` likewise),
//! the tokens of a caption can depend on the next caption. [`ptb_tokenize_lines`]
//! reproduces that by lexing the captions joined the same way; use it with
//! the toolkit's caption order when exact parity matters. [`ptb_tokenize`]
//! tokenizes one caption on its own.
//!
//! Known limitation: the toolkit also splits a caption at `\r`, U+0085,
//! U+2028, U+2029, U+000B and U+000C (the Java lexer's newlines), which
//! misaligns every later caption; here those characters are turned into
//! spaces first, so each caption keeps its own line.

mod engine;
mod grammar;
mod normalize;

use std::sync::OnceLock;

use engine::Rule;
use grammar::Action;

/// The tokens pycocoevalcap removes after tokenization (`ptbtokenizer.py`).
/// Note that the lexer's `-LRB-` etc. are lower-cased to `-lrb-` first, so
/// bracket tokens are *not* removed, exactly as in the toolkit.
pub const PUNCTUATIONS: [&str; 17] =
    ["''", "'", "``", "`", "-LRB-", "-RRB-", "-LCB-", "-RCB-", ".", "?", "!", ",", ":", "-", "--", "...", ";"];

fn compiled_rules() -> &'static [Rule<Action>] {
    static RULES: OnceLock<Vec<Rule<Action>>> = OnceLock::new();
    RULES.get_or_init(|| match grammar::rules() {
        Ok(rules) => rules,
        // The grammar is a compile-time constant covered by the unit tests;
        // failing to compile it is a programming error, not bad input.
        Err(e) => panic!("PTB lexer grammar does not compile: {e}"),
    })
}

/// Characters the Java lexer treats as line ends besides `\n`.
fn is_foreign_newline(c: char) -> bool {
    matches!(c, '\r' | '\u{85}' | '\u{2028}' | '\u{2029}' | '\u{b}' | '\u{c}')
}

/// One caption as the toolkit writes it into the tokenizer's input line.
fn as_input_line(caption: &str) -> String {
    caption.chars().map(|c| if c == '\n' || is_foreign_newline(c) { ' ' } else { c }).collect()
}

/// Lexes `text` into lines of raw (not yet lower-cased or filtered) tokens.
fn lex(text: &str) -> Vec<Vec<String>> {
    let rules = compiled_rules();
    let mut caches = engine::caches(rules);
    let bytes = text.as_bytes();
    let mut lines = vec![Vec::new()];
    let mut at = 0;
    while at < bytes.len() {
        let Some(lexeme) = engine::longest(rules, &mut caches, bytes, at) else {
            // JFlex's catch-all `.` rule: untokenizable characters are deleted.
            at += text[at..].chars().next().map_or(1, char::len_utf8);
            continue;
        };
        let matched = &text[at..at + lexeme.len];
        let (token, consumed) = normalize::apply(*lexeme.action, matched);
        at += consumed;
        match token {
            normalize::Output::Token(t) => {
                if let Some(line) = lines.last_mut() {
                    line.push(t);
                }
            }
            normalize::Output::Nothing => {}
            normalize::Output::LineBreak => lines.push(Vec::new()),
        }
    }
    lines
}

/// Lower-cases (Java `String.toLowerCase`) and drops [`PUNCTUATIONS`].
fn finish(raw: Vec<String>) -> Vec<String> {
    raw.into_iter().map(|t| t.to_lowercase()).filter(|t| !PUNCTUATIONS.contains(&t.as_str())).collect()
}

/// Tokenizes captions the way one `PTBTokenizer.tokenize` call of the toolkit
/// does: joined by `\n`, lexed together, one token list per caption.
pub fn ptb_tokenize_lines<S: AsRef<str>>(captions: &[S]) -> Vec<Vec<String>> {
    let joined = captions.iter().map(|c| as_input_line(c.as_ref())).collect::<Vec<_>>().join("\n");
    let mut lines = lex(&joined).into_iter().map(finish).collect::<Vec<_>>();
    // Every caption gave exactly one line (newlines inside were replaced).
    lines.resize(captions.len(), Vec::new());
    lines
}

/// Tokenizes a single caption (lower-cased, punctuation dropped).
pub fn ptb_tokenize(caption: &str) -> Vec<String> {
    ptb_tokenize_lines(&[caption]).pop().unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tok(s: &str) -> String {
        ptb_tokenize(s).join(" ")
    }

    #[test]
    fn grammar_compiles() {
        assert!(grammar::rules().is_ok());
    }

    #[test]
    fn contractions_and_possessives() {
        assert_eq!(tok("The car's slowing down, because it's red."), "the car 's slowing down because it 's red");
        assert_eq!(
            tok("I don't know. It can't go! Won't stop? Cannot."),
            "i do n't know it ca n't go wo n't stop can not"
        );
        assert_eq!(tok("the cars' lights"), "the cars lights");
    }

    #[test]
    fn brackets_survive_as_lowercase_names() {
        assert_eq!(tok("(approx) [x] {y}"), "-lrb- approx -rrb- -lsb- x -rsb- -lcb- y -rcb-");
    }

    #[test]
    fn sentence_final_abbreviation_depends_on_next_line() {
        let lines = ptb_tokenize_lines(&["stopped at lights etc.", "The car", "etc.", "the car"]);
        // `etc.` before a capital duplicates the period, which is then dropped.
        assert_eq!(lines[0].join(" "), "stopped at lights etc.");
        assert_eq!(lines[2].join(" "), "etc.");
        assert_eq!(lines.len(), 4);
    }

    #[test]
    fn empty_caption_gives_no_tokens() {
        assert!(ptb_tokenize("").is_empty());
        assert!(ptb_tokenize(" . , ").is_empty());
        assert_eq!(ptb_tokenize_lines(&["a", "", "b"]).len(), 3);
    }
}

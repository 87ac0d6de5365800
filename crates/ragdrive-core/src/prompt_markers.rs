//! The pieces of text that give the RA-ICL prompt its structure (docs/prompt.md): the
//! video marker the engine replaces by a video's features, and the special tokens of the
//! LLaMA tokenizer, which turns these exact strings into control tokens. A human text
//! that goes into the prompt (an example's action or justification) must hold none of
//! them, or it would add a video slot, open or end a turn, and every prompt that shows
//! the text would change shape. The data crate's prompt builder and manifest parser and
//! the memory crate's entry validation all check against this one list.

/// The placeholder that marks where a video's projected features go.
pub const VIDEO: &str = "<video>";
/// Beginning of sequence.
pub const BOS: &str = "<s>";
/// End of sequence: also ends every assistant answer of the conversation template.
pub const EOS: &str = "</s>";
/// The unknown token.
pub const UNK: &str = "<unk>";

/// Every marker a prompt text may not contain.
pub const FORBIDDEN: [&str; 4] = [VIDEO, BOS, EOS, UNK];

/// The first forbidden marker found in `text`, if any.
pub fn find_forbidden(text: &str) -> Option<&'static str> {
    FORBIDDEN.into_iter().find(|marker| text.contains(marker))
}

/// Describes why `text` cannot go into a prompt, or `None` when it can. The message
/// names the marker and the fix; the caller adds the clip or entry and the field.
pub fn check_prompt_text(text: &str) -> Option<String> {
    find_forbidden(text).map(|marker| {
        format!(
            "contains {marker:?}, which would change the prompt's structure (the markers {FORBIDDEN:?} are \
             reserved); remove or reword it"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_each_marker_and_accepts_plain_text() {
        assert_eq!(find_forbidden("The car stops"), None);
        assert_eq!(find_forbidden("keeps <5 m> away, see <vid>"), None);
        assert_eq!(find_forbidden("a <video> b"), Some(VIDEO));
        assert_eq!(find_forbidden("ends</s>"), Some(EOS));
        assert_eq!(find_forbidden("<s>starts"), Some(BOS));
        assert_eq!(find_forbidden("x <unk>"), Some(UNK));
        let message = check_prompt_text("a <video>").unwrap();
        assert!(message.contains("\"<video>\"") && message.contains("remove"), "{message}");
    }
}

//! The token rewrites PTBLexer's actions perform (default options of
//! CoreNLP 3.4.1: ptb3 escaping, LaTeX quotes, `...` ellipses, `--` dashes,
//! currency normalisation, no Americanization).

use super::grammar::Action;

/// What one lexer action produces.
pub(super) enum Output {
    Token(String),
    Nothing,
    LineBreak,
}

const NBSP: char = '\u{a0}';

/// Applies `action` to the matched text; returns the output and how many
/// bytes were consumed (less than `matched.len()` after a JFlex pushback).
pub(super) fn apply(action: Action, matched: &str) -> (Output, usize) {
    let all = matched.len();
    let token = |s: String| (Output::Token(s), all);
    match action {
        Action::Keep => token(matched.to_string()),
        Action::Skip => (Output::Nothing, all),
        Action::Newline => (Output::LineBreak, all),
        Action::Replace(fixed) => token(fixed.to_string()),
        Action::PushBack(chars) => {
            let keep = byte_len_without_last_chars(matched, chars);
            (Output::Token(matched[..keep].to_string()), keep)
        }
        Action::RemoveSoftHyphens => token(matched.replace('\u{ad}', "")),
        Action::Quote(probably_left) => token(latex_quotes(matched, probably_left)),
        Action::Ellipsis => token("...".to_string()),
        Action::Hyphens => {
            let n = matched.chars().count();
            token(if (3..=4).contains(&n) { "--".to_string() } else { matched.to_string() })
        }
        Action::Ampersand => token(replace_ignore_ascii_case(matched, "&amp;", "&")),
        Action::NonBreakingSpace => token(matched.replace(' ', "\u{a0}")),
        Action::Sgml => token(matched.chars().map(|c| if matches!(c, ' ' | '\r' | '\n') { NBSP } else { c }).collect()),
        Action::Phone => token(parentheses(&matched.replace(' ', "\u{a0}"))),
        Action::Smiley => token(parentheses(matched)),
        Action::Currency => token(currency(matched)),
        Action::Fraction => token(fraction(matched)),
        Action::Acronym => {
            // processAcronym: "I." gives "I" then "."; longer ones keep their
            // period and the period is lexed again (reduplication).
            let period = all - 1;
            if matched.chars().count() == 2 {
                (Output::Token(matched[..period].to_string()), period)
            } else {
                (Output::Token(matched.to_string()), period)
            }
        }
        Action::Abbrev1 => (Output::Token(matched.to_string()), all - 1),
    }
}

fn byte_len_without_last_chars(s: &str, chars: usize) -> usize {
    s.char_indices().rev().nth(chars.saturating_sub(1)).map_or(0, |(i, _)| i)
}

fn replace_ignore_ascii_case(s: &str, from: &str, to: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut i = 0;
    while i < s.len() {
        if s[i..].len() >= from.len()
            && s.is_char_boundary(i + from.len())
            && s[i..i + from.len()].eq_ignore_ascii_case(from)
        {
            out.push_str(to);
            i += from.len();
        } else {
            let c = s[i..].chars().next().unwrap_or(' ');
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

fn parentheses(s: &str) -> String {
    s.replace('(', "-LRB-").replace(')', "-RRB-")
}

fn currency(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '\u{a2}' => "cents".to_string(),
            '\u{a3}' => "#".to_string(),
            '\u{80}' | '\u{a4}' | '\u{20a0}' | '\u{20ac}' => "$".to_string(),
            other => other.to_string(),
        })
        .collect()
}

fn fraction(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '\u{bc}' => "1/4".to_string(),
            '\u{bd}' => "1/2".to_string(),
            '\u{be}' => "3/4".to_string(),
            '\u{2153}' => "1/3".to_string(),
            '\u{2154}' => "2/3".to_string(),
            other => other.to_string(),
        })
        .collect()
}

/// Replaces, left to right, the first alternative that matches at each
/// position (Java `Matcher.replaceAll` with an alternation).
fn replace_alternatives(s: &str, alternatives: &[&str], to: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    'outer: while !rest.is_empty() {
        for alt in alternatives {
            if let Some(after) = rest.strip_prefix(alt) {
                out.push_str(to);
                rest = after;
                continue 'outer;
            }
        }
        let c = rest.chars().next().unwrap_or(' ');
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

fn replace_chars(s: &str, chars: &[char], to: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if chars.contains(&c) {
            out.push_str(to);
        } else {
            out.push(c);
        }
    }
    out
}

/// PTBLexer `latexQuotes`: straight quotes become `` ` ``/`` `` `` when the
/// quote probably opens, `'`/`''` otherwise; curly and CP1252 quotes are
/// mapped by their direction.
fn latex_quotes(tok: &str, probably_left: bool) -> String {
    let (single, double) = if probably_left { ("`", "``") } else { ("'", "''") };
    let mut s = replace_alternatives(tok, &["&apos;", "'"], single);
    s = replace_alternatives(&s, &["\"", "''", "'`", "`'", "&quot;"], double);
    s = replace_chars(&s, &['\u{82}', '\u{8b}', '\u{91}', '\u{2018}', '\u{201a}', '\u{201b}', '\u{2039}'], "`");
    s = replace_chars(&s, &['\u{92}', '\u{9b}', '\u{b4}', '\u{2019}', '\u{203a}'], "'");
    s = replace_alternatives(&s, &["\u{84}", "\u{93}", "\u{201c}", "\u{201e}", "\u{ab}", "\u{91}'", "\u{2018}'"], "``");
    replace_alternatives(&s, &["\u{94}", "\u{201d}", "\u{bb}", "\u{92}'", "\u{2019}'"], "''")
}

//! A small JFlex-style scanner: at every position each rule is tried
//! anchored, the longest match wins (trailing context counts towards the
//! length, as in JFlex), and ties go to the rule listed first.
//!
//! Rules are regular expressions compiled to lazy DFAs with
//! `MatchKind::All`, so that every end position of a match is seen; this is
//! what gives POSIX longest-match semantics instead of the leftmost-first
//! semantics of ordinary regex engines.

use regex_automata::{
    hybrid::dfa::{Cache, DFA},
    nfa::thompson,
    util::syntax,
    Anchored, Input, MatchKind,
};

/// One compiled lexer rule: `head` is the token text, `trail` an optional
/// JFlex trailing context (`head/trail`) that must follow but is not consumed.
pub(crate) struct Rule<A> {
    head: DFA,
    trail: Option<DFA>,
    pub(crate) action: A,
}

/// The per-call mutable state of a rule set (one DFA cache per regex).
pub(crate) struct Caches {
    head: Vec<Cache>,
    trail: Vec<Option<Cache>>,
}

/// The winner at one position.
pub(crate) struct Lexeme<'r, A> {
    /// Byte length of the token text (trailing context excluded).
    pub(crate) len: usize,
    pub(crate) action: &'r A,
}

fn compile(pattern: &str) -> Result<DFA, String> {
    DFA::builder()
        .configure(DFA::config().match_kind(MatchKind::All).minimum_cache_clear_count(None).cache_capacity(8 << 20))
        .syntax(syntax::Config::new().unicode(true).utf8(true))
        .thompson(thompson::Config::new().utf8(true))
        .build(pattern)
        .map_err(|e| format!("bad lexer pattern {pattern:?}: {e}"))
}

impl<A> Rule<A> {
    pub(crate) fn new(head: &str, trail: Option<&str>, action: A) -> Result<Self, String> {
        Ok(Rule { head: compile(head)?, trail: trail.map(compile).transpose()?, action })
    }
}

/// All end offsets (ascending) of anchored matches of `dfa` starting at `at`.
fn match_ends(dfa: &DFA, cache: &mut Cache, hay: &[u8], at: usize, ends: &mut Vec<usize>) {
    ends.clear();
    let input = Input::new(hay).range(at..).anchored(Anchored::Yes);
    // The cache never gives up (minimum_cache_clear_count(None)) and the
    // patterns have no look-around that could make the DFA quit, so these
    // calls cannot fail; a failure would only mean "no match here".
    let Ok(mut sid) = dfa.start_state_forward(cache, &input) else { return };
    for (i, &byte) in hay.iter().enumerate().skip(at) {
        let Ok(next) = dfa.next_state(cache, sid, byte) else { return };
        sid = next;
        if sid.is_tagged() {
            if sid.is_match() {
                // Match states are delayed by one byte: the match ended before `i`.
                ends.push(i);
            } else if sid.is_dead() || sid.is_quit() {
                return;
            }
        }
    }
    if let Ok(eoi) = dfa.next_eoi_state(cache, sid) {
        if eoi.is_match() {
            ends.push(hay.len());
        }
    }
}

pub(crate) fn caches<A>(rules: &[Rule<A>]) -> Caches {
    Caches {
        head: rules.iter().map(|r| r.head.create_cache()).collect(),
        trail: rules.iter().map(|r| r.trail.as_ref().map(DFA::create_cache)).collect(),
    }
}

/// The JFlex winner at byte offset `at`, or `None` when no rule matches
/// a non-empty token there.
pub(crate) fn longest<'r, A>(
    rules: &'r [Rule<A>],
    caches: &mut Caches,
    hay: &[u8],
    at: usize,
) -> Option<Lexeme<'r, A>> {
    let mut head_ends = Vec::new();
    let mut trail_ends = Vec::new();
    // (total matched length, token length, rule index)
    let mut best: Option<(usize, usize, usize)> = None;
    for (index, rule) in rules.iter().enumerate() {
        match_ends(&rule.head, &mut caches.head[index], hay, at, &mut head_ends);
        let mut candidate: Option<(usize, usize)> = None;
        for &end in head_ends.iter().filter(|&&e| e > at) {
            let total = match (&rule.trail, &mut caches.trail[index]) {
                (Some(trail), Some(cache)) => {
                    match_ends(trail, cache, hay, end, &mut trail_ends);
                    match trail_ends.last() {
                        Some(&t) if t > end => t,
                        _ => continue,
                    }
                }
                _ => end,
            };
            // Prefer the longest total; among equal totals the longest token.
            if candidate.is_none_or(|(t, _)| total >= t) {
                candidate = Some((total, end));
            }
        }
        if let Some((total, end)) = candidate {
            if best.is_none_or(|(t, _, _)| total > t) {
                best = Some((total, end, index));
            }
        }
    }
    best.map(|(_, end, index)| Lexeme { len: end - at, action: &rules[index].action })
}

//! A coarse classification of action texts, for the histogram of `memory info`.
//!
//! Rules (first match wins) on the lower-cased words of the action:
//! reverse (`revers*`, `back*`), turn left / turn right (`turn*` with `left` / `right`),
//! lane change (`lane*`, `merg*`), slow down (`slow*`, `decelerat*`, `brak*`),
//! stop (`stop*`, `stationary`, `park*`, `standstill`), accelerate (`accelerat*`,
//! `speed*` with `up`, `faster`), drive (`driv*`, `mov*`, `go*`, `proceed*`, `forward`,
//! `cruis*`, `continu*`, `straight`), otherwise other.

use crate::tfidf::tokenize;

pub fn classify(action: &str) -> &'static str {
    let words = tokenize(action);
    let has = |prefix: &str| words.iter().any(|w| w.starts_with(prefix));
    let has_word = |word: &str| words.iter().any(|w| w == word);
    if has("revers") || has("back") {
        "reverse"
    } else if has("turn") && has_word("left") {
        "turn left"
    } else if has("turn") && has_word("right") {
        "turn right"
    } else if has("lane") || has("merg") {
        "lane change"
    } else if has("slow") || has("decelerat") || has("brak") {
        "slow down"
    } else if has("stop") || has_word("stationary") || has("park") || has_word("standstill") {
        "stop"
    } else if has("accelerat") || (has("speed") && has_word("up")) || has_word("faster") {
        "accelerate"
    } else if ["driv", "mov", "go", "proceed", "forward", "cruis", "continu", "straight"].iter().any(|p| has(p)) {
        "drive"
    } else {
        "other"
    }
}

#[cfg(test)]
mod tests {
    use super::classify;

    #[test]
    fn typical_bddx_actions() {
        assert_eq!(classify("The car slows to a stop"), "slow down");
        assert_eq!(classify("The car is stopped"), "stop");
        assert_eq!(classify("The car turns left"), "turn left");
        assert_eq!(classify("The car merges into the right lane"), "lane change");
        assert_eq!(classify("The car accelerates"), "accelerate");
        assert_eq!(classify("The car is driving forward"), "drive");
        assert_eq!(classify("The car honks"), "other");
    }
}

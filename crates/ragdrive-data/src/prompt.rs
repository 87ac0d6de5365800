//! RA-ICL conversation text, character for character as RAG-Driver builds it
//! (docs/prompt.md; RAG-Driver `video_process/create_bddx_json.py`,
//! `retrieval/vpath_info_match.py` and `llava/conversation.py`, mode "driving").
//!
//! Conversation template: separator style TWO with `sep = " "`, `sep2 = "</s>"`, roles
//! `USER`/`ASSISTANT`. `get_prompt` writes `system + sep`, then for message i
//! `role + ": " + message + [sep, sep2][i % 2]`, and for the final empty assistant
//! message `role + ":"`. With three questions that gives
//! `{system} USER: {q1} ASSISTANT: {a1}</s>USER: {q2} ASSISTANT: {a2}</s>USER: {q3} ASSISTANT:`.
//!
//! First user message:
//! - no retrieval (k = 0): `{context}\n{q1}`;
//! - k examples: `{icl}\n{context}\n{q1}`, `{icl}` = the header, then for each example
//!   `Experience {i}:{sample}\n`, then 60 `*`. `{sample}` is the example's own
//!   `Human: {context_i}\n{q1}\nAssistant: {action_i}\n\nHuman: {q2}\nAssistant: {justification_i}\n\n`
//!   (`format_conversation_as_qa`, which skips the control-signal turn).
//!
//! Videos appear as `<video>` markers in the order example 0, example 1, ..., query.
//! The markers and special tokens that shape the prompt are
//! [`ragdrive_core::prompt_markers`]; an example's action or justification holding one
//! would change the prompt's structure, so [`Conversation::try_new`] refuses it.
//!
//! Numbers: each series is printed as Python's `str()` of the list of the first 7 values
//! rounded with `round(x, 2)`; the control answer `Speed: {speed} Course: {course}` prints
//! the 8th values the same way (RAG-Driver formats `speed[-1]` of the already rounded
//! list), e.g. `Speed: 1.42 Course: -0.11`.
//!
//! KV-cache note: the original evaluation re-encoded the whole prompt for each question
//! and stored each answer as decoded *with* the generated `</s>`, so its prompts for
//! turns 2 and 3 held `{a1}</s></s>USER: ...`. A scheduler that keeps the generated EOS
//! token in its cache and appends [`Conversation::turn_prefix`] reproduces exactly that
//! token stream; [`Conversation::full_text`] gives the training layout (one `</s>`).

use crate::pyfmt::{py_float_repr, py_round2, py_rounded_list};
use ragdrive_core::prompt_markers::{self, check_prompt_text};
use ragdrive_core::signals::{Signals, OBSERVED_LEN};
use std::fmt;

/// System text of conversation mode "driving".
pub const SYSTEM: &str = "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. The assistant gives helpful, detailed, and polite answers to the user's questions including driving action justification and control signal.";
/// The video placeholder that the engine replaces by a video's projected features.
pub const VIDEO_MARKER: &str = prompt_markers::VIDEO;
/// The three questions, verbatim (including the original grammar).
pub const QUESTIONS: [&str; 3] = [
    "What is the action of ego car?",
    "Why does the ego car doing this?",
    "Predict the control signal for next frame.",
];
/// Number of question/answer turns in one conversation.
pub const NUM_TURNS: usize = QUESTIONS.len();

const USER: &str = "USER";
const ASSISTANT: &str = "ASSISTANT";
const SEP: &str = " ";
const SEP2: &str = prompt_markers::EOS;

/// How the retrieved examples are introduced. The public RAG-Driver code has two
/// versions; the default is the later one, which docs/prompt.md documents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IclTemplate {
    /// `Here are also some historical driving experience and corresponding question
    /// answering for your reference:` + `Experience {i}:{sample}\n` per example.
    #[default]
    Experience,
    /// The earlier code: `Here are also some historical driving experience for your
    /// reference:` + `{i}:{sample}\n` per example.
    Numbered,
}

impl IclTemplate {
    fn header(self) -> &'static str {
        match self {
            IclTemplate::Experience => "Here are also some historical driving experience and corresponding question answering for your reference:",
            IclTemplate::Numbered => "Here are also some historical driving experience for your reference:",
        }
    }

    fn label(self, index: usize) -> String {
        match self {
            IclTemplate::Experience => format!("Experience {index}:"),
            IclTemplate::Numbered => format!("{index}:"),
        }
    }
}

/// One retrieved example: its signals and its human answers.
#[derive(Debug, Clone, Copy)]
pub struct IclExample<'a> {
    pub signals: &'a Signals,
    pub action: &'a str,
    pub justification: &'a str,
}

/// The context paragraph of a clip (with its `<video>` marker and the first 7 values of
/// each series): `The current video records driving scenario: <video>\n Control Signal
/// until current Frame Sequence is: Speed: [..]\n Curvature: [..]\n Acceleration: [..]\n Course: [..]`.
pub fn clip_context(signals: &Signals) -> String {
    let list = |s: &[f64; 8]| py_rounded_list(&s[..OBSERVED_LEN]);
    format!(
        "The current video records driving scenario: {VIDEO_MARKER}\n Control Signal until current Frame Sequence is: Speed: {}\n Curvature: {}\n Acceleration: {}\n Course: {}",
        list(&signals.speed),
        list(&signals.curvature),
        list(&signals.acceleration),
        list(&signals.course),
    )
}

/// The ground-truth control answer: `Speed: {8th speed} Course: {8th course}`, both
/// rounded to 2 decimals and printed like Python floats.
pub fn control_answer(signals: &Signals) -> String {
    format!(
        "Speed: {} Course: {}",
        py_float_repr(py_round2(signals.target_speed())),
        py_float_repr(py_round2(signals.target_course()))
    )
}

/// An example as `format_conversation_as_qa` writes it (action and justification turns).
fn example_sample(example: &IclExample) -> String {
    format!(
        "Human: {}\n{}\nAssistant: {}\n\nHuman: {}\nAssistant: {}\n\n",
        clip_context(example.signals),
        QUESTIONS[0],
        example.action,
        QUESTIONS[1],
        example.justification
    )
}

/// An example text that cannot go into a prompt: it holds a reserved marker.
#[derive(Debug, Clone, PartialEq)]
pub struct PromptTextError {
    /// Position of the example among the retrieved ones.
    pub example: usize,
    /// `action` or `justification`.
    pub field: &'static str,
    /// What is wrong and the fix.
    pub problem: String,
}

impl fmt::Display for PromptTextError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "retrieved example {}: field `{}` {}", self.example, self.field, self.problem)
    }
}

impl std::error::Error for PromptTextError {}

/// The three-turn RA-ICL conversation of one query.
#[derive(Debug, Clone, PartialEq)]
pub struct Conversation {
    user_messages: [String; NUM_TURNS],
    num_videos: usize,
}

impl Conversation {
    /// Conversation for `query` with the retrieved `examples` (empty = no retrieval),
    /// using the default [`IclTemplate`]; refuses an example text that holds a reserved
    /// marker ([`ragdrive_core::prompt_markers`]).
    pub fn try_new(query: &Signals, examples: &[IclExample]) -> Result<Self, PromptTextError> {
        Self::try_with_template(query, examples, IclTemplate::default())
    }

    /// [`Conversation::try_new`] with an explicit [`IclTemplate`].
    pub fn try_with_template(
        query: &Signals,
        examples: &[IclExample],
        template: IclTemplate,
    ) -> Result<Self, PromptTextError> {
        for (example, e) in examples.iter().enumerate() {
            for (field, text) in [("action", e.action), ("justification", e.justification)] {
                if let Some(problem) = check_prompt_text(text) {
                    return Err(PromptTextError { example, field, problem });
                }
            }
        }
        Ok(Self::with_template(query, examples, template))
    }

    /// The conversation text itself; callers go through the checks above.
    fn with_template(query: &Signals, examples: &[IclExample], template: IclTemplate) -> Self {
        let context = clip_context(query);
        let first = if examples.is_empty() {
            format!("{context}\n{}", QUESTIONS[0])
        } else {
            let mut icl = template.header().to_string();
            for (i, example) in examples.iter().enumerate() {
                icl.push_str(&template.label(i));
                icl.push_str(&example_sample(example));
                icl.push('\n');
            }
            icl.push_str(&"*".repeat(60));
            format!("{icl}\n{context}\n{}", QUESTIONS[0])
        };
        Conversation {
            user_messages: [first, QUESTIONS[1].to_string(), QUESTIONS[2].to_string()],
            num_videos: examples.len() + 1,
        }
    }

    /// Number of `<video>` markers: one per example, then the query's.
    pub fn num_videos(&self) -> usize {
        self.num_videos
    }

    /// The user message of `turn` (0, 1 or 2).
    pub fn user_message(&self, turn: usize) -> &str {
        &self.user_messages[turn]
    }

    /// Text to append before generating answer `turn`, given that everything before it
    /// (previous prefixes and answers) is already encoded:
    /// - turn 0: `{system} USER: {first message} ASSISTANT:`
    /// - turn t > 0: `</s>USER: {q_t} ASSISTANT:`
    ///
    /// Panics if `turn >= NUM_TURNS` (a programming error, not user input).
    pub fn turn_prefix(&self, turn: usize) -> String {
        assert!(turn < NUM_TURNS, "turn {turn} out of range 0..{NUM_TURNS}");
        let open = format!("{USER}: {}{SEP}{ASSISTANT}:", self.user_messages[turn]);
        if turn == 0 {
            format!("{SYSTEM}{SEP}{open}")
        } else {
            format!("{SEP2}{open}")
        }
    }

    /// Text to append for turn `turn` > 0 when the previous answer's generated `</s>` is
    /// already in the KV cache: `USER: {q_t} ASSISTANT:`. The cache then holds exactly the
    /// training layout of [`Conversation::full_text`] (one `</s>` per answer), which is what
    /// ragdrive's scheduler does; appending [`Conversation::turn_prefix`] instead reproduces
    /// the original evaluation's `</s></s>` (see the module doc).
    ///
    /// Panics if `turn` is 0 or `>= NUM_TURNS` (a programming error).
    pub fn turn_text_after_eos(&self, turn: usize) -> String {
        assert!((1..NUM_TURNS).contains(&turn), "turn {turn} out of range 1..{NUM_TURNS}");
        format!("{USER}: {}{SEP}{ASSISTANT}:", self.user_messages[turn])
    }

    /// The whole conversation as `get_prompt` writes it after `answers` (at most 3):
    /// with fewer than 3 answers it ends with the next open `ASSISTANT:`, with 3 it ends
    /// with `{a3}</s>`.
    ///
    /// Panics if more than `NUM_TURNS` answers are given (a programming error).
    pub fn full_text(&self, answers: &[&str]) -> String {
        assert!(answers.len() <= NUM_TURNS, "{} answers for {NUM_TURNS} turns", answers.len());
        let mut text = format!("{SYSTEM}{SEP}");
        for (turn, user) in self.user_messages.iter().enumerate() {
            text.push_str(&format!("{USER}: {user}{SEP}"));
            match answers.get(turn) {
                Some(answer) => text.push_str(&format!("{ASSISTANT}: {answer}{SEP2}")),
                None => {
                    text.push_str(&format!("{ASSISTANT}:"));
                    break;
                }
            }
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn query() -> Signals {
        Signals {
            speed: [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42, 1.5],
            curvature: [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03, 0.031],
            acceleration: [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0, 1.2],
            course: [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11, -0.004],
        }
    }

    fn example_signals() -> Signals {
        Signals {
            speed: [8.72, 8.84, 8.96, 9.08, 9.2, 9.32, 9.44, 9.5],
            curvature: [-0.02, -0.02, -0.02, -0.01, -0.01, -0.01, -0.004, 0.0],
            acceleration: [1.03, 1.02, 1.01, 0.99, 0.98, 0.97, 0.95, 0.9],
            course: [0.0, 0.06, 0.06, 0.06, 0.06, 0.06, 0.06, 0.0],
        }
    }

    /// Written by hand from docs/prompt.md.
    #[test]
    fn no_retrieval_prompt_is_exact() {
        let conv = Conversation::try_new(&query(), &[]).unwrap();
        let expected_turn0 = "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. The assistant gives helpful, detailed, and polite answers to the user's questions including driving action justification and control signal. USER: The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42]\n Curvature: [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03]\n Acceleration: [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0]\n Course: [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11]\nWhat is the action of ego car? ASSISTANT:";
        assert_eq!(conv.turn_prefix(0), expected_turn0);
        assert_eq!(conv.turn_prefix(1), "</s>USER: Why does the ego car doing this? ASSISTANT:");
        assert_eq!(conv.turn_prefix(2), "</s>USER: Predict the control signal for next frame. ASSISTANT:");
        assert_eq!(conv.turn_text_after_eos(1), "USER: Why does the ego car doing this? ASSISTANT:");
        assert_eq!(conv.num_videos(), 1);
        assert_eq!(conv.full_text(&[]), expected_turn0);
        let full =
            conv.full_text(&["The car comes to a quick stop", "because of a stop sign.", "Speed: 1.5 Course: -0.0"]);
        assert_eq!(
            full,
            format!("{expected_turn0} The car comes to a quick stop</s>USER: Why does the ego car doing this? ASSISTANT: because of a stop sign.</s>USER: Predict the control signal for next frame. ASSISTANT: Speed: 1.5 Course: -0.0</s>")
        );
        assert_eq!(control_answer(&query()), "Speed: 1.5 Course: -0.0");
    }

    /// Written by hand from docs/prompt.md.
    #[test]
    fn two_example_prompt_is_exact() {
        let ex = example_signals();
        let examples = [
            IclExample {
                signals: &ex,
                action: "The car straightens its path",
                justification: "because it has completed the turn",
            },
            IclExample {
                signals: &ex,
                action: "The car accelerates",
                justification: "because traffic is moving forward.",
            },
        ];
        let conv = Conversation::try_new(&query(), &examples).unwrap();
        let ex_ctx = "The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [8.72, 8.84, 8.96, 9.08, 9.2, 9.32, 9.44]\n Curvature: [-0.02, -0.02, -0.02, -0.01, -0.01, -0.01, -0.0]\n Acceleration: [1.03, 1.02, 1.01, 0.99, 0.98, 0.97, 0.95]\n Course: [0.0, 0.06, 0.06, 0.06, 0.06, 0.06, 0.06]";
        let q_ctx = "The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42]\n Curvature: [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03]\n Acceleration: [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0]\n Course: [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11]";
        let expected_first = format!(
            "Here are also some historical driving experience and corresponding question answering for your reference:\
Experience 0:Human: {ex_ctx}\nWhat is the action of ego car?\nAssistant: The car straightens its path\n\nHuman: Why does the ego car doing this?\nAssistant: because it has completed the turn\n\n\n\
Experience 1:Human: {ex_ctx}\nWhat is the action of ego car?\nAssistant: The car accelerates\n\nHuman: Why does the ego car doing this?\nAssistant: because traffic is moving forward.\n\n\n\
************************************************************\n{q_ctx}\nWhat is the action of ego car?"
        );
        assert_eq!(conv.user_message(0), expected_first);
        assert_eq!(conv.turn_prefix(0), format!("{SYSTEM} USER: {expected_first} ASSISTANT:"));
        assert_eq!(conv.num_videos(), 3);
        assert_eq!(conv.turn_prefix(0).matches(VIDEO_MARKER).count(), 3);
        // Concatenating prefixes and answers gives the full text.
        let answers = ["a1", "a2", "Speed: 1.5 Course: -0.0"];
        let mut streamed = String::new();
        for (turn, answer) in answers.iter().enumerate() {
            streamed.push_str(&conv.turn_prefix(turn));
            streamed.push(' ');
            streamed.push_str(answer);
        }
        streamed.push_str("</s>");
        assert_eq!(streamed, conv.full_text(&answers));
    }

    #[test]
    fn example_texts_with_reserved_markers_are_refused() {
        let ex = example_signals();
        let good = IclExample { signals: &ex, action: "The car stops", justification: "for a red light" };
        let conv = Conversation::try_new(&query(), &[good]).unwrap();
        assert_eq!(conv, Conversation::try_new(&query(), &[good]).unwrap());
        for marker in prompt_markers::FORBIDDEN {
            let text = format!("it {marker} stops");
            let bad = IclExample { justification: &text, ..good };
            let err = Conversation::try_new(&query(), &[good, bad]).unwrap_err();
            assert_eq!((err.example, err.field), (1, "justification"));
            assert!(err.to_string().contains(marker), "{err}");
            let bad = IclExample { action: &text, ..good };
            let err = Conversation::try_with_template(&query(), &[bad], IclTemplate::Numbered).unwrap_err();
            assert_eq!((err.example, err.field), (0, "action"));
        }
    }

    #[test]
    fn numbered_template_uses_the_older_header() {
        let ex = example_signals();
        let examples = [IclExample { signals: &ex, action: "a", justification: "j" }];
        let conv = Conversation::with_template(&query(), &examples, IclTemplate::Numbered);
        assert!(conv.user_message(0).starts_with(
            "Here are also some historical driving experience for your reference:0:Human: The current video"
        ));
    }
}

"""RA-ICL conversation text: a Python port of crates/ragdrive-data/src/prompt.rs.

`python prompt.py` runs `self_test()`, which asserts the hand-written expected strings of
prompt.rs's tests (copied verbatim below). train.py runs it too before anything else.
"""

SYSTEM = (
    "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. "
    "The assistant gives helpful, detailed, and polite answers to the user's questions including driving "
    "action justification and control signal."
)
VIDEO_MARKER = "<video>"
QUESTIONS = [
    "What is the action of ego car?",
    "Why does the ego car doing this?",
    "Predict the control signal for next frame.",
]
ICL_HEADER = "Here are also some historical driving experience and corresponding question answering for your reference:"
SEP = " "
SEP2 = "</s>"
OBSERVED = 7
SERIES = ("speed", "curvature", "acceleration", "course")


def rounded_list(values):
    """Python's str() of [round(v, 2) for v in values[:7]] (prompt.rs py_rounded_list)."""
    return str([round(float(v), 2) for v in values[:OBSERVED]])


def clip_context(signals):
    return (
        f"The current video records driving scenario: {VIDEO_MARKER}\n Control Signal until current Frame Sequence is: "
        f"Speed: {rounded_list(signals['speed'])}\n Curvature: {rounded_list(signals['curvature'])}\n "
        f"Acceleration: {rounded_list(signals['acceleration'])}\n Course: {rounded_list(signals['course'])}"
    )


def control_answer(signals):
    """`Speed: {8th speed} Course: {8th course}`, round(x, 2) printed as Python floats."""
    return f"Speed: {round(float(signals['speed'][7]), 2)} Course: {round(float(signals['course'][7]), 2)}"


def example_sample(signals, action, justification):
    return (
        f"Human: {clip_context(signals)}\n{QUESTIONS[0]}\nAssistant: {action}\n\n"
        f"Human: {QUESTIONS[1]}\nAssistant: {justification}\n\n"
    )


class Conversation:
    """Three-turn conversation of a query; `examples` = [(signals, action, justification)]."""

    def __init__(self, query_signals, examples=()):
        context = clip_context(query_signals)
        if not examples:
            first = f"{context}\n{QUESTIONS[0]}"
        else:
            icl = ICL_HEADER
            for i, (sig, action, justification) in enumerate(examples):
                icl += f"Experience {i}:" + example_sample(sig, action, justification) + "\n"
            icl += "*" * 60
            first = f"{icl}\n{context}\n{QUESTIONS[0]}"
        self.user_messages = [first, QUESTIONS[1], QUESTIONS[2]]
        self.num_videos = len(examples) + 1

    def turn_prefix(self, turn):
        opened = f"USER: {self.user_messages[turn]}{SEP}ASSISTANT:"
        return f"{SYSTEM}{SEP}{opened}" if turn == 0 else f"{SEP2}{opened}"

    def full_text(self, answers):
        text = f"{SYSTEM}{SEP}"
        for turn, user in enumerate(self.user_messages):
            text += f"USER: {user}{SEP}"
            if turn < len(answers):
                text += f"ASSISTANT: {answers[turn]}{SEP2}"
            else:
                text += "ASSISTANT:"
                break
        return text


def self_test():
    """The expected strings of prompt.rs's tests (no_retrieval_prompt_is_exact,
    two_example_prompt_is_exact), verbatim."""
    query = {
        "speed": [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42, 1.5],
        "curvature": [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03, 0.031],
        "acceleration": [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0, 1.2],
        "course": [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11, -0.004],
    }
    ex = {
        "speed": [8.72, 8.84, 8.96, 9.08, 9.2, 9.32, 9.44, 9.5],
        "curvature": [-0.02, -0.02, -0.02, -0.01, -0.01, -0.01, -0.004, 0.0],
        "acceleration": [1.03, 1.02, 1.01, 0.99, 0.98, 0.97, 0.95, 0.9],
        "course": [0.0, 0.06, 0.06, 0.06, 0.06, 0.06, 0.06, 0.0],
    }
    conv = Conversation(query)
    expected_turn0 = "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. The assistant gives helpful, detailed, and polite answers to the user's questions including driving action justification and control signal. USER: The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42]\n Curvature: [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03]\n Acceleration: [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0]\n Course: [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11]\nWhat is the action of ego car? ASSISTANT:"
    assert conv.turn_prefix(0) == expected_turn0
    assert conv.turn_prefix(1) == "</s>USER: Why does the ego car doing this? ASSISTANT:"
    assert conv.turn_prefix(2) == "</s>USER: Predict the control signal for next frame. ASSISTANT:"
    assert conv.num_videos == 1
    assert conv.full_text([]) == expected_turn0
    full = conv.full_text(["The car comes to a quick stop", "because of a stop sign.", "Speed: 1.5 Course: -0.0"])
    assert full == f"{expected_turn0} The car comes to a quick stop</s>USER: Why does the ego car doing this? ASSISTANT: because of a stop sign.</s>USER: Predict the control signal for next frame. ASSISTANT: Speed: 1.5 Course: -0.0</s>"
    assert control_answer(query) == "Speed: 1.5 Course: -0.0"

    examples = [
        (ex, "The car straightens its path", "because it has completed the turn"),
        (ex, "The car accelerates", "because traffic is moving forward."),
    ]
    conv = Conversation(query, examples)
    ex_ctx = "The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [8.72, 8.84, 8.96, 9.08, 9.2, 9.32, 9.44]\n Curvature: [-0.02, -0.02, -0.02, -0.01, -0.01, -0.01, -0.0]\n Acceleration: [1.03, 1.02, 1.01, 0.99, 0.98, 0.97, 0.95]\n Course: [0.0, 0.06, 0.06, 0.06, 0.06, 0.06, 0.06]"
    q_ctx = "The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42]\n Curvature: [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03]\n Acceleration: [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0]\n Course: [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11]"
    expected_first = (
        "Here are also some historical driving experience and corresponding question answering for your reference:"
        f"Experience 0:Human: {ex_ctx}\nWhat is the action of ego car?\nAssistant: The car straightens its path\n\nHuman: Why does the ego car doing this?\nAssistant: because it has completed the turn\n\n\n"
        f"Experience 1:Human: {ex_ctx}\nWhat is the action of ego car?\nAssistant: The car accelerates\n\nHuman: Why does the ego car doing this?\nAssistant: because traffic is moving forward.\n\n\n"
        f"************************************************************\n{q_ctx}\nWhat is the action of ego car?"
    )
    assert conv.user_messages[0] == expected_first
    assert conv.turn_prefix(0) == f"{SYSTEM} USER: {expected_first} ASSISTANT:"
    assert conv.num_videos == 3
    assert conv.turn_prefix(0).count(VIDEO_MARKER) == 3
    answers = ["a1", "a2", "Speed: 1.5 Course: -0.0"]
    streamed = "".join(conv.turn_prefix(t) + " " + a for t, a in enumerate(answers)) + "</s>"
    assert streamed == conv.full_text(answers)


if __name__ == "__main__":
    self_test()
    print("prompt.py: prompt.rs expected strings reproduced")

"""Regenerate the LLM reference fixtures: `python tools/fixtures_llm/generate.py [llama|video_llava]...`
(no argument: both). Deterministic; CPU only."""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

PARTS = ["llama", "video_llava"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("parts", nargs="*", metavar="PART", help=f"one of {PARTS}; default: all")
    args = parser.parse_args()
    unknown = sorted(set(args.parts) - set(PARTS))
    if unknown:
        parser.error(f"unknown part(s) {unknown}; choose from {PARTS}")
    torch.set_num_threads(1)  # bitwise-stable CPU reductions across machines with different core counts
    for part in args.parts or PARTS:
        if part == "llama":
            import llama_fixtures

            llama_fixtures.generate_all()
        else:
            import video_llava_fixtures

            video_llava_fixtures.generate_all()
        print(f"{part}: done")


if __name__ == "__main__":
    main()

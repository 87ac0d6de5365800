"""Reference outputs shared by the LLaMA and Video-LLaVA generators: prompt logits and a
greedy continuation whose every step is checked against a cache-free recompute."""

import torch

from fixture_io import greedy_margins

BOS, EOS, PAD = 1, 2, 0
# A reference is only usable when every greedy step wins by at least this logit margin (so
# an f16/bf16 engine cannot flip a token on a near-tie), EOS is never produced (so the
# length is fixed), and the continuation is not a degenerate repeat (a weak KV-cache test).
MIN_GREEDY_MARGIN = 0.05
MIN_DISTINCT_GREEDY = 8


class UnusablePrompt(Exception):
    """The greedy continuation hits EOS, a near-tie or a degenerate repeat; try another input."""


@torch.no_grad()
def compute_reference(model, ids: torch.Tensor, max_new_tokens: int, **extra_inputs) -> dict:
    """`logits` [n, vocab] f32 for the 1-D prompt `ids`, `greedy` [max_new_tokens] from
    generate(do_sample=False), and `greedy_margins` (top1 - top2 per step) from a cache-free
    full recompute that must pick the same tokens. `extra_inputs` (e.g. pixel_values_videos)
    go to every forward call."""
    model.eval()
    logits = model(input_ids=ids[None], **extra_inputs).logits[0].float()
    generated = model.generate(
        ids[None], attention_mask=torch.ones_like(ids)[None], do_sample=False,
        max_new_tokens=max_new_tokens, eos_token_id=EOS, pad_token_id=PAD, **extra_inputs,
    )[0, ids.numel():]
    if generated.numel() != max_new_tokens or (generated == EOS).any():
        raise UnusablePrompt(f"greedy produced EOS: {generated.tolist()}")
    sequence, margins = ids.clone(), []
    for step in range(max_new_tokens):
        last = model(input_ids=sequence[None], **extra_inputs).logits[0, -1].float()
        if int(last.argmax()) != int(generated[step]):
            raise RuntimeError(f"cache-free recompute disagrees with generate() at step {step}")
        margins.append(greedy_margins(last))
        sequence = torch.cat([sequence, generated[step : step + 1]])
    if min(margins) < MIN_GREEDY_MARGIN:
        raise UnusablePrompt(f"greedy margin {float(min(margins)):.4f} below {MIN_GREEDY_MARGIN}")
    if len(set(generated.tolist())) < MIN_DISTINCT_GREEDY:
        raise UnusablePrompt(f"greedy continuation too repetitive: {generated.tolist()}")
    return {"logits": logits, "greedy": generated.to(torch.int64), "greedy_margins": torch.stack(margins)}


def usability_rule() -> str:
    return (f"every greedy step wins by >= {MIN_GREEDY_MARGIN} logits, no EOS ({EOS}) is produced, "
            f">= {MIN_DISTINCT_GREEDY} distinct tokens")

"""Inputs shared by several test modules (not a test module itself)."""

TINY = """
configs = ["paper-transition"]
methods = ["q", "cbc_q"]
trials = 2

[set]
"bounds.data" = "sampled"
"bounds.episodes" = 20
"learning.episodes" = 30

[grid]
"scenario.gamma" = [0.9, 0.95]

[[linked]]
name = "wind"
values = [0.5, 1.0]
[linked.keys]
"scenario.slips[0].success_probability" = [[0.85, 0.525], [0.7, 0.05]]
"scenario.slips[1].success_probability" = [[0.7, 0.9], [0.4, 0.8]]
"""


def assert_readable_plot(path, *, min_size=(300, 200)) -> None:
    """``path`` opens as a PNG picture at least ``min_size`` pixels, with more than one colour in it (something drawn)."""
    import numpy as np
    from PIL import Image

    with Image.open(path) as img:
        assert img.format == "PNG", f"{path}: {img.format}"
        assert img.size[0] >= min_size[0] and img.size[1] >= min_size[1], f"{path}: {img.size}"
        pixels = np.asarray(img.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 2, f"{path}: a blank picture"


def renames_into(monkeypatch) -> list:
    """The targets of every ``os.replace`` from now on (the atomic writers' final rename), to show that a file was
    written whole and then renamed, not written in place."""
    import os
    from pathlib import Path

    seen, real = [], os.replace

    def spy(src, dst, *args, **kwargs):
        seen.append(Path(dst))
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", spy)
    return seen


def steps_to_truncation(env, action, cap: int = 10_000) -> int | None:
    """Steps from ``reset(seed=0)`` until ``truncated`` with one action repeated (never reaching a goal), or None by ``cap``."""
    env.reset(seed=0)
    for t in range(1, cap + 1):
        _, _, term, trunc, _ = env.step(action)
        assert not term
        if trunc:
            return t
    return None

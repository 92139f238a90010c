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

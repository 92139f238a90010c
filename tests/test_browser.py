"""A recording in a real browser: served by ``rerun FILE --web-viewer``, opened in headless Chromium, every panel
of the default blueprint showing content in the screenshot.

Needs Debian's ``chromium`` and the ``playwright`` package (``bash scripts/bootstrap.sh --test`` installs
both). Without them the test is skipped on a developer's machine and fails under CI (``CI=true``).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"


def _require(ok: bool, why: str) -> None:
    if not ok:
        (pytest.fail if IN_CI else pytest.skip)(f"{why} (bash scripts/bootstrap.sh --test installs it)")


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    """A tabular recording of two short trials per learner on the paper's reward scenario, and its layout."""
    from causalnav.experiments.recording import layout_for, record_tabular_run, tabular_demonstrations
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import MEASURE as _MEASURE
    from causalnav.experiments.trials import run_trials, stack_trials

    r = prepare(["paper-reward"], trials=2, episodes=200, seed=None)[0]
    specs = make_specs(r, r.learning.methods, trials=2, purpose=_MEASURE, out=None)
    results = run_trials(specs, workers=1, desc="browser test", show_progress=False)
    curves = {m: stack_trials([x for s, x in zip(specs, results) if s.method == m]) for m in r.learning.methods}
    sc = r.bounds.scenario
    demos = tabular_demonstrations(sc, r.bounds.policy, episode_length=50, rng=np.random.default_rng(0), episodes=8)
    path = record_tabular_run(tmp_path_factory.mktemp("rrd") / "reward.rrd", scenario=sc, bounds=r.bounds, curves=curves, demonstrations=demos)
    v_star = float(r.bounds.optimum.V[sc.start_state])
    return path, layout_for(sc.arena, curves, r.bounds, v_star, sc.start_state, camera=False)


def test_every_panel_of_the_default_view_shows_content_in_chromium(small_recording, tmp_path):
    from causalnav.experiments.browser import find_chromium, screenshot
    from causalnav.experiments.recording import panels

    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _require(False, "the playwright package is not installed")
    _require(find_chromium() is not None, "no Chromium binary (apt-get install chromium)")
    path, layout = small_recording
    png = tmp_path / "default-view.png"
    verdict = screenshot(path, png, layout, timeout=180.0)
    assert png.stat().st_size > 10_000
    assert set(verdict) == {p.name for p in panels(layout)}
    empty = {name: why for name, (ok, why) in verdict.items() if not ok}
    assert not empty, f"panels without content in {png}: {empty}"


def test_the_content_check_can_fail():
    """The check the browser test relies on: a blank or single-colour crop, or a plot with only its grid, has no content."""
    from causalnav.experiments.browser import region_has_content

    blank = np.full((100, 100, 3), 248, dtype=np.uint8)
    assert not region_has_content(blank, "spatial2d")[0] and not region_has_content(blank, "text")[0]
    grid = blank.copy()
    grid[::10] = 200
    grid[:, ::10] = 200  # an empty time-series panel: grey grid lines
    assert not region_has_content(grid, "timeseries")[0]
    curve = grid.copy()
    curve[np.arange(100), np.arange(100)] = (214, 39, 40)
    curve[np.arange(1, 100), np.arange(99)] = (214, 39, 40)
    curve[np.arange(99), np.arange(1, 100)] = (214, 39, 40)
    assert region_has_content(curve, "timeseries")[0]
    text = blank.copy()
    text[10:90:6, 10:80] = 30
    assert region_has_content(text, "text")[0]

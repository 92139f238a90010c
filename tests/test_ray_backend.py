"""The Ray backend gives the local backend's results number for number (a local Ray with 2 CPUs, started once here).

Under CI (``CI=true``) a missing ``ray`` is a failure, not a skip: the backend must be tested.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from tests_support import TINY

from causalnav.experiments.backends import Backend, run_tasks
from causalnav.experiments.reproduce import make_specs, prepare, reproduce
from causalnav.experiments.sweep import sweep
from causalnav.experiments.trials import MEASURE, run_trials

try:
    import ray
except ImportError:  # pragma: no cover - depends on the environment
    if os.environ.get("CI") == "true":
        raise ImportError("ray is not installed, and CI must test the Ray backend: "
                          "install causalnav[ray] (scripts/bootstrap.sh --test does)") from None
    pytest.skip("ray is not installed (pip install 'causalnav[ray]')", allow_module_level=True)


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    # Started once for the module (3-10 s); the runner uses a Ray it finds initialised and leaves it running.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield
    ray.shutdown()


def test_a_sweep_on_ray_equals_the_local_backend_exactly(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    quiet = lambda m: None  # noqa: E731
    local = sweep(path, out=tmp_path / "local", backend=Backend("local", workers=2), show_progress=False, log=quiet)
    on_ray = sweep(path, out=tmp_path / "ray", backend=Backend("ray", workers=2), show_progress=False, log=quiet)
    assert ray.is_initialized()  # the runner did not shut down a Ray it did not start
    assert local["rows"] == on_ray["rows"]
    assert (tmp_path / "local" / "results.csv").read_bytes() == (tmp_path / "ray" / "results.csv").read_bytes()
    assert len(local["rows"]) == 16


def test_results_from_ray_are_this_process_own_arrays():
    # Large results come back as views of Ray's shared object store, reused once the driver lets
    # go of them; the runner copies them, so they stay valid (and writable) after Ray is gone.
    (a, b) = run_tasks(np.ones, [200_000, 3], backend=Backend("ray", workers=2))  # a top-level function the workers can import
    assert a.flags.writeable and b.flags.writeable
    np.testing.assert_array_equal(a, np.ones(200_000))


def test_trials_on_ray_equal_local_trials_array_for_array():
    (run,) = prepare(["paper-reward"], trials=3, episodes=30, seed=None)
    specs = make_specs(run, ("q", "cbc_q", "ucb_q", "cb_ucb_q"), trials=3, purpose=MEASURE, out=None)
    local = run_trials(specs, workers=2, desc="", show_progress=False)
    on_ray = run_trials(specs, workers=2, desc="", show_progress=False, backend=Backend("ray", workers=2))
    assert len(local) == len(on_ray) == len(specs) > 0
    for a, b in zip(local, on_ray, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def test_reproduce_on_ray_writes_the_local_summary(tmp_path):
    quiet = lambda m: None  # noqa: E731
    kw = dict(trials=2, episodes=20, show_progress=False, log=quiet)
    reproduce(["paper-transition"], out=tmp_path / "local", workers=2, **kw)
    reproduce(["paper-transition"], out=tmp_path / "ray", workers=2, backend=Backend("ray", workers=2), **kw)
    assert json.loads((tmp_path / "local" / "summary.json").read_text()) == json.loads((tmp_path / "ray" / "summary.json").read_text())

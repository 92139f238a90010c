"""Rerun recordings read back with rerun's own reader: the entities, their timelines and which are static;
the pieces of the default view (readable ranges, layout, greedy-policy snapshots)."""

from __future__ import annotations

import numpy as np
import pytest
import rerun as rr  # a hard dependency: a broken install must fail the suite, not skip it


def read_entities(path) -> tuple[dict[str, set[str]], set[str], int]:
    """Entity path -> timelines seen, the static entities, and the number of blueprints in the file."""
    reader = rr.chunk.RrdReader(str(path))
    ents: dict[str, set[str]] = {}
    static: set[str] = set()
    for chunk in reader.stream():
        ents.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
        if chunk.is_static:
            static.add(chunk.entity_path)
    return ents, static, len(reader.blueprints())


def test_record_tabular_run_reads_back(tmp_path):
    from causalnav.experiments.bounds_stage import compute_bounds
    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.recording import record_tabular_run, tabular_demonstrations

    b = compute_bounds(load_run_config("paper-reward"))
    rng = np.random.default_rng(0)
    S = b.scenario.model.n_states
    curves = {m: {"values": rng.normal(size=(3, 20)), "policy_values": rng.normal(size=(3, 20)),
                  "policies": rng.integers(0, 4, size=(3, 5, S)), "policy_episodes": np.array([1, 5, 10, 15, 20])} for m in ("q", "cbc_q")}
    demos = tabular_demonstrations(b.scenario, b.policy, episode_length=30, rng=np.random.default_rng(1), episodes=6)
    path = record_tabular_run(tmp_path / "reward.rrd", scenario=b.scenario, bounds=b, curves=curves, demonstrations=demos)
    assert path.is_file() and not list(tmp_path.glob(".*.tmp"))
    ents, static, n_blueprints = read_entities(path)
    assert {"/arena/floor", "/arena/goals/red", "/arena/goals/green", "/bounds/value/cells", "/bounds/q/cells", "/context/about"} <= static
    contexts = {u for segs in demos.contexts for u in segs}
    assert {e for e in static if e.startswith("/demonstrator/")} == {f"/demonstrator/u_{u}" for u in contexts}
    assert ents["/curves/q_vs_cbc_q/q"] >= {"episode"} and "/curves/q_vs_cbc_q/V_star" in ents
    assert "episode" in ents["/policy/cbc_q"] and "/policy/cbc_q" not in static and "/policy_value/q" in ents
    assert n_blueprints == 1


def test_readable_range_clips_an_optimistic_start_and_keeps_the_rest():
    from causalnav.experiments.recording import readable_range

    E = 1000
    decay = np.exp(-np.arange(E) / 30.0)
    ucb = -2.0 + 90.0 * decay  # an optimistic start near r_max / (1 - gamma)
    causal = -2.0 + 0.5 * decay
    lo, hi, clipped = readable_range({"ucb_q": ucb, "cb_ucb_q": causal}, [-2.2, -3.0, 1.0])
    assert set(clipped) == {"ucb_q"} and clipped["ucb_q"][1] == pytest.approx(88.0)
    assert lo < -3.0 and 1.0 < hi < 3.0  # the bounds and both curves' settled parts can be read
    assert lo <= causal.min() and causal.max() <= hi


def test_panel_rects_tile_the_viewport():
    from causalnav.experiments.recording import panel_rects, panels, recording_layout

    for camera in (False, True):
        layout = recording_layout(methods=["q", "cbc_q", "ucb_q", "cb_ucb_q"], width=5, height=5, camera=camera,
                                  curve_titles={"q_vs_cbc_q": "a", "ucb_q_vs_cb_ucb_q": "b"})
        rects = panel_rects(layout)
        assert len(rects) == len(panels(layout)) == 11 + camera
        area = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rects.values())
        assert area == pytest.approx(1.0)
        assert all(0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0 for x0, y0, x1, y1 in rects.values())


def test_live_viewing_options():
    from causalnav.experiments.recording import LiveViewing

    assert LiveViewing.from_flags(False, None) is None
    assert LiveViewing(connect="9877").url() == "rerun+http://127.0.0.1:9877/proxy"  # from_flags also checks that a viewer listens
    assert LiveViewing.from_flags(True, None).url() == "rerun+http://127.0.0.1:9876/proxy"
    with pytest.raises(ValueError, match="exclusive"):
        LiveViewing(serve=True, connect="9876")


def test_serving_on_a_taken_port_is_one_line_naming_the_port_and_what_to_do():
    import socket

    from causalnav.errors import UserError
    from causalnav.experiments.recording import LiveViewing

    with socket.socket() as taken, socket.socket() as free:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        free.bind(("127.0.0.1", 0))
        t, f = taken.getsockname()[1], free.getsockname()[1]
        free.close()
        with pytest.raises(UserError, match=rf"^--rerun-serve: port {t} \(gRPC\) .* in use .*--rerun-connect {t}, else free the port$"):
            LiveViewing(serve=True, grpc_port=t, web_port=f).check_ports_free()
        with pytest.raises(UserError, match=rf"port {t} \(web viewer\)"):
            LiveViewing(serve=True, grpc_port=f, web_port=t).check_ports_free()
    LiveViewing(serve=True, grpc_port=f, web_port=t).check_ports_free()  # both free again


@pytest.fixture
def grpc_server(tmp_path):
    """A running `rerun --serve-grpc` on a free port that saves what it receives: yields ``(port, saved file)``."""
    import socket
    import subprocess

    from causalnav.experiments.recording import rerun_cli
    from causalnav.experiments.recording.sinks import _wait_for_port

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    saved = tmp_path / "received.rrd"
    server = subprocess.Popen([rerun_cli(), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_port(port, 30.0, server)
        yield port, saved
    finally:
        server.terminate()
        server.wait(timeout=10)


def _wait_until(check, timeout: float = 30.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.5)
    return check()


def _readable(fn):
    """``fn()``, or a falsy value while the server's file is not readable yet: until a recording's store is in it the
    reader refuses it (ValueError), and a frame still being written cannot be decoded (RuntimeError)."""
    try:
        return fn()
    except (ValueError, RuntimeError):
        return None


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # what a gRPC server saves while it runs
def test_connect_mode_streams_to_a_running_viewer_server(tmp_path, grpc_server):
    """--rerun-connect: the recording reaches a running rerun server (here `rerun --serve-grpc`, saving what it gets)."""
    from causalnav.experiments.recording import LiveViewing, open_recording, recording_layout

    port, saved = grpc_server
    layout = recording_layout(methods=["q"], width=3, height=3, camera=False, curve_titles={"q_vs_cbc_q": "a"})
    with open_recording(tmp_path / "own.rrd", recording_id="live-test", layout=layout, live=LiveViewing(connect=str(port))) as rec:
        rec.log("context/about", rr.TextDocument("hello"), static=True)
    assert "/context/about" in read_entities(tmp_path / "own.rrd")[0]
    assert _wait_until(lambda: saved.is_file() and _readable(lambda: "/context/about" in read_entities(saved)[0]))


@pytest.mark.filterwarnings("ignore:RRD file has no footer", "ignore:RRD contains")  # a gRPC server's file, two recordings
def test_a_job_streams_its_progress_while_it_runs_and_its_recording_at_the_end(tmp_path, grpc_server):
    """reproduce --rerun-connect: a running server receives progress-<scenario> during the trials, then the recording."""
    from causalnav.cli import main

    port, saved = grpc_server
    assert main(["reproduce", "paper-reward", "--trials", "1", "--episodes", "20", "--workers", "1", "--no-progress",
                 "--rerun-connect", str(port), "--out", str(tmp_path / "run")]) == 0
    want = {"progress-reward", "tabular-paper-reward"}
    assert _wait_until(lambda: saved.is_file() and want <= (_readable(
        lambda: {r.recording_id for r in rr.chunk.RrdReader(str(saved)).recordings()}) or set()))
    assert (tmp_path / "run" / "reward.rrd").is_file()


def test_serve_mode_hosts_a_web_viewer_and_writes_the_file(tmp_path):
    """--rerun-serve: a web viewer answers on its port while the recording is written, and the file is complete."""
    import socket
    import urllib.request

    from causalnav.experiments.recording import LiveViewing, open_recording, recording_layout, stop_serving

    ports = []
    for _ in range(2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    live = LiveViewing(serve=True, grpc_port=ports[0], web_port=ports[1])
    layout = recording_layout(methods=["q"], width=3, height=3, camera=False, curve_titles={"q_vs_cbc_q": "a"})
    printed = []
    try:
        with open_recording(tmp_path / "served.rrd", recording_id="serve-test", layout=layout, live=live, log=printed.append) as rec:
            rec.log("context/about", rr.TextDocument("hello"), static=True)
            with urllib.request.urlopen(f"http://127.0.0.1:{ports[1]}/", timeout=30) as resp:
                assert resp.status == 200
    finally:
        stop_serving()
    assert any(f"127.0.0.1:{ports[1]}" in line for line in printed)
    assert "/context/about" in read_entities(tmp_path / "served.rrd")[0]


def test_import_viz_does_not_import_rerun_or_mujoco():
    import subprocess
    import sys

    code = "import sys, causalnav.experiments.recording; print('rerun' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False False"


def _series_and_log(path) -> tuple[dict[str, np.ndarray], list[str]]:
    """Every scalar series (entity -> values in episode order) and the text log lines of a recording."""
    series: dict[str, list[tuple[int, float]]] = {}
    lines: list[str] = []
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "Scalars:scalars" in names and "episode" in names:
            pts = zip(batch.column("episode").to_pylist(), (v[0] for v in batch.column("Scalars:scalars").to_pylist()))
            series.setdefault(chunk.entity_path, []).extend(pts)
        if "TextLog:text" in names:
            lines += [v[0] for v in batch.column("TextLog:text").to_pylist()]
    return {e: np.array([v for _, v in sorted(p)]) for e, p in series.items()}, lines


def test_live_progress_streams_each_trial_as_it_finishes_and_the_found_ones_on_resume(tmp_path):
    from causalnav.experiments.recording import progress_hook, tabular_progress
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.scoring import policy_is_optimal
    from causalnav.experiments.trials import MEASURE, run_trials

    (run,) = prepare(["paper-reward"], trials=2, episodes=30, seed=None)
    specs = make_specs(run, ["q", "cbc_q"], trials=2, purpose=MEASURE, out=tmp_path / "run")
    v_star = float(run.bounds.optimum.V[run.bounds.scenario.start_state])
    for attempt in ("fresh", "resumed"):
        path = tmp_path / f"progress-{attempt}.rrd"
        streams = {run.key: tabular_progress(None, run.bounds.scenario, run.bounds, key=run.key, sink=path)}
        results = run_trials(specs, workers=1, desc="", show_progress=False, on_trial=progress_hook(streams))
        streams[run.key].close()
        ents, static, n_blueprints = read_entities(path)
        assert {"/arena/floor", "/bounds/value/cells"} <= static and n_blueprints == 1
        series, lines = _series_and_log(path)
        assert len(lines) == 1 + len(specs)  # the opening line, then one per trial
        for spec, res in zip(specs, results):
            regret = series[f"/progress/regret/{spec.method}/trial_{spec.trial:03d}"]
            np.testing.assert_allclose(regret, np.cumsum(v_star - res["policy_values"]), rtol=1e-12)
            ok = policy_is_optimal(res["policy_values"][-1:], v_star)[0]
            assert sum(f"trial {spec.trial}: greedy-policy regret {regret[-1]:.1f}" in ln and
                       ln.endswith("optimal" if ok else "NOT optimal") for ln in lines) >= 1


def test_a_live_view_that_fails_drops_itself_not_the_run(tmp_path):
    from causalnav.experiments.recording import progress_hook
    from causalnav.experiments.reproduce import make_specs, prepare
    from causalnav.experiments.trials import MEASURE, run_trials

    class Broken:
        def trial(self, *a):
            raise ConnectionError("viewer gone")

    (run,) = prepare(["paper-reward"], trials=2, episodes=10, seed=None)
    specs = make_specs(run, ["q"], trials=2, purpose=MEASURE, out=None)
    said = []
    streams = {run.key: Broken()}
    results = run_trials(specs, workers=1, desc="", show_progress=False, on_trial=progress_hook(streams, said.append))
    assert len(results) == 2 and all(r is not None for r in results)
    assert streams == {} and len(said) == 1 and "viewer gone" in said[0] and "still written at the end" in said[0]


@pytest.mark.parametrize("address", ["notaurl", "0", "99999", "free port"])
def test_a_viewer_address_that_is_wrong_or_silent_is_one_line_before_any_work(tmp_path, capsys, address):
    import socket

    from causalnav.cli import main

    if address == "free port":  # a port nothing listens on: bound, then released
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            address = str(s.getsockname()[1])
    out = tmp_path / "run"
    assert main(["reproduce", "paper-reward", "--trials", "1", "--episodes", "5", "--rerun-connect", address, "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and f"--rerun-connect {address}" in err[0].replace("'", "")
    assert ("no rerun viewer listens" in err[0]) == (address.isdigit() and 0 < int(address) < 65536)
    assert not out.exists()  # refused before the job made its folder


@pytest.mark.parametrize("address", ["rerun+http://127.0.0.1:99999/proxy", "rerun+http://:abc/proxy", "rerun+http://127.0.0.1:/proxy",
                                     "rerun://127.0.0.1:0"])
def test_a_viewer_url_whose_port_is_no_port_is_one_line_before_the_run_makes_its_folder(tmp_path, capsys, address):
    """A URL with a port out of range or not a number got past the scheme check and ended in urllib's traceback
    ('Port out of range 0-65535', 'Port could not be cast to integer value'), exit 1; a bare 99999 was one line."""
    from causalnav.cli import main

    out = tmp_path / "run"
    assert main(["run", "mujoco-wind", "--trials", "1", "--episodes", "2", "--rerun", "off", "--rerun-connect", address,
                 "--out", str(out)]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert f"--rerun-connect {address!r}" in err[0]
    assert "not a whole number from 1 to 65535" in err[0] or "its port is empty" in err[0]
    assert "e.g. rerun+http://127.0.0.1:9876/proxy" in err[0]
    assert not out.exists()


def test_the_recordings_viridis_table_is_matplotlibs_lookup():
    # recording/style.py keeps viridis as an 8-bit table so that it need not import matplotlib; it must give
    # matplotlib's colours exactly, at the bin edges, the ends, outside [0, 1] and at NaN.
    import matplotlib

    from causalnav.experiments.recording.style import _viridis

    k = np.arange(257) / 256
    x = np.concatenate([np.linspace(0.0, 1.0, 20_001), k, np.nextafter(k, -1), np.nextafter(k, 2), [np.nan, -1.0, 2.0]])
    want = (np.asarray(matplotlib.colormaps["viridis"](np.clip(x, 0.0, 1.0)))[..., :3] * 255).astype(np.uint8)
    assert np.array_equal(_viridis(x), want)
    assert np.array_equal(_viridis(x.reshape(-1, 1)), want.reshape(-1, 1, 3))


def test_the_context_panel_names_the_wind_direction_and_no_distance_a_storm_does_not_keep():
    """The 'about' panel's wind line: a named direction, or the vector itself for another one; no 'a cell'
    (a storm carries a move down two cells, so no single distance is true)."""
    import dataclasses

    from causalnav.experiments.config import load_run_config
    from causalnav.experiments.recording.context_panel import _sim_effects
    from causalnav.sim.task import ArenaTask

    cfg = load_run_config("mujoco-wind")
    lines = [e for e in _sim_effects(ArenaTask.build(cfg.scenario, cfg.mujoco)) if e.startswith("wind")]
    assert len(lines) == 2 and all("blows the robot down" in e and "a cell" not in e for e in lines)
    slanted = dataclasses.replace(cfg.mujoco, wind=tuple(dataclasses.replace(w, direction=(0.6, -0.8)) for w in cfg.mujoco.wind))
    lines = [e for e in _sim_effects(ArenaTask.build(cfg.scenario, slanted)) if e.startswith("wind")]
    assert all(e.endswith("blows the robot along (0.6, -0.8)") for e in lines), lines

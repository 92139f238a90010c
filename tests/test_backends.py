"""Errors of the trial backends that need no Ray: what a user is told when a cluster cannot be joined."""

from __future__ import annotations

import pytest

from causalnav.errors import UserError
from causalnav.experiments.backends import Backend, _ray_init


class _UnreachableRay:
    """Stands in for the ``ray`` module: ``init`` fails as Ray Client does against a cluster that wants a token."""

    calls: list[dict] = []

    @classmethod
    def init(cls, **kwargs):
        cls.calls.append(kwargs)
        raise ConnectionError("ray client connection timeout")


@pytest.mark.parametrize("auth_mode", [None, "token"])
def test_a_ray_client_timeout_names_the_token_settings_only_when_they_are_missing(monkeypatch, auth_mode):
    if auth_mode is None:
        monkeypatch.delenv("RAY_AUTH_MODE", raising=False)
    else:
        monkeypatch.setenv("RAY_AUTH_MODE", auth_mode)
    with pytest.raises(UserError) as err:
        _ray_init(_UnreachableRay, Backend("ray", workers=2, address="ray://head.example:10001"))
    msg = str(err.value)
    assert msg.startswith("--address ray://head.example:10001: cannot join the Ray cluster (ray client connection timeout)")
    assert _UnreachableRay.calls[-1]["address"] == "ray://head.example:10001"
    assert ("RAY_AUTH_MODE=token" in msg and "RAY_AUTH_TOKEN" in msg) == (auth_mode is None)


def test_joining_a_cluster_from_one_of_its_nodes_gets_no_token_hint(monkeypatch):
    # `auto` reads the node's own token file; the hint is about Ray Client only.
    monkeypatch.delenv("RAY_AUTH_MODE", raising=False)
    with pytest.raises(UserError) as err:
        _ray_init(_UnreachableRay, Backend("ray", workers=2, address="auto"))
    assert "RAY_AUTH" not in str(err.value)


def test_an_address_where_nothing_answers_is_refused_at_once_and_a_listening_one_is_taken(tmp_path):
    """Ray retries an unreachable cluster for minutes; causalnav says so in a line, before any run folder is made."""
    import socket
    import subprocess
    import sys

    from causalnav.experiments.backends import check_reachable

    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        port = listening.getsockname()[1]
        check_reachable(f"127.0.0.1:{port}")
        check_reachable(f"ray://127.0.0.1:{port}")
    # The port is closed now: the connection is refused.
    with pytest.raises(UserError, match=rf"^--address 127.0.0.1:{port}: nothing answers at 127.0.0.1:{port} \(connection refused\); "
                                        r"start the cluster with `ray start --head`"):
        check_reachable(f"127.0.0.1:{port}")
    for bad in ("nonsense", "head:", ":6379", "head:port"):
        with pytest.raises(UserError, match=rf"^--address {bad}: expected auto, HOST:PORT"):
            check_reachable(bad)
    check_reachable("auto")  # a cluster this machine joined: Ray finds it, nothing to probe
    check_reachable(None)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "causalnav.cli", "reproduce", "--backend", "ray", "--address", f"127.0.0.1:{port}",
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "nothing answers" in proc.stderr and not out.exists()

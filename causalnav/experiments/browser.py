"""A recording opened as a reviewer opens it: served by ``rerun FILE --web-viewer``, shown in headless Chromium.

Used by ``tests/test_browser.py`` and ``scripts/screenshots.py``. Needs the ``rerun`` command of
rerun-sdk, the ``playwright`` package (``pip install -e '.[test]'``) and a Chromium binary
(Debian: ``apt-get install chromium``; ``CAUSALNAV_CHROMIUM`` names another). Playwright never
downloads a browser here: it drives the system's Chromium through ``executable_path``.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from causalnav.experiments.recording import Panel, Split, panel_rects, panels, rerun_cli

#: Flags for Chromium as root in a sandboxed, offline machine: no sandbox, software GL, and no
#: background connections (the closed network refuses them, many at a time).
CHROMIUM_FLAGS = ("--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage")
#: The viewer's own bars in a page of ``VIEWPORT``: the top bar and the collapsed time panel, pixels.
TOP_BAR, TIME_BAR = 36, 30
VIEWPORT = (1600, 1000)


def find_chromium() -> str | None:
    """``CAUSALNAV_CHROMIUM``, else ``chromium`` / ``chromium-browser`` on PATH (Debian: /usr/bin/chromium)."""
    env = os.environ.get("CAUSALNAV_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def served(rrd: str | Path, *, timeout: float = 60.0) -> Iterator[str]:
    """Serve ``rrd`` with ``rerun FILE --web-viewer`` on free local ports; yields the viewer's address.

    ``BROWSER`` is set to a no-op so that rerun does not open a browser of its own. The server
    is stopped (by its process id) when the block ends.
    """
    web, grpc = _free_port(), _free_port()
    cmd = [rerun_cli(), str(rrd), "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port", str(grpc)]
    env = dict(os.environ, BROWSER="true", RUST_LOG="info")
    log = tempfile.NamedTemporaryFile(prefix="rerun-web-", suffix=".log", delete=False)
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env)
    try:
        url = None
        end = time.monotonic() + timeout
        while url is None:
            if proc.poll() is not None:
                raise RuntimeError(f"`{' '.join(cmd)}` exited with code {proc.returncode}: {Path(log.name).read_text()[-2000:]}")
            if time.monotonic() > end:
                raise TimeoutError(f"`{' '.join(cmd)}` printed no viewer address in {timeout:.0f} s: {Path(log.name).read_text()[-2000:]}")
            m = re.search(r"connect at (http://\S+\?url=\S+)", re.sub(r"\x1b\[[0-9;]*m", "", Path(log.name).read_text()))
            if m:
                url = m.group(1)
            else:
                time.sleep(0.2)
        yield url.replace("localhost", "127.0.0.1")
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()
        os.unlink(log.name)


def panel_boxes(layout: Split | Panel, viewport: tuple[int, int] = VIEWPORT) -> list[tuple[Panel, tuple[int, int, int, int]]]:
    """Each panel with a crop box ``(x0, y0, x1, y1)`` in screenshot pixels, inside the panel and clear of its title bar."""
    w, h = viewport
    area = (0.0, TOP_BAR, float(w), float(h - TIME_BAR))
    rects = panel_rects(layout)
    out = []
    for p in panels(layout):
        fx0, fy0, fx1, fy1 = rects[p.name]
        x0, x1 = area[0] + fx0 * (area[2] - area[0]), area[0] + fx1 * (area[2] - area[0])
        y0, y1 = area[1] + fy0 * (area[3] - area[1]), area[1] + fy1 * (area[3] - area[1])
        mx, my = 0.08 * (x1 - x0), 0.08 * (y1 - y0)
        out.append((p, (int(x0 + mx), int(y0 + 28 + my), int(x1 - mx), int(y1 - my))))
    return out


def region_has_content(rgb: np.ndarray, kind: str) -> tuple[bool, str]:
    """Whether a crop of a panel shows something: not one colour, and for plots and 2D views some colour.

    Args:
        rgb: the crop, shape (H, W, 3), uint8.
        kind: the panel's kind (``Panel.kind``).

    Returns:
        The verdict and the measurements behind it.
    """
    px = rgb.reshape(-1, 3).astype(np.int16)
    colours, counts = np.unique(px, axis=0, return_counts=True)
    off_mode = 1.0 - counts.max() / len(px)
    saturated = float(np.mean(px.max(1) - px.min(1) > 60))
    ok = off_mode > (0.01 if kind == "text" else 0.02)
    if kind in ("timeseries", "spatial2d"):
        ok = ok and saturated > 0.002  # an empty plot still has its grey grid and black tick labels
    return ok, f"{len(colours)} colours, {off_mode:.1%} off the main colour, {saturated:.2%} saturated"


def check_panels(png: bytes, layout: Split, viewport: tuple[int, int] = VIEWPORT) -> dict[str, tuple[bool, str]]:
    """Panel name -> (has content, measurements) for a screenshot of the default view."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    return {p.name: region_has_content(img[y0:y1, x0:x1], p.kind) for p, (x0, y0, x1, y1) in panel_boxes(layout, viewport)}


def screenshot(rrd: str | Path, png: str | Path, layout: Split, *, timeout: float = 180.0, settle: float = 3.0,
               chromium: str | None = None) -> dict[str, tuple[bool, str]]:
    """Serve ``rrd``, open it in headless Chromium, wait until every panel of ``layout`` shows content (or
    ``timeout``), then ``settle`` seconds more, and write the screenshot to ``png``.

    Returns:
        :func:`check_panels` of the screenshot written.

    Raises:
        FileNotFoundError: no Chromium. ImportError: no playwright.
    """
    from playwright.sync_api import sync_playwright

    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("no Chromium found: apt-get install chromium (or set CAUSALNAV_CHROMIUM to a Chromium binary)")
    with served(rrd) as url, sync_playwright() as pw, tempfile.TemporaryDirectory(prefix="chromium-") as profile:
        ctx = pw.chromium.launch_persistent_context(profile, executable_path=exe, headless=True, args=list(CHROMIUM_FLAGS),
                                                    viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
        try:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.goto(url, wait_until="load", timeout=timeout * 1000)
            page.wait_for_selector("canvas.visible", timeout=timeout * 1000)  # hidden until the viewer's wasm has started
            end = time.monotonic() + timeout
            while True:
                time.sleep(2.0)
                # A frame can take long while the software rasterizer compiles the first shaders.
                shot = page.screenshot(timeout=timeout * 1000)
                verdict = check_panels(shot, layout)
                if all(ok for ok, _ in verdict.values()) or time.monotonic() > end:
                    break
            time.sleep(settle)  # the last panels drawn may still be fading in
            shot = page.screenshot(timeout=timeout * 1000)
            Path(png).write_bytes(shot)
            return check_panels(shot, layout)
        finally:
            ctx.close()

"""Library choice of ``sonofem live``: the aiohttp server against a trame app, same frames.

Both serve the frames of one :class:`sonofem.live.simulator.LiveProbe` (a small scene,
``fast``, response from the cache) to Debian's headless Chromium. The page moves the
probe in a closed loop: the next input is sent when the previous frame is shown, so
the round trip (input -> server frame -> page) is the latency and its inverse the
frames/s. What differs is only the framework around the same ``render``:

* **aiohttp** (``sonofem.live.server``): raw grey pixels as one binary WebSocket
  message, drawn with ``putImageData``; the frame is made in a worker thread;
* **trame** (``trame`` 3/4, vue3 client, wslink): the idiomatic app, a trigger that
  renders and sets a state variable holding the frame as a PNG data URL (base64),
  bound to an ``<img>``; the time to ``load`` of the image.

"Framework" is the round trip less the server's ``frame_at`` time: transport,
encoding (none / PNG and base64) and the page's decode and draw.

Not a project dependency: run with trame installed in another environment, e.g.
``python3 -m venv --system-site-packages /tmp/trame-venv && /tmp/trame-venv/bin/pip
install trame``, then (needs the tiny scene's cache entry, made by tests/test_live.py's
scene or by ``sonofem live`` once)::

    PYTHONPATH=. /tmp/trame-venv/bin/python benchmarks/compare_live_frameworks.py \\
        --scene SCENE.json --cache CACHE_DIR
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import io
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SLIDE_MM, MAX_DEPTH_MM = 1.5, 1.0


def trame_app(scene_path: str, port: int) -> None:
    """Serve the trame version (this process; Ctrl-C stops)."""
    from PIL import Image
    from trame.app import get_server
    from trame.ui.html import DivLayout
    from trame.widgets import html

    import phantoms
    from sonofem import realtime
    from sonofem.live.simulator import LiveProbe, Pose, make_plan

    scene = phantoms.load_scene(scene_path)
    plan = make_plan(scene, SLIDE_MM, 0.5, MAX_DEPTH_MM)
    response = realtime.probe_response(scene, plan.slide_mm, max_depth_mm=plan.max_depth_mm)
    probe = LiveProbe(scene, response, plan)
    server = get_server("sonofem_live_trame", client_type="vue3")
    state = server.state
    state.img, state.ack, state.frame_ms = "", -1, 0.0

    @server.trigger("move")
    def move(slide_mm, depth_mm, ident):
        start = time.perf_counter()
        rendered = probe.render(Pose(slide_mm, depth_mm))
        state.frame_ms = 1e3 * (time.perf_counter() - start)  # as the aiohttp one: frame_at
        buf = io.BytesIO()
        Image.fromarray(rendered.pixels).save(buf, format="PNG", compress_level=1)
        state.img = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
        state.ack = ident

    with DivLayout(server):
        html.Img(src=("img",), id="im", style="width: 420px")
        html.Div("{{ ack }}", id="ack")
    move(0.0, 0.0, -1)
    print(f"READY http://127.0.0.1:{port}/", flush=True)
    server.start(port=port, open_browser=False, host="127.0.0.1", show_connection_info=False)


AIOHTTP_LOOP = """
(async () => {
  const L = sonofemLive.limits; let k = 0; const out = [], frame = [];
  const t0 = performance.now();
  while (performance.now() - t0 < SECONDS * 1000) {
    k += 1;
    const slide = L.slide_mm[0] + ((k % 7) * L.step_mm) % (L.slide_mm[1] - L.slide_mm[0] + 1e-9);
    const depth = L.max_depth_mm * (k % 10) / 10;
    const before = sonofemLive.latencies.length;
    sonofemLive._sendPose({slide_mm: slide, depth_mm: depth});
    while (sonofemLive.latencies.length === before) await new Promise(r => setTimeout(r, 0));
    out.push(sonofemLive.latencies[sonofemLive.latencies.length - 1]);
    frame.push(sonofemLive.meta.timings_ms.frame);
  }
  return {latencies: out, frame_ms: frame, ms: performance.now() - t0};
})()
"""

TRAME_LOOP = """
(async () => {
  const im = document.getElementById('im'); let k = 0; const out = [], frame = [];
  const t0 = performance.now();
  while (performance.now() - t0 < SECONDS * 1000) {
    k += 1;
    const slide = -1.5 + ((k % 7) * 0.5) % 3.0, depth = (k % 10) / 10;
    const start = performance.now();
    const loaded = new Promise(r => {
      im.addEventListener('load', function h() { if (window.trame.state.get('ack') === k) {
        im.removeEventListener('load', h); r(); } });
    });
    window.trame.trigger('move', [slide, depth, k]);
    await loaded;
    out.push(performance.now() - start);
    frame.push(window.trame.state.get('frame_ms'));
  }
  return {latencies: out, frame_ms: frame, ms: performance.now() - t0};
})()
"""


async def drive(url: str, ready_js: str, loop_js: str, seconds: float) -> dict:
    from sonofem.live.chromium import Chromium

    async with Chromium() as browser:
        await browser.open(url)
        await browser.wait_for(ready_js, timeout=120)
        await asyncio.sleep(1.0)
        warm = loop_js.replace("SECONDS", "1")
        await browser.evaluate(warm)  # warm-up: first frames at each position
        result = await browser.evaluate(loop_js.replace("SECONDS", str(seconds)))
        result["errors"] = list(browser.errors)
    return result


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(kind: str, scene: str, cache: str, seconds: float) -> dict:
    env = dict(os.environ, SONOFEM_CACHE_DIR=cache, PYTHONUNBUFFERED="1",
               PYTHONPATH=str(ROOT))
    if kind == "aiohttp":
        cmd = [sys.executable, "-m", "sonofem.cli", "live", scene, "--port", "0",
               "--slide", str(SLIDE_MM), "--max-depth", str(MAX_DEPTH_MM), "-o", "/tmp/cmp-live"]
        ready = "window.sonofemLive && sonofemLive.frames >= 1"
        loop = AIOHTTP_LOOP
    else:
        cmd = [sys.executable, __file__, "--serve-trame", scene, "--port", str(free_port())]
        ready = "window.trame && document.getElementById('im') && window.trame.state.get('img')"
        loop = TRAME_LOOP
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        line = proc.stdout.readline()
        while "http://" not in line:
            if not line:
                raise RuntimeError(proc.stderr.read())
            line = proc.stdout.readline()
        url = line.split()[-1]
        if kind == "aiohttp":
            while json.loads(urllib.request.urlopen(url + "status", timeout=60).read())[
                    "state"] != "ready":
                time.sleep(0.3)
        return asyncio.run(drive(url, ready, loop, seconds))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene")
    ap.add_argument("--cache", default=os.environ.get("SONOFEM_CACHE_DIR", ""))
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--serve-trame", metavar="SCENE")
    ap.add_argument("--port", type=int, default=0)
    args = ap.parse_args()
    if args.serve_trame:
        trame_app(args.serve_trame, args.port)
        return 0
    from importlib.metadata import version

    print(f"aiohttp {version('aiohttp')}, trame {version('trame')}, wslink {version('wslink')}; "
          f"load {os.getloadavg()[0]:.1f}")
    print("| round | framework | round trip, median (p90) ms | server frame, median ms | "
          "round trip - frame (framework), median (p90) ms | frames/s (closed loop) | "
          "console errors |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for i in range(args.rounds):
        for kind in ("aiohttp", "trame"):
            r = run(kind, args.scene, args.cache, args.seconds)
            lat, frame = np.array(r["latencies"]), np.array(r["frame_ms"], float)
            over = lat - frame
            print(f"| {i + 1} | {kind} | {np.median(lat):.1f} ({np.percentile(lat, 90):.1f}) | "
                  f"{np.median(frame):.1f} | {np.median(over):.1f} "
                  f"({np.percentile(over, 90):.1f}) | {1e3 * len(lat) / r['ms']:.1f} | "
                  f"{len(r['errors'])} |", flush=True)
            for e in r["errors"]:
                print(f"  {kind}: {e}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

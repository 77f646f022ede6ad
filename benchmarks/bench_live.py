"""Benchmark of ``sonofem live`` in a headless Chromium: input-to-frame latency, frames/s.

Starts the real command on a scene, opens the page in Debian's headless ``chromium``
(DevTools protocol, :mod:`sonofem.live.chromium`) and measures, in the page:

* **latency**: single key presses 150 ms apart (slide and press alternately): from the
  page's keydown handler sending the control message to the frame carrying it drawn
  on the canvas (``performance.now()`` both ends);
* **frames/s**: the page moves the probe every 16 ms (a drag at 60 Hz: slide back and
  forth over the range, pressing in and out), for ``--seconds``; frames drawn per
  second, and the latency of the inputs whose frame was drawn (others are merged into
  the next frame by the server);
* the server's per-frame breakdown (median ms): patch solve and superposition
  (``deformation``), scatterer update, B-mode, grey levels (``display``), from input
  received to frame sent (``server``) and the page's decode and draw.

Targets (issue 27): latency <= 50 ms, >= 30 frames/s.

    .venv/bin/python benchmarks/bench_live.py --preset fast
    .venv/bin/python benchmarks/bench_live.py --preset balanced --screenshot docs/live.png
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np

from sonofem.live.chromium import Chromium

ROOT = Path(__file__).resolve().parents[1]

DRIVE = """
(() => {
  const L = sonofemLive.limits, lo = L.slide_mm[0], hi = L.slide_mm[1], dmax = L.max_depth_mm;
  window.benchStart = {frames: sonofemLive.frames, t: performance.now(),
                       lat: sonofemLive.latencies.length, timings: sonofemLive.timings.length};
  let k = 0;
  window.benchTimer = setInterval(() => {
    k += 1;
    const phase = (k % 120) / 120;  // 1.9 s per sweep
    const slide = lo + (hi - lo) * (phase < 0.5 ? 2 * phase : 2 - 2 * phase);
    const depth = dmax * 0.5 * (1 - Math.cos(2 * Math.PI * k / 90));
    window.benchSend({slide_mm: Math.round(slide / L.step_mm) * L.step_mm, depth_mm: depth});
  }, 16);
  return true;
})()
"""


def status(url: str) -> dict:
    with urllib.request.urlopen(url + "status", timeout=60) as r:
        return json.loads(r.read())


def median(values) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def p90(values) -> float:
    return float(np.percentile(values, 90)) if len(values) else float("nan")


async def measure(url: str, seconds: float, presses: int, screenshot: Path | None) -> dict:
    async with Chromium(width=1000, height=760) as browser:
        await browser.open(url)
        await browser.wait_for("window.sonofemLive && sonofemLive.frames >= 1", timeout=600)
        # the driven inputs go through the page's own input path (what a drag calls)
        await browser.evaluate("window.benchSend = sonofemLive._sendPose; true")
        await asyncio.sleep(0.5)
        keys = ["ArrowRight", "ArrowDown", "ArrowLeft", "ArrowDown"]
        start = await browser.evaluate("sonofemLive.latencies.length")
        for i in range(presses):
            await browser.key(keys[i % len(keys)])
            await asyncio.sleep(0.15)
        await asyncio.sleep(0.3)
        single = await browser.evaluate(f"sonofemLive.latencies.slice({start})")
        await browser.evaluate(DRIVE)
        await asyncio.sleep(seconds)
        result = await browser.evaluate("""(() => {
            clearInterval(window.benchTimer);
            const s = window.benchStart, now = performance.now();
            return {frames: sonofemLive.frames - s.frames, ms: now - s.t,
                    latencies: sonofemLive.latencies.slice(s.lat),
                    coalesced: sonofemLive.coalesced,
                    timings: sonofemLive.timings.slice(s.timings)};
        })()""")
        if screenshot is not None:
            await browser.evaluate("sonofemLive._sendPose({slide_mm: 0, depth_mm: "
                                   "sonofemLive.limits.max_depth_mm})")
            await asyncio.sleep(1.0)
            await browser.screenshot(screenshot)
        result["single"] = single
        result["errors"] = browser.errors
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "examples" / "thesis_inclusion.json"))
    ap.add_argument("--preset", default="fast", choices=("fast", "balanced", "accurate"))
    ap.add_argument("--seconds", type=float, default=10.0, help="driven motion, s")
    ap.add_argument("--presses", type=int, default=40, help="single key presses timed")
    ap.add_argument("--screenshot", type=Path, help="save the page (PNG) at the end")
    args = ap.parse_args()

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "sonofem.cli", "live", args.scene,
                             "--preset", args.preset, "--port", "0", "-o", "/tmp/bench-live"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url = proc.stdout.readline().split()[-1]
        while status(url)["state"] != "ready":
            time.sleep(0.5)
        ready_s = time.perf_counter() - t0
        r = asyncio.run(measure(url, args.seconds, args.presses, args.screenshot))
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    t = {k: [x[k] for x in r["timings"] if x.get(k) is not None]
         for k in ("deformation", "scatterers", "bmode", "display", "frame", "server_ms",
                   "draw_ms")}
    fps = 1e3 * r["frames"] / r["ms"]
    single, driven = np.array(r["single"]), np.array(r["latencies"])
    load = os.getloadavg()
    print(f"scene {Path(args.scene).name}, preset {args.preset}; start to ready {ready_s:.1f} s; "
          f"{platform.node()}, {os.cpu_count()} CPUs, load {load[0]:.1f}")
    print("| measure | value |")
    print("|---|---:|")
    print(f"| single presses: input-to-frame latency, median (p90, max) | {median(single):.1f} "
          f"({p90(single):.1f}, {max(single, default=np.nan):.1f}) ms, {len(single)} presses |")
    print(f"| driven at 60 Hz: frames/s drawn in the browser | {fps:.1f} ({r['frames']} frames "
          f"in {r['ms'] / 1e3:.1f} s) |")
    print(f"| driven: latency of the inputs drawn, median (p90) | {median(driven):.1f} "
          f"({p90(driven):.1f}) ms; {r['coalesced']} inputs merged |")
    for key, name in (("frame", "server frame (realtime.frame_at)"),
                      ("deformation", "... patch solve + superposition"),
                      ("scatterers", "... scatterer update"), ("bmode", "... B-mode"),
                      ("display", "grey levels"), ("server_ms", "input received to frame sent"),
                      ("draw_ms", "page: decode and draw")):
        print(f"| {name}, median | {median(t[key]):.2f} ms |")
    print(f"| console errors | {len(r['errors'])} |")
    if r["errors"]:
        print("\n".join(r["errors"]))
    if proc.returncode != 0:
        print(err, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``sonofem live SCENE.json``: the sub-command's options and what it runs."""

from __future__ import annotations

import asyncio
import logging
import os
import sys
from pathlib import Path

from phantoms import SceneError

FULL_FRAME_HINT = ("; for full frames at their real speed (one FEM solve each) use "
                   "`sonofem run` or `sonofem sweep` on this scene")


def add_parser(sub) -> None:
    """Register ``live`` on the CLI's sub-parsers."""
    p = sub.add_parser("live", help="scanning simulator in the browser: slide and press the "
                       "probe by hand (precomputed real-time response)")
    p.add_argument("scene", help="scene JSON file")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765; 0: a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface (default 127.0.0.1; any other needs the token printed "
                   "in the URL)")
    p.add_argument("--preset", choices=("fast", "balanced", "accurate"),
                   help="override the scene's FEM.Preset")
    p.add_argument("--slide", type=float, default=5.0, metavar="MM",
                   help="the probe slides -MM .. +MM from the scene's position (default 5)")
    p.add_argument("--step", type=float, default=0.5, metavar="MM",
                   help="slide step, mm (default 0.5: the footprint edges are mesh nodes)")
    p.add_argument("--max-depth", type=float, default=None, metavar="MM",
                   help="deepest press, mm (default the scene's Indentation, at least 2.5)")
    p.add_argument("--script", metavar="FILE",
                   help='play a recorded trajectory: JSON {"poses": [{"t_s", "slide_mm", '
                   '"depth_mm"}, ...]}')
    p.add_argument("-o", "--output", default="live",
                   help="folder for saved frames (frame_NNN/bmode.png, frame.h5; default live)")
    p.add_argument("--lenient", action="store_true",
                   help='unknown scene keys are warnings, not errors (as "Lenient": true)')
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    """Serve the live view until Ctrl-C; 2 for bad input, 130 for Ctrl-C in the precompute."""
    from phantoms import load_scene
    from sonofem import realtime
    from sonofem.cli import Progress
    from sonofem.live import server
    from sonofem.live.simulator import make_plan, precompute_estimate, scene_with_preset

    scene = scene_with_preset(load_scene(args.scene, lenient=args.lenient), args.preset)
    plan = make_plan(scene, args.slide, args.step, args.max_depth)
    script = server.load_script(args.script) if args.script else None
    if not 0 <= args.port <= 65535:
        raise SceneError(f"--port {args.port} is not a port number (0-65535)", "--port")
    progress = Progress(args.quiet)
    logging.basicConfig(format="[sonofem live] %(message)s", level=logging.WARNING)
    if scene.fem.model != "linear":
        progress(f"FEM.Model {scene.fem.model}: the live view serves what the real-time "
                 "response computes (see docs/live.md)")

    def prepare():
        try:
            return precompute_estimate(scene, plan)
        except SceneError as exc:
            raise SceneError(f"{exc}{FULL_FRAME_HINT}") from None

    def build():
        try:
            return realtime.probe_response(scene, plan.slide_mm, max_depth_mm=plan.max_depth_mm)
        except SceneError as exc:
            raise SceneError(f"{exc}{FULL_FRAME_HINT}") from None

    info = {"state": "starting"}
    try:
        asyncio.run(server.serve(scene, plan, host=args.host, port=args.port,
                                 output=Path(args.output), script=script, prepare=prepare,
                                 build=build, progress=progress, info=info))
    except KeyboardInterrupt:
        if info["state"] != "ready":
            print("sonofem live: interrupted during the precompute; nothing was written (the "
                  "cache only ever holds complete responses)", file=sys.stderr, flush=True)
            sys.stdout.flush()
            os._exit(130)  # the precompute thread is not waited for
        state = info.get("state_obj")
        frames = state.frames if state is not None else 0
        print(f"sonofem live: stopped ({frames} frames)", file=sys.stderr, flush=True)
    return 0

"""``sonofem live SCENE.json``: the sub-command's options and what it runs."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import signal
import sys
import time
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
    # PETSc's own signal handler turned a SIGPIPE (a browser gone while a frame was being
    # sent) into MPI_Abort at the end of a benchmark: leave signals to Python (read when
    # PETSc initialises, in this process and the precompute's child)
    os.environ["PETSC_OPTIONS"] = f"{os.environ.get('PETSC_OPTIONS', '')} -no_signal_handler"
    from phantoms import load_scene
    from sonofem import realtime
    from sonofem.live import server
    from sonofem.live.simulator import make_plan, precompute_estimate, scene_with_preset

    scene = scene_with_preset(load_scene(args.scene, lenient=args.lenient), args.preset)
    plan = make_plan(scene, args.slide, args.step, args.max_depth)
    script = server.load_script(args.script) if args.script else None
    if not 0 <= args.port <= 65535:
        raise SceneError(f"--port {args.port} is not a port number (0-65535)", "--port")
    progress = _progress(args.quiet)
    logging.basicConfig(format="[sonofem live] %(message)s", level=logging.WARNING)
    if scene.fem.model != "linear":
        progress(f"FEM.Model {scene.fem.model}: the live view serves what the real-time "
                 "response computes (see docs/live.md)")

    prepared = {}

    def prepare():
        try:
            prepared.update(precompute_estimate(scene, plan))
            return prepared
        except SceneError as exc:
            raise SceneError(f"{exc}{FULL_FRAME_HINT}") from None

    child = {}

    def build():
        try:
            if not prepared.get("cached"):  # in a child process: it writes the cache entry
                for text in precompute_in_process(scene, plan, child):
                    print(f"sonofem: warning: {text}", file=sys.stderr, flush=True)
            return realtime.probe_response(scene, plan.slide_mm, max_depth_mm=plan.max_depth_mm)
        except SceneError as exc:
            raise SceneError(f"{exc}{FULL_FRAME_HINT}") from None

    # Ctrl-C is how the server stops: take it even where the shell ignores SIGINT (a job
    # started in the background), so the command behaves the same everywhere
    signal.signal(signal.SIGINT, signal.default_int_handler)
    info = {"state": "starting"}
    try:
        asyncio.run(server.serve(scene, plan, host=args.host, port=args.port,
                                 output=Path(args.output), script=script, prepare=prepare,
                                 build=build, progress=progress, info=info))
    except KeyboardInterrupt:
        if info["state"] != "ready":
            stop_child(child.get("process"))
            print("sonofem live: interrupted during the precompute; nothing was written (the "
                  "cache only ever holds complete responses)", file=sys.stderr, flush=True)
            sys.stdout.flush()
            os._exit(130)  # the precompute thread is not waited for
        state = info.get("state_obj")
        frames = state.frames if state is not None else 0
        print(f"sonofem live: stopped ({frames} frames)", file=sys.stderr, flush=True)
    return 0


def _progress(quiet: bool):
    """Stage lines on stderr with the elapsed time (as the other sub-commands print them)."""
    t0 = time.perf_counter()

    def say(message: str) -> None:
        if not quiet:
            print(f"[sonofem {time.perf_counter() - t0:6.1f} s] {message}", file=sys.stderr,
                  flush=True)

    return say


def precompute_in_process(scene, plan, child: dict) -> list[str]:
    """Build the probe response into the disk cache in a child process; its warnings.

    A child, not a thread: the factorisation and solves hold the interpreter lock for
    seconds at a time, which would stall the server (the page's progress, ``/status``);
    and a Ctrl-C can stop it (:func:`stop_child`) without waiting for the solves.

    Raises
    ------
    phantoms.SceneError
        The child's, with its message.
    RuntimeError
        When the child died (its traceback is on stderr).
    """
    ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads and MPI
    receive, send = ctx.Pipe(duplex=False)
    process = ctx.Process(target=precompute_in_child, args=(scene, plan, send), daemon=True,
                          name="sonofem-live-precompute")
    process.start()
    child["process"] = process
    send.close()
    try:
        kind, value = receive.recv()
    except EOFError:
        process.join()
        raise RuntimeError(f"the precompute process stopped (exit {process.exitcode}); its "
                           "error is printed above") from None
    process.join()
    if kind == "error":
        raise SceneError(value)
    return value


def stop_child(process, timeout_s: float = 5.0) -> None:
    """Interrupt a precompute child (its cache write then removes its temporary file)."""
    if process is None:
        return
    process.join(0.5)  # a terminal's Ctrl-C reached the child too: it is stopping
    if not process.is_alive():
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(process.pid, signal.SIGINT)
    process.join(timeout_s)
    if process.is_alive():  # inside a long solve: nothing is written before its end
        process.terminate()
        process.join(timeout_s)


def precompute_in_child(scene, plan, conn) -> None:
    """The child's side of :func:`precompute_in_process`: ``("ok", warnings)`` or an error."""
    import warnings

    from sonofem import realtime

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            realtime.probe_response(scene, plan.slide_mm, max_depth_mm=plan.max_depth_mm)
        except SceneError as exc:
            conn.send(("error", str(exc)))
            return
        except KeyboardInterrupt:
            return
    conn.send(("ok", list(dict.fromkeys(str(w.message) for w in caught))))

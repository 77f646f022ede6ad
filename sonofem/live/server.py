"""The live view's web server (aiohttp): the page, a WebSocket per tab, ``GET /status``.

One probe is shared by every tab (one scanner, several screens). Inputs from any tab
set the target pose; one render task makes the frame at the newest target (inputs
that arrive during a frame are merged: the next frame is at the latest pose) in a
worker thread and sends it to every tab; a tab still receiving a frame gets only the
newest one after it, so a slow or vanished tab costs the others nothing.

Frames go as binary WebSocket messages: a 4-byte little-endian header length, the
JSON header (pose, force, axes, timings) and the grey pixels (uint8, row-major,
``height x width``). Control messages are JSON objects with a ``type``; a malformed
one is ignored with a log line.
"""

from __future__ import annotations

import asyncio
import inspect
import json
import logging
import secrets
import struct
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from aiohttp import WSMsgType, web

from phantoms import SceneError
from sonofem.live.simulator import LivePlan, LiveProbe, Pose, next_folder, save_frame

STATIC = Path(__file__).with_name("static")
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
log = logging.getLogger("sonofem.live")


class LiveState:
    """Everything the server shares between tabs: the probe, its target pose, the clients.

    Parameters
    ----------
    scene : phantoms.Scene
    plan : LivePlan
    output : Path
        Folder for saved frames.
    token : str or None
        Required in the URL (or its cookie) when not None.
    """

    def __init__(self, scene, plan: LivePlan, output: Path, token: str | None = None):
        self.scene, self.plan, self.output, self.token = scene, plan, Path(output), token
        self.probe: LiveProbe | None = None
        self.phase = {"state": "starting", "message": "", "elapsed_s": 0.0}
        self.target = Pose()
        self.ack: dict[str, str] = {}  # client id -> its last input id applied
        self.clients: dict[web.WebSocketResponse, dict] = {}
        self.frozen = False
        self.frames = 0
        self.frame_times = deque(maxlen=60)  # perf_counter of the last frames sent
        self.wake: asyncio.Event | None = None
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sonofem-live-frame")
        self.last_meta: dict = {}
        self.redisplay = False
        self.response = None
        self.recording: list | None = None  # frames while recording a sequence

    @property
    def fps(self) -> float:
        """Frames per second over the last (up to) 60 frames, 0 before two frames."""
        t = self.frame_times
        if len(t) < 2 or t[-1] == t[0]:
            return 0.0
        if time.perf_counter() - t[-1] > 1.0:  # idle: no frames for a second
            return 0.0
        return (len(t) - 1) / (t[-1] - t[0])

    def status(self) -> dict:
        """``GET /status``: frames, fps, force_n, depth_mm, pose, phase, clients."""
        meta = self.last_meta
        return {
            "state": self.phase["state"], "message": self.phase["message"],
            "frames": self.frames, "fps": round(self.fps, 2),
            "force_n": meta.get("force_n"), "depth_mm": meta.get("depth_mm"),
            "pose": {"slide_mm": meta.get("slide_mm"), "depth_mm": meta.get("depth_mm"),
                     "centre_xz_mm": meta.get("centre_xz_mm"),
                     "turn_deg": meta.get("turn_deg")},
            "frozen": self.frozen, "clients": len(self.clients),
            "timings_ms": meta.get("timings_ms"),
        }

    def hello(self) -> dict:
        """The first message to a tab: the phase and, when ready, the control ranges."""
        msg = {"type": "hello", "phase": self.phase}
        if self.probe is not None:
            msg["limits"] = self.probe.limits()
            msg["gain_db"] = self.probe.gain_db
            msg["dynamic_range_db"] = self.probe.dynamic_range_db
        msg["target"] = {"slide_mm": self.target.slide_mm, "depth_mm": self.target.depth_mm}
        return msg

    async def broadcast_json(self, msg: dict) -> None:
        """Send a JSON message to every tab (closed ones are skipped)."""
        text = json.dumps(msg)
        for ws in list(self.clients):
            if not ws.closed:
                try:
                    await ws.send_str(text)
                except (ConnectionError, RuntimeError):
                    pass

    def poke(self) -> None:
        """Ask the render task for a new frame."""
        if self.wake is not None:
            self.wake.set()

    # -- control messages -------------------------------------------------------------

    async def handle(self, ws, client: dict, text: str) -> None:
        """Apply one control message from a tab (malformed: a log line, nothing else)."""
        try:
            msg = json.loads(text)
            if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
                raise ValueError("not a JSON object with a 'type'")
            kind = msg["type"]
            if kind == "pose":
                self.set_pose(msg, client)
            elif kind == "display":
                gain = float(msg.get("gain_db", self.probe.gain_db if self.probe else 0.0))
                dr = float(msg.get("dynamic_range_db",
                                   self.probe.dynamic_range_db if self.probe else 50.0))
                if not (-60 <= gain <= 60 and 1 <= dr <= 120):
                    raise ValueError("gain_db must be in [-60, 60], dynamic_range_db in [1, 120]")
                if self.probe is not None:
                    self.probe.gain_db, self.probe.dynamic_range_db = gain, dr
                    self.redisplay = True
                    self.poke()
            elif kind == "freeze":
                self.frozen = bool(msg.get("on", not self.frozen))
                await self.broadcast_json({"type": "frozen", "on": self.frozen})
                self.poke()
            elif kind == "save":
                await self.save(ws)
            elif kind == "record":
                await self.record(bool(msg.get("on", self.recording is None)))
            else:
                raise ValueError(f"unknown type {kind!r}")
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            log.warning("ignored a malformed control message from %s: %s (%.80r)",
                        client["id"], exc, text)

    def set_pose(self, msg: dict, client: dict | None) -> None:
        """Move the target pose (``slide_mm``, ``depth_mm``; absolute or ``d``-relative)."""
        slide, depth = self.target.slide_mm, self.target.depth_mm
        for key in ("slide_mm", "depth_mm", "dslide_mm", "ddepth_mm"):
            if key in msg and not isinstance(msg[key], (int, float)):
                raise ValueError(f"{key} must be a number")
        slide = float(msg.get("slide_mm", slide)) + float(msg.get("dslide_mm", 0.0))
        depth = float(msg.get("depth_mm", depth)) + float(msg.get("ddepth_mm", 0.0))
        if not (abs(slide) < 1e6 and abs(depth) < 1e6):
            raise ValueError("pose out of range")
        pose = Pose(slide, depth)
        if self.probe is not None:
            pose = self.probe.clamp(pose)
        self.target = pose
        if client is not None and isinstance(msg.get("id"), (str, int)):
            self.ack[client["id"]] = str(msg["id"])
        self.poke()

    async def save(self, ws) -> None:
        """Write the shown frame (``bmode.png``, ``frame.h5``) to a new folder."""
        if self.probe is None or self.probe.last is None:
            await ws.send_str(json.dumps({"type": "saved", "error": "no frame yet"}))
            return
        frame = self.probe.last.frame
        folder = next_folder(self.output, "frame")
        loop = asyncio.get_running_loop()
        try:
            paths = await loop.run_in_executor(None, save_frame, frame, folder)
        except (SceneError, OSError) as exc:
            await ws.send_str(json.dumps({"type": "saved", "error": str(exc)}))
            return
        print(f"sonofem live: saved {', '.join(str(p) for p in paths)}", file=sys.stderr,
              flush=True)
        await ws.send_str(json.dumps({"type": "saved", "paths": [str(p) for p in paths]}))

    async def record(self, on: bool) -> None:
        """Start recording frames, or stop and write ``sequence.h5`` (as ``elastography``)."""
        if on:
            self.recording = []
            await self.broadcast_json({"type": "recording", "on": True})
            return
        frames, self.recording = self.recording or [], None
        await self.broadcast_json({"type": "recording", "on": False})
        kept = compression_frames(frames)
        if len(kept) < 2:
            await self.broadcast_json({"type": "recorded", "error": (
                f"{len(frames)} frames recorded, {len(kept)} of them a compression (deeper "
                "each frame at the first frame's slide position): a sequence needs 2 or more")})
            return
        folder = next_folder(self.output, "sequence")
        loop = asyncio.get_running_loop()
        try:
            paths = await loop.run_in_executor(None, write_recording, kept, folder)
        except (SceneError, OSError) as exc:
            await self.broadcast_json({"type": "recorded", "error": str(exc)})
            return
        print(f"sonofem live: recorded {len(kept)} frames to {folder}", file=sys.stderr,
              flush=True)
        await self.broadcast_json({"type": "recorded", "paths": [str(p) for p in paths],
                                   "frames": len(kept), "recorded": len(frames)})

    # -- the render task --------------------------------------------------------------

    async def render_loop(self) -> None:
        """Make a frame whenever the target moved (or the display changed), send it."""
        loop = asyncio.get_running_loop()
        rendered_pose, sent_acks = None, {}
        while True:
            await self.wake.wait()
            self.wake.clear()
            if self.probe is None:
                continue
            pose = self.target
            same = rendered_pose == (pose.slide_mm, pose.depth_mm)
            acks = dict(self.ack)
            if same and acks != sent_acks:  # an input that did not move it (at a limit)
                self.redisplay = True
            if self.frozen or (same and not self.redisplay):
                continue
            sent_acks = acks
            received = time.perf_counter()
            if same:
                self.redisplay = False
                rendered = await loop.run_in_executor(self.pool, self.probe.redisplay)
            else:
                self.redisplay = False
                rendered = await loop.run_in_executor(self.pool, self.probe.render, pose)
            rendered_pose = (pose.slide_mm, pose.depth_mm)
            if self.recording is not None and not same and len(self.recording) < MAX_RECORDED:
                self.recording.append(rendered.frame)
            encode_start = time.perf_counter()
            self.frames += 1
            meta = dict(rendered.meta, type="frame", frame=self.frames, fps=round(self.fps, 2),
                        server_ms=1e3 * (encode_start - received))
            pixels = rendered.pixels.tobytes()
            for ws, client in list(self.clients.items()):
                if ws.closed:
                    continue
                head = json.dumps(dict(meta, ack=acks.get(client["id"]))).encode()
                data = struct.pack("<I", len(head)) + head + pixels
                if client["busy"]:  # still receiving a frame: it gets the newest one next
                    client["next"] = data
                    continue
                client["busy"] = True
                asyncio.ensure_future(_send(ws, client, data))
            meta["timings_ms"] = dict(meta["timings_ms"],
                                      encode=1e3 * (time.perf_counter() - encode_start))
            self.last_meta = meta
            self.frame_times.append(time.perf_counter())


MAX_RECORDED = 300
"""Frames kept while recording (each holds its scatterers, RF and image: about 1 MB)."""


def compression_frames(frames) -> list:
    """The recorded frames that form a compression: deeper each one, at the first's slide."""
    kept = []
    for f in frames:
        if kept and not np.allclose(f.scene.zone.position_mm, kept[0].scene.zone.position_mm):
            continue
        if not kept or f.depth_mm > kept[-1].depth_mm:
            kept.append(f)
    return kept


def write_recording(frames, folder) -> list[Path]:
    """``sequence.h5`` with the true motion (no speckle tracking), strain PNGs and GIF."""
    from sonofem import elastography
    from sonofem.io import elastography as elastography_io
    from sonofem.io.output import staged_directory

    seq = elastography.sequence_from_frames(frames, track=False)
    folder = Path(folder)
    with staged_directory(folder) as stage:
        names = [p.name for p in elastography_io.write_sequence(seq, stage)]
    return [folder / n for n in names]


async def _send(ws, client: dict, data: bytes) -> None:
    """Send a frame, then the newest one made meanwhile (frames in between are dropped)."""
    try:
        while data is not None:
            await ws.send_bytes(data)
            data = client.pop("next", None)
    except (ConnectionError, RuntimeError):
        pass  # the tab went away: its socket handler removes it
    finally:
        client["busy"] = False


# -- HTTP ------------------------------------------------------------------------------


def make_app(state: LiveState) -> web.Application:
    """The aiohttp application: ``/``, ``/static/*``, ``/ws``, ``/status``."""

    @web.middleware
    async def token_check(request, handler):
        if state.token is not None:
            given = request.query.get("token") or request.cookies.get("sonofem_live_token")
            if not given or not secrets.compare_digest(given, state.token):
                return web.Response(status=403, text="sonofem live: open the URL with its "
                                    "?token=... (printed in the terminal)\n")
        response = await handler(request)
        if state.token is not None and request.query.get("token"):
            response.set_cookie("sonofem_live_token", state.token, httponly=True,
                                samesite="Strict")
        return response

    async def index(request):
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def status(request):
        return web.json_response(state.status())

    async def socket(request):
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16, timeout=0.5)
        await ws.prepare(request)
        client = {"id": secrets.token_hex(4), "busy": False}
        state.clients[ws] = client
        log.info("tab %s connected (%d open)", client["id"], len(state.clients))
        try:
            await ws.send_str(json.dumps(dict(state.hello(), client=client["id"])))
            if state.probe is not None and state.probe.last is not None:
                state.redisplay = True  # the new tab gets the current frame
                state.poke()
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await state.handle(ws, client, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    log.warning("ignored a binary control message from %s", client["id"])
        except (ConnectionError, RuntimeError, asyncio.CancelledError):
            pass
        finally:
            state.clients.pop(ws, None)
            state.ack.pop(client["id"], None)
            log.info("tab %s closed (%d open)", client["id"], len(state.clients))
        return ws

    app = web.Application(middlewares=[token_check])
    app.router.add_get("/", index)
    app.router.add_get("/status", status)
    app.router.add_get("/ws", socket)
    app.router.add_static("/static/", STATIC, append_version=False)
    return app


# -- the whole command ----------------------------------------------------------------


class PortInUse(SceneError):
    """The requested port is taken."""


async def _start_site(app, host: str, port: int):
    # aiohttp >= 3.9 takes the shutdown timeout on the runner (the site's is deprecated)
    quick = {"shutdown_timeout": 0.5}
    on_runner = "shutdown_timeout" in inspect.signature(web.AppRunner.__init__).parameters \
        or "shutdown_timeout" in inspect.signature(web.BaseRunner.__init__).parameters
    runner = web.AppRunner(app, handle_signals=False, access_log=None,
                           **(quick if on_runner else {}))
    await runner.setup()
    site = web.TCPSite(runner, host, port, **({} if on_runner else quick))
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        if exc.errno in (98, 48, 10048):  # EADDRINUSE on Linux, macOS, Windows
            raise PortInUse(f"port {port} on {host} is in use: choose another --port "
                            "(--port 0 picks a free one)", "--port") from None
        raise SceneError(f"cannot listen on {host}:{port}: {exc.strerror}", "--host") from None
    sockets = site._server.sockets if site._server is not None else []  # noqa: SLF001
    bound = sockets[0].getsockname()[1] if sockets else port
    return runner, bound


def url_for(host: str, port: int, token: str | None) -> str:
    """The page's URL (with ``?token=`` when one is needed)."""
    shown = f"[{host}]" if ":" in host else host
    if host in ("0.0.0.0", "::"):
        import socket

        shown = socket.gethostname()
    return f"http://{shown}:{port}/" + (f"?token={token}" if token else "")


async def serve(scene, plan: LivePlan, *, host: str = "127.0.0.1", port: int = 8765,
                output: Path = Path("live"), script=None, prepare=None, build=None,
                progress=None, ready=None, info: dict | None = None) -> None:
    """Bind, start the precompute, serve until cancelled (Ctrl-C).

    Parameters
    ----------
    scene, plan
        The scene and what the response covers.
    host, port
        Where to listen; a host other than the loopback needs the printed token.
    output : Path
        Folder for saved frames.
    script : list of (t_s, slide_mm, depth_mm), optional
        A recorded trajectory to play once the response is ready.
    prepare : callable
        ``prepare()`` -> the estimate dict of
        :func:`sonofem.live.simulator.precompute_estimate` (run in a thread; a
        :class:`phantoms.SceneError` there is the scene the response cannot represent).
    build : callable
        ``build()`` -> the probe response (run in a thread).
    progress : callable
        ``progress(message)`` for the terminal.
    ready : callable, optional
        ``ready(url)`` once listening (tests, benchmarks).
    info : dict, optional
        Its ``"state"`` follows the phase (``precomputing``, ``ready``), for the caller's
        Ctrl-C message.
    """
    info = {} if info is None else info
    token = None if host in LOCAL_HOSTS else secrets.token_urlsafe(18)
    state = LiveState(scene, plan, output, token)
    state.wake = asyncio.Event()
    app = make_app(state)
    runner, bound = await _start_site(app, host, port)
    url = url_for(host, bound, token)
    print(f"sonofem live: open {url}", flush=True)
    if ready is not None:
        ready(url)
    renderer = asyncio.ensure_future(state.render_loop())
    try:
        info["state"] = "precomputing"
        await _precompute(state, prepare, build, progress)
        info["state"] = "ready"
        info["state_obj"] = state
        probe = LiveProbe(scene, state.response, plan)
        # one pressed frame before serving: it builds what the first frames would (the point
        # table of the response at the scatterers, PSF kernels, compiled kernels)
        state.phase = dict(state.phase, message="first frame (point table, kernels)")
        await state.broadcast_json({"type": "phase", "phase": state.phase})
        start = time.perf_counter()
        await asyncio.get_running_loop().run_in_executor(
            state.pool, probe.render, Pose(0.0, plan.max_depth_mm))
        progress(f"first frame in {time.perf_counter() - start:.1f} s")
        state.probe = probe
        state.phase = {"state": "ready", "message": "", "elapsed_s": state.phase["elapsed_s"]}
        await state.broadcast_json(state.hello())
        state.set_pose({"slide_mm": 0.0, "depth_mm": 0.0}, None)
        progress(f"ready: {url} (Ctrl-C stops)")
        if script:
            await _play(state, script, progress)
        await asyncio.Event().wait()  # until cancelled
    finally:
        renderer.cancel()
        await asyncio.gather(*(ws.close() for ws in list(state.clients)),
                             return_exceptions=True)  # every tab at once, 0.5 s at most
        await runner.cleanup()
        state.pool.shutdown(wait=False)


async def _in_thread(loop, fn, name: str):
    """``fn()`` in a daemon thread (Ctrl-C need not wait for it), awaited."""
    future = loop.create_future()

    def run():
        try:
            result, exc = fn(), None
        except BaseException as error:  # noqa: BLE001 - handed to the event loop
            result, exc = None, error
        try:
            loop.call_soon_threadsafe(_settle, future, result, exc)
        except RuntimeError:  # the loop is closed (Ctrl-C stopped the server): nobody waits;
            pass  # raising here printed "Exception in thread" into the command's last line

    threading.Thread(target=run, daemon=True, name=name).start()
    return future


async def _precompute(state: LiveState, prepare, build, progress) -> None:
    """Plan (estimate) then build the response in a thread; progress to terminal and tabs."""
    loop = asyncio.get_running_loop()
    start = time.perf_counter()
    state.phase = {"state": "precomputing", "message": "planning the probe response",
                   "elapsed_s": 0.0}
    try:
        future = await _in_thread(loop, prepare, "sonofem-live-plan")
        while not future.done():
            await asyncio.wait([future], timeout=0.5)
        est = future.result()
        if est.get("cached"):
            what = "reading the probe response from the cache"
        else:
            what = (f"precomputing the probe response: {est['dofs']:,} dofs, "
                    f"{est['top_dofs']:,} surface columns, {est['bytes'] / 1e6:.0f} MB, "
                    f"about {est['seconds']:.0f} s")
        progress(what)
        state.phase = {"state": "precomputing", "message": what, "elapsed_s": 0.0,
                       "estimate_s": est.get("seconds")}
        start = time.perf_counter()
        future = await _in_thread(loop, build, "sonofem-live-precompute")
        last_print = start
        while not future.done():
            await asyncio.wait([future], timeout=0.5)
            elapsed = time.perf_counter() - start
            state.phase["elapsed_s"] = round(elapsed, 1)
            await state.broadcast_json({"type": "phase", "phase": state.phase})
            if time.perf_counter() - last_print >= 5.0 and not future.done():
                progress(f"precompute: {elapsed:.0f} s elapsed")
                last_print = time.perf_counter()
        state.response = future.result()
    except SceneError as exc:
        state.phase = {"state": "error", "message": str(exc), "elapsed_s": 0.0}
        await state.broadcast_json({"type": "phase", "phase": state.phase})
        raise
    elapsed = time.perf_counter() - start
    state.phase["elapsed_s"] = round(elapsed, 1)
    progress(f"probe response ready in {elapsed:.1f} s")


def _settle(future, result, exc) -> None:
    if future.done():
        return
    if exc is not None:
        future.set_exception(exc)
    else:
        future.set_result(result)


async def _play(state: LiveState, script, progress) -> None:
    """Play a recorded trajectory: each (t_s, slide_mm, depth_mm) at its time."""
    progress(f"playing --script: {len(script)} poses over {script[-1][0]:.1f} s")
    start = time.perf_counter()
    for t, slide, depth in script:
        delay = t - (time.perf_counter() - start)
        if delay > 0:
            await asyncio.sleep(delay)
        state.set_pose({"slide_mm": slide, "depth_mm": depth}, None)
    progress("--script done; still serving (Ctrl-C stops)")


def load_script(path) -> list[tuple[float, float, float]]:
    """A recorded probe trajectory: JSON ``{"poses": [{"t_s", "slide_mm", "depth_mm"}]}``.

    Raises
    ------
    phantoms.SceneError
        Naming the file and the first bad entry.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise SceneError(f"cannot read {path}: {exc.strerror}", "--script") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path} is not JSON ({exc.msg}, line {exc.lineno})",
                         "--script") from None
    poses = data.get("poses") if isinstance(data, dict) else None
    if not isinstance(poses, list) or not poses:
        raise SceneError(f'{path} needs {{"poses": [{{"t_s": 0, "slide_mm": 0, '
                         '"depth_mm": 0}, ...]}', "--script")
    out, last = [], -1.0
    for i, p in enumerate(poses):
        try:
            t, s, d = (float(p[k]) for k in ("t_s", "slide_mm", "depth_mm"))
        except (TypeError, KeyError, ValueError):
            raise SceneError(f"{path}: poses[{i}] needs numbers t_s, slide_mm, depth_mm",
                             "--script") from None
        if t < last:
            raise SceneError(f"{path}: poses[{i}].t_s = {t:g} s goes back in time (after "
                             f"{last:g} s)", "--script")
        last = t
        out.append((t, s, d))
    return out

"""``sonofem live`` in a real headless Chromium (Debian's ``chromium``, DevTools protocol).

A tiny variant of examples/thesis_inclusion.json (12 mm block, 4 mm stiff cube, 6 mm
footprint, ``fast``: a precompute of a few seconds) is served by the real command;
the browser presses keys and the image it received must move as the physics says:

* pressing 1 mm raises the force readout to the response's force and moves the
  inclusion up by ``d - |u_y|`` (the probe face goes down ``d``, the inclusion's
  centre ``|u_y|``, both from :func:`sonofem.realtime.frame_at` at that pose);
* sliding 1 mm (at depth 0: a rigid move of the window over fixed scatterers) shifts
  the inclusion by -1 mm in the image's lateral coordinate.

The inclusion's position is the centroid of the pixels within 15 dB of white; the
tolerances are the pixel size (lateral) and two pixels (axial: the cube is
compressed a little, its centroid is not exactly its centre's displacement).
"""

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from sonofem.live.chromium import Chromium, find_chromium

ROOT = Path(__file__).resolve().parents[1]
INCLUSION_CENTRE_MM = (6.0, 7.0, 6.0)
SLIDE_MM, MAX_DEPTH_MM = 1.5, 1.0

needs_chromium = pytest.mark.skipif(find_chromium() is None,
                                    reason="chromium not installed (scripts/setup.sh adds it)")


def tiny_scene(path: Path, **fem) -> Path:
    """A 12 mm version of the thesis inclusion scene (same materials, scatterers)."""
    s = json.loads((ROOT / "examples" / "thesis_inclusion.json").read_text())
    s["Grid"]["Dimension"] = {"x": 12, "y": 12, "z": 12}
    tissue, inclusion = s["Grid"]["WeightingObject"]["GeomObj"]
    tissue.update(Position={"x": 6, "y": 6, "z": 6}, Size=12)
    inclusion.update(Position=dict(zip("xyz", INCLUSION_CENTRE_MM, strict=True)), Size=4)
    s["AcquisitionZone"]["Dimension"] = {"Width": 6, "Height": 1, "Depth": 8}
    s["AcquisitionZone"]["Position"] = {"x": 6, "y": 12, "z": 6}
    s["FEM"] = {"Footprint": {"Width": 6, "Height": 1}, "Preset": "fast", "Model": "linear",
                **fem}
    s["Indentation"] = 1.0
    path.write_text(json.dumps(s))
    return path


def start_live(scene: Path, tmp: Path, stderr=subprocess.PIPE):
    """The real command in a subprocess (its cache in ``tmp/cache``)."""
    env = dict(os.environ, SONOFEM_CACHE_DIR=str(tmp / "cache"), PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "sonofem.cli", "live", str(scene), "--port", "0",
         "--slide", str(SLIDE_MM), "--max-depth", str(MAX_DEPTH_MM), "-o", str(tmp / "saved")],
        cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=stderr, text=True)


def wait_url(proc) -> str:
    line = proc.stdout.readline()
    assert line.startswith("sonofem live: open http://127.0.0.1:"), (line, proc.stderr.read())
    return line.split()[-1]


def status(url: str) -> dict:
    with urllib.request.urlopen(url + "status", timeout=30) as r:
        return json.loads(r.read())


def wait_ready(url: str, timeout: float = 120.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = status(url)
        if s["state"] == "ready" and s["frames"] >= 1:
            return s
        assert s["state"] != "error", s["message"]
        time.sleep(0.2)
    raise TimeoutError("the live view did not get ready")


def stop(proc, log: Path | None = None) -> str:
    """Ctrl-C; the process's stderr."""
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    return log.read_text() if log is not None else err


def bright_centroid_mm(pixels, meta) -> tuple[float, float]:
    """(axial, lateral) centroid, mm, of the pixels within 15 dB of white (DR 50 dB)."""
    img = np.asarray(pixels, np.uint8).reshape(meta["height"], meta["width"])
    z, x = np.nonzero(img >= 255 * (1 - 15 / 50))
    dz, dx = pixel_mm(meta)
    return meta["axial_mm"][0] + z.mean() * dz, meta["lateral_mm"][0] + x.mean() * dx


def pixel_mm(meta) -> tuple[float, float]:
    return ((meta["axial_mm"][1] - meta["axial_mm"][0]) / (meta["height"] - 1),
            (meta["lateral_mm"][1] - meta["lateral_mm"][0]) / (meta["width"] - 1))


def physics(tmp: Path, scene_path: Path, slide_mm: float, depth_mm: float):
    """(force N, |u_y| of the inclusion's centre mm) from the real-time API itself."""
    import phantoms
    from sonofem import realtime
    from sonofem.live.simulator import make_plan

    scene = phantoms.load_scene(scene_path)
    plan = make_plan(scene, SLIDE_MM, 0.5, MAX_DEPTH_MM)
    old = os.environ.get("SONOFEM_CACHE_DIR")
    os.environ["SONOFEM_CACHE_DIR"] = str(tmp / "cache")  # the server's cache entry
    try:
        response = realtime.probe_response(scene, plan.slide_mm, max_depth_mm=MAX_DEPTH_MM)
    finally:
        if old is None:
            os.environ.pop("SONOFEM_CACHE_DIR")
        else:
            os.environ["SONOFEM_CACHE_DIR"] = old
    assert response.from_cache
    centre = realtime.footprint_centres(scene, [slide_mm])[0]
    frame = realtime.frame_at(scene, response, centre, depth_mm)
    u = frame.deformation.displacement_at(np.array([INCLUSION_CENTRE_MM]))[0]
    return frame.force_n, abs(float(u[1]))


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One server for the tests below (one precompute); the last test stops it."""
    tmp = tmp_path_factory.mktemp("live")
    scene = tiny_scene(tmp / "tiny.json")
    log = tmp / "stderr.txt"
    with open(log, "w") as stderr:
        proc = start_live(scene, tmp, stderr=stderr)
    try:
        url = wait_url(proc)
        wait_ready(url)
    except BaseException:
        stop(proc)
        raise
    yield {"proc": proc, "url": url, "tmp": tmp, "scene": scene, "log": log}
    if proc.poll() is None:
        stop(proc)


def set_pose(url: str, slide_mm: float, depth_mm: float) -> None:
    """Move the shared probe (as any tab would) and wait until the server shows it."""
    import aiohttp

    async def send():
        async with aiohttp.ClientSession() as session:
            ws = await session.ws_connect(url.replace("http", "ws") + "ws")
            await ws.send_str(json.dumps({"type": "pose", "slide_mm": slide_mm,
                                          "depth_mm": depth_mm}))
            await ws.close()

    asyncio.run(send())
    end = time.monotonic() + 20
    while (status(url)["pose"]["slide_mm"], status(url)["depth_mm"]) != (slide_mm, depth_mm):
        assert time.monotonic() < end
        time.sleep(0.05)


async def browse(url: str, shot: Path | None = None) -> dict:
    """Load the page, press 1 mm, release, slide 1 mm; the frames seen at each step."""
    seen = {}
    async with Chromium() as browser:
        await browser.open(url)
        await browser.wait_for("window.sonofemLive && sonofemLive.frames >= 1 "
                               "&& sonofemLive.meta.depth_mm === 0")

        async def grab(name, condition):
            await browser.wait_for(f"sonofemLive.meta && ({condition})")
            seen[name] = await browser.evaluate(
                "({meta: sonofemLive.meta, pixels: Array.from(sonofemLive.pixels), "
                "force: document.getElementById('force').textContent, "
                "frames: sonofemLive.frames, latencies: sonofemLive.latencies})")

        await grab("rest", "true")
        for _ in range(10):  # ArrowDown: 0.1 mm deeper each
            await browser.key("ArrowDown")
        await grab("pressed", "sonofemLive.meta.depth_mm > 0.999")
        if shot is not None:
            await browser.screenshot(shot)
        for _ in range(10):
            await browser.key("ArrowUp")
        for _ in range(2):  # ArrowRight: one 0.5 mm slide step each
            await browser.key("ArrowRight")
        await grab("slid", "sonofemLive.meta.depth_mm === 0 && sonofemLive.meta.slide_mm === 1")
        await asyncio.sleep(0.2)  # late console errors
        seen["errors"] = list(browser.errors)
    return seen


@needs_chromium
def test_live_in_chromium_follows_the_physics(live):
    url = live["url"]
    set_pose(url, 0.0, 0.0)
    seen = asyncio.run(browse(url))
    final = status(url)
    assert seen["errors"] == []
    rest, pressed, slid = seen["rest"], seen["pressed"], seen["slid"]
    dz, dx = pixel_mm(rest["meta"])

    force, uy = physics(live["tmp"], live["scene"], 0.0, 1.0)
    assert force > 0.05  # 1 mm into 50 kPa tissue: a quarter newton (0.254 N)
    # the readout shows the response's force (3 decimals) and /status the same number
    assert float(pressed["force"]) == pytest.approx(force, abs=5e-4)
    assert float(rest["force"]) == 0.0
    assert final["force_n"] == pytest.approx(0.0) and final["depth_mm"] == 0.0
    assert final["pose"]["slide_mm"] == 1.0 and final["frames"] >= 3

    z0, x0 = bright_centroid_mm(rest["pixels"], rest["meta"])
    z1, _ = bright_centroid_mm(pressed["pixels"], pressed["meta"])
    up = z0 - z1
    assert up > 0.3  # bright structures move up
    assert up == pytest.approx(1.0 - uy, abs=2 * dz)  # face down 1 mm, inclusion down |u_y|

    _, x2 = bright_centroid_mm(slid["pixels"], slid["meta"])
    assert x2 - x0 == pytest.approx(-1.0, abs=dx)  # probe +1 mm: tissue -1 mm in the image
    assert all(lat < 5000 for lat in slid["latencies"])  # every input got its frame


def test_live_tabs_malformed_messages_and_save(live):
    import aiohttp

    url, tmp_path = live["url"], live["tmp"]
    set_pose(url, 0.0, 0.0)

    async def tabs():
        ws_url = url.replace("http", "ws") + "ws"
        async with aiohttp.ClientSession() as session:
            a = await session.ws_connect(ws_url)
            b = await session.ws_connect(ws_url)
            for bad in ("not json", "[1, 2]", '{"type": "pose", "depth_mm": "deep"}',
                        '{"type": "teleport"}', '{"type": "display", "gain_db": 1e9}'):
                await a.send_str(bad)
            await a.send_str(json.dumps({"type": "pose", "id": 7, "depth_mm": 0.5}))
            got = {}
            for name, ws in (("a", a), ("b", b)):  # both tabs get the pressed frame
                while name not in got:
                    msg = await asyncio.wait_for(ws.receive(), 10)
                    if msg.type == aiohttp.WSMsgType.BINARY:
                        n = int.from_bytes(msg.data[:4], "little")
                        meta = json.loads(msg.data[4:4 + n])
                        if meta["depth_mm"] == 0.5:
                            got[name] = meta
            await b.close()  # a tab that goes away costs nothing
            await a.send_str(json.dumps({"type": "save"}))
            while True:
                msg = await asyncio.wait_for(a.receive(), 20)
                if msg.type == aiohttp.WSMsgType.TEXT and json.loads(msg.data)["type"] \
                        == "saved":
                    saved = json.loads(msg.data)
                    break
            # record a compression: 3 frames pressed 0.25 mm apart
            await a.send_str(json.dumps({"type": "record", "on": True}))
            for d in (0.25, 0.5, 0.75):
                await a.send_str(json.dumps({"type": "pose", "id": f"r{d}", "depth_mm": d}))
                while True:  # wait for that frame before the next press
                    msg = await asyncio.wait_for(a.receive(), 20)
                    if msg.type == aiohttp.WSMsgType.BINARY and f'"ack": "r{d}"' in \
                            msg.data[4:4 + int.from_bytes(msg.data[:4], "little")].decode():
                        break
            await a.send_str(json.dumps({"type": "record", "on": False}))
            while True:
                msg = await asyncio.wait_for(a.receive(), 60)
                if msg.type == aiohttp.WSMsgType.TEXT and json.loads(msg.data)["type"] \
                        == "recorded":
                    recorded = json.loads(msg.data)
                    break
            await a.close()
            return got, saved, recorded

    got, saved, recorded = asyncio.run(tabs())
    after = status(url)
    assert got["a"]["ack"] == "7" and got["b"]["ack"] is None
    assert after["state"] == "ready" and after["depth_mm"] == 0.75  # the last press
    log = live["log"].read_text()
    assert log.count("ignored a malformed control message") == 5, log
    import h5py

    folder = tmp_path / "saved" / "frame_000"
    assert [Path(p) for p in saved["paths"]] == [folder / "bmode.png", folder / "frame.h5"]
    with h5py.File(folder / "frame.h5") as h5:  # as `sonofem run` writes it
        assert h5.attrs["depth_mm"] == 0.5
        assert h5.attrs["force_N"] == pytest.approx(got["a"]["force_n"], rel=1e-12)
        assert h5["bmode"].shape == (got["a"]["height"], got["a"]["width"])

    # the recorded compression, as `sonofem elastography` writes it, truth included
    assert recorded.get("frames") == 3, recorded
    seq_path = tmp_path / "saved" / "sequence_000" / "sequence.h5"
    assert str(seq_path) in recorded["paths"]
    force, uy = physics(tmp_path, live["scene"], 0.0, 1.0)
    with h5py.File(seq_path) as h5:
        np.testing.assert_allclose(h5["frames/depth_mm"][()], [0.25, 0.5, 0.75])
        np.testing.assert_allclose(h5["frames/force_n"][()], force * np.array([0.25, 0.5, 0.75]),
                                   rtol=1e-9)  # linear response: force proportional to depth
        depth, lateral = h5["axes/depth_mm"][()], h5["axes/lateral_mm"][()]
        u = h5["truth/displacement_mm"][()]  # (2 pairs, axial/lateral, Nz, Nx)
    # frame 0 sees the inclusion's centre 5 - 0.25 (1 - |u_y|/mm) mm deep; each 0.25 mm
    # step moves it 0.25 (1 - |u_y|/mm) mm up (axial displacement negative)
    step = 0.25 * (1.0 - uy)
    i = int(np.argmin(np.abs(depth - (12.0 - INCLUSION_CENTRE_MM[1] - step))))
    j = int(np.argmin(np.abs(lateral)))
    assert u[0, 0, i, j] == pytest.approx(-step, abs=0.02)


def test_live_bad_input_exits_2_with_one_line(live, tmp_path):
    port = live["url"].rsplit(":", 1)[1].strip("/")  # held by the running server
    busy = subprocess.run([sys.executable, "-m", "sonofem.cli", "live", str(live["scene"]),
                           "--port", port], capture_output=True, text=True, timeout=60)
    assert busy.returncode == 2
    assert busy.stderr.strip().splitlines() == [
        f"sonofem: error: --port: port {port} on 127.0.0.1 is in use: choose another --port "
        "(--port 0 picks a free one)"]

    contact = tiny_scene(tmp_path / "contact.json", Patch="contact")
    proc = start_live(contact, tmp_path)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    lines = [x for x in err.strip().splitlines() if not x.startswith("[sonofem")]
    assert len(lines) == 1 and "FEM.Patch" in lines[0] and "sonofem run" in lines[0], err


def test_live_ctrl_c_during_precompute(tmp_path):
    scene = tiny_scene(tmp_path / "tiny.json")
    proc = start_live(scene, tmp_path)
    wait_url(proc)
    while "precomputing the probe response" not in proc.stderr.readline():
        pass
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1].startswith(
        "sonofem live: interrupted during the precompute; nothing was written")
    cache = tmp_path / "cache"
    assert not cache.exists() or not any(cache.rglob("*.h5"))  # no cache entry, complete or not


def test_live_script_plays_a_trajectory(live, tmp_path):
    script = tmp_path / "path.json"
    script.write_text(json.dumps({"poses": [{"t_s": 0.0, "slide_mm": -0.5, "depth_mm": 0.2},
                                            {"t_s": 0.3, "slide_mm": 0.5, "depth_mm": 0.6}]}))
    env = dict(os.environ, SONOFEM_CACHE_DIR=str(live["tmp"] / "cache"), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(  # the shared server's cache entry: no precompute
        [sys.executable, "-m", "sonofem.cli", "live", str(live["scene"]), "--port", "0",
         "--slide", str(SLIDE_MM), "--max-depth", str(MAX_DEPTH_MM), "--script", str(script)],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = wait_url(proc)
        end = time.monotonic() + 60
        while "--script done" not in (line := proc.stderr.readline()):
            assert line and time.monotonic() < end
        while status(url)["depth_mm"] != 0.6:  # the last pose's frame
            assert time.monotonic() < end
            time.sleep(0.05)
        final = status(url)
    finally:
        stop(proc)
    assert final["pose"]["slide_mm"] == 0.5 and final["force_n"] > 0
    assert proc.returncode == 0


@pytest.mark.parametrize("text, says", [
    ("{", "is not JSON"), ('{"poses": []}', 'needs {"poses"'),
    ('{"poses": [{"t_s": 0, "slide_mm": 0}]}', "poses[0] needs numbers"),
    ('{"poses": [{"t_s": 1, "slide_mm": 0, "depth_mm": 0}, '
     '{"t_s": 0, "slide_mm": 0, "depth_mm": 0}]}', "goes back in time")])
def test_live_script_errors_name_the_entry(tmp_path, text, says):
    from phantoms import SceneError
    from sonofem.live.server import load_script

    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SceneError, match="--script") as err:
        load_script(path)
    assert says in str(err.value)


def test_live_other_interface_needs_the_token(live, tmp_path):
    import urllib.error

    env = dict(os.environ, SONOFEM_CACHE_DIR=str(live["tmp"] / "cache"), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sonofem.cli", "live", str(live["scene"]), "--port", "0",
         "--host", "0.0.0.0", "--slide", str(SLIDE_MM), "--max-depth", str(MAX_DEPTH_MM)],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        shown = proc.stdout.readline().split()[-1]
        base, token = shown.split("?token=")
        local = "http://127.0.0.1:" + base.rsplit(":", 1)[1]
        with pytest.raises(urllib.error.HTTPError) as denied:
            urllib.request.urlopen(local + "status", timeout=30)
        with urllib.request.urlopen(f"{local}status?token={token}", timeout=30) as r:
            allowed = json.loads(r.read())
        with pytest.raises(urllib.error.HTTPError) as wrong:
            urllib.request.urlopen(f"{local}?token=x{token}", timeout=30)
    finally:
        stop(proc)
    codes = [denied.value.code, wrong.value.code]
    denied.value.close()
    wrong.value.close()
    assert len(token) >= 20 and codes == [403, 403]
    assert "state" in allowed


def test_live_ctrl_c_stops_the_server_cleanly(live):
    """Last of the shared server's tests: still serving after them, it stops on Ctrl-C."""
    proc = live["proc"]
    assert proc.poll() is None
    err = stop(proc, live["log"])
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("sonofem live: stopped (")


def test_live_display_range_wider_than_the_scene_shows_more():
    # the live view's dynamic range knob re-maps the display envelope (imaging.Image.bmode):
    # at 80 dB every pixel between -79 and -51 dB (20 log10 A / A_max), black at the scene's
    # 50 dB, takes a grey level; at the scene's own range the pixels are those of bmode_db
    from imaging import bmode as bm
    from sonofem.live.simulator import display_pixels

    rng = np.random.default_rng(3)
    env = rng.rayleigh(size=(60, 40)) * np.logspace(0, -4, 60)[:, None]  # 80 dB fall-off
    level = 20 * np.log10(env / env.max())
    between = (level > -79) & (level < -51)
    db50 = bm.remap_bmode(env, float(env.max()), dynamic_range_db=50.0)
    db80 = bm.remap_bmode(env, float(env.max()), dynamic_range_db=80.0)
    assert between.mean() > 0.2
    assert np.all(display_pixels(db50, 0.0, 50.0)[between] == 0)
    assert np.all(display_pixels(db80, 0.0, 80.0)[between] > 0)
    scene_range = bm.log_compress(env, float(env.max()), 50.0)
    np.testing.assert_array_equal(display_pixels(db50, 0.0, 50.0),
                                  display_pixels(scene_range, 0.0, 50.0))

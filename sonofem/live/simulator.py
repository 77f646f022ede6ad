"""The probe of the live view: its pose, the real-time frame there, and what is saved.

Only the public real-time API is used (:func:`sonofem.realtime.probe_response`,
:func:`sonofem.realtime.frame_at`, :func:`sonofem.realtime.footprint_centres`), so
whatever response that API serves (today the exact linear condensed response) is
what the live view shows. No web code here: :mod:`sonofem.live.server` drives it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from phantoms import Scene, SceneError
from sonofem import realtime

UNSUPPORTED = {
    "rock": "rock (tilt about the lateral axis) is not supported by the real-time response: "
            "it refuses a tilted face",
    "fan": "fan (tilt about the elevation axis) is not supported by the real-time response: "
           "it refuses a tilted face",
    "turn": "turn is fixed at the scene's angle: each turn about the normal is its own "
            "precompute (set it in AcquisitionZone.Rotation)",
}
"""Pose axes the live view cannot move, with the reason shown beside their controls."""


@dataclass(frozen=True)
class LivePlan:
    """What the live view's probe response covers.

    Attributes
    ----------
    slide_mm : (n,) ndarray
        Lateral offsets (mm) from the scene's probe position the probe can slide to
        (the footprint's edges must be mesh nodes: the precomputed path's steps).
    max_depth_mm : float
        Deepest press, mm.
    """

    slide_mm: np.ndarray
    max_depth_mm: float

    @property
    def step_mm(self) -> float:
        """Slide step, mm."""
        return float(self.slide_mm[1] - self.slide_mm[0]) if len(self.slide_mm) > 1 else 0.0


def make_plan(scene: Scene, slide_range_mm: float, step_mm: float,
              max_depth_mm: float | None) -> LivePlan:
    """The slide offsets ``-range .. +range`` (mm, every ``step_mm``) and the press range.

    Raises
    ------
    phantoms.SceneError
        For a non-positive step, a negative range or depth.
    """
    if step_mm <= 0:
        raise SceneError(f"the slide step must be > 0 mm, got {step_mm:g}", "--step")
    if slide_range_mm < 0:
        raise SceneError(f"the slide range must be >= 0 mm, got {slide_range_mm:g}", "--slide")
    n = int(np.floor(slide_range_mm / step_mm + 1e-9))
    slide = np.round(np.arange(-n, n + 1) * step_mm, 12)
    if max_depth_mm is None:
        max_depth_mm = max(scene.indentation_mm or 0.0, 2.5)
    if max_depth_mm <= 0:
        raise SceneError(f"the press range must be > 0 mm, got {max_depth_mm:g}", "--max-depth")
    return LivePlan(slide, float(max_depth_mm))


def precompute_estimate(scene: Scene, plan: LivePlan) -> dict:
    """Sizes of the probe response before computing it, and whether it is cached.

    Returns
    -------
    dict
        ``dofs``, ``top_dofs``, ``bytes`` (of the condensed arrays), ``cached`` (bool)
        and ``seconds``: a rough time, scaled from the measured thesis precomputes
        (docs/bench-realtime.md: 79,443 dofs 7 s, 247,779 dofs 65 s on 2 cores) plus
        :data:`CHILD_START_S`.
    """
    from fem.realtime import cache
    from fem.realtime.plan import plan_response

    centres = realtime.footprint_centres(scene, plan.slide_mm)
    planned = plan_response(scene, centres, max_depth_mm=plan.max_depth_mm)
    est = planned.estimate()
    key = cache.cache_key(planned.description(scene.phantom))
    cached = cache.entry_path(key, None).is_file()
    seconds = 7.0 * (est["dofs"] / 79443.0) ** 1.95  # power law through the two figures
    seconds += CHILD_START_S  # the precompute's own process imports dolfinx first
    return {"dofs": est["dofs"], "top_dofs": est["top_dofs"], "bytes": est["bytes"],
            "cached": bool(cached), "seconds": 0.1 if cached else float(seconds)}


CHILD_START_S = 4.0
"""Start of the precompute's child process, s (its imports: 4.0-4.5 s measured, loaded)."""


@dataclass
class Pose:
    """The probe's pose: lateral slide (mm, from the scene's position) and press (mm)."""

    slide_mm: float = 0.0
    depth_mm: float = 0.0


@dataclass
class Rendered:
    """One live frame: the pipeline frame, its display pixels and their description."""

    frame: object
    pixels: np.ndarray  # (pixels_axial, pixels_lateral) uint8, gain and dynamic range applied
    meta: dict = field(default_factory=dict)


class LiveProbe:
    """The simulated probe on the scene: moves, frames, saves (thread-safe renders).

    Parameters
    ----------
    scene : Scene
    response : object
        From :func:`sonofem.realtime.probe_response` for ``plan``'s path.
    plan : LivePlan
    """

    def __init__(self, scene: Scene, response, plan: LivePlan):
        self.scene, self.response, self.plan = scene, response, plan
        self.centres = realtime.footprint_centres(scene, plan.slide_mm)
        self.gain_db = 0.0
        self.dynamic_range_db = float(scene.imaging.dynamic_range_db)
        self._lock = threading.Lock()
        self.last: Rendered | None = None

    def clamp(self, pose: Pose) -> Pose:
        """The nearest pose the response serves (slide on its steps, depth in range)."""
        slide = self.plan.slide_mm
        i = int(np.argmin(np.abs(slide - float(pose.slide_mm))))
        depth = float(np.clip(float(pose.depth_mm), 0.0, self.plan.max_depth_mm))
        return Pose(float(slide[i]), round(depth, 6))

    def render(self, pose: Pose) -> Rendered:
        """The frame at ``pose`` (clamped), with display pixels and its readouts."""
        pose = self.clamp(pose)
        i = int(np.argmin(np.abs(self.plan.slide_mm - pose.slide_mm)))
        with self._lock:
            start = time.perf_counter()
            frame = realtime.frame_at(self.scene, self.response, self.centres[i], pose.depth_mm)
            total = time.perf_counter() - start
            rendered = self._display(frame, pose, total)
            self.last = rendered
        return rendered

    def redisplay(self) -> Rendered | None:
        """The last frame again with the current gain and dynamic range (no new frame)."""
        with self._lock:
            if self.last is None:
                return None
            last = self.last
            self.last = self._display(last.frame, Pose(last.meta["slide_mm"],
                                                       last.meta["depth_mm"]),
                                      last.meta["timings_ms"]["frame"] / 1e3)
            return self.last

    def _display(self, frame, pose: Pose, frame_s: float) -> Rendered:
        start = time.perf_counter()
        # re-mapped from the display envelope, not from bmode_db (clipped at the scene's
        # range): a wider range than the scene's shows what lies below it
        pixels = display_pixels(frame.image.bmode(self.gain_db, self.dynamic_range_db), 0.0,
                                self.dynamic_range_db)
        img = frame.image
        timings = {k: 1e3 * v for k, v in frame.timings_s.items()}
        timings["frame"] = 1e3 * frame_s
        timings["display"] = 1e3 * (time.perf_counter() - start)
        centre = self.centres[int(np.argmin(np.abs(self.plan.slide_mm - pose.slide_mm)))]
        meta = {
            "slide_mm": pose.slide_mm, "depth_mm": pose.depth_mm,
            "force_n": 0.0 if frame.force_n is None else float(frame.force_n),
            "centre_xz_mm": [float(centre[0]), float(centre[1])],
            "turn_deg": turn_deg(self.scene),
            "width": int(pixels.shape[1]), "height": int(pixels.shape[0]),
            "lateral_mm": [float(img.lateral_mm[0]), float(img.lateral_mm[-1])],
            "axial_mm": [float(img.depth_mm[0]), float(img.depth_mm[-1])],
            "gain_db": self.gain_db, "dynamic_range_db": self.dynamic_range_db,
            "timings_ms": timings,
        }
        return Rendered(frame, pixels, meta)

    def limits(self) -> dict:
        """The pose ranges for the page's controls."""
        zone = self.scene.zone
        lateral = np.asarray(zone.lateral_direction, float)
        return {"slide_mm": [float(self.plan.slide_mm[0]), float(self.plan.slide_mm[-1])],
                "step_mm": self.plan.step_mm, "max_depth_mm": self.plan.max_depth_mm,
                "unsupported": UNSUPPORTED, "turn_deg": turn_deg(self.scene),
                # the top view: block (x, z), the path's centres, the zone's footprint
                "block_xz_mm": [float(self.scene.grid.dimension_mm[0]),
                                float(self.scene.grid.dimension_mm[2])],
                "path_xz_mm": [[float(x), float(z)] for x, z in self.centres],
                "zone_mm": [float(zone.width_mm), float(zone.height_mm)],
                "lateral_xz": [float(lateral[0]), float(lateral[2])]}


def display_pixels(bmode_db: np.ndarray, gain_db: float, dynamic_range_db: float) -> np.ndarray:
    """Grey levels of a B-mode image: ``gain_db + bmode_db`` over ``[-DR, 0]`` dB to 0-255.

    Parameters
    ----------
    bmode_db : (pixels_axial, pixels_lateral) ndarray
        dB, 0 at the image's maximum.
    gain_db, dynamic_range_db : float
        dB.

    Returns
    -------
    (pixels_axial, pixels_lateral) ndarray of uint8
    """
    scaled = (np.asarray(bmode_db, float) + gain_db + dynamic_range_db) / dynamic_range_db
    return np.rint(255.0 * np.clip(scaled, 0.0, 1.0)).astype(np.uint8)


def turn_deg(scene: Scene) -> float:
    """The probe's turn about the surface normal, degrees (0 when aligned or unposable)."""
    from phantoms.pose import MAX_TILT_DEG, push_pose

    try:
        return float(push_pose(scene.zone, MAX_TILT_DEG).turn_deg)
    except SceneError:
        return 0.0


def save_frame(frame, folder) -> list[Path]:
    """``bmode.png`` and ``frame.h5`` of one frame, as ``sonofem run`` writes them.

    The folder appears complete or not at all (:func:`sonofem.io.output.staged_directory`).
    """
    from sonofem.io import frame as frame_io
    from sonofem.io.output import staged_directory

    folder = Path(folder)
    with staged_directory(folder) as stage:
        frame_io.write_frame_png(frame, stage / "bmode.png")
        frame_io.write_frame_h5(frame, stage / "frame.h5")
    return [folder / "bmode.png", folder / "frame.h5"]


def next_folder(root, prefix: str) -> Path:
    """``root/prefix_NNN``: the first number not taken."""
    root = Path(root)
    for i in range(10000):
        path = root / f"{prefix}_{i:03d}"
        if not path.exists():
            return path
    raise SceneError(f"{root} holds 10000 {prefix} folders: choose another --output", "--output")


def scene_with_preset(scene: Scene, preset: str | None) -> Scene:
    """``scene`` with ``FEM.Preset`` replaced (None keeps it)."""
    if not preset:
        return scene
    return replace(scene, fem=replace(scene.fem, preset=preset))

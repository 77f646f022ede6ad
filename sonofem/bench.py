"""The speed-accuracy trade of a scene: which element, mesh and solver to choose.

:func:`tradeoff` solves the scene for every :class:`Config` (mesh resolution x
element x solver), times it, and compares it with a converged reference (the
``accurate`` preset on a finer mesh, solved once per run): (a) the displacement of
the zone's scatterers at their reference positions (RMS and max, um) and (b) the
B-mode image (normalised cross-correlation of the envelopes, and the
probe-to-inclusion distance when the scene has a bright inclusion).
:func:`density_study` and :func:`image_size_study` time the scatterer and B-mode
stages; :func:`run` does all of it for ``sonofem bench`` and writes the Pareto plot.
The configurations and the memory plan are :mod:`sonofem.bench_configs`;
benchmarks/bench_tradeoff.py drives this engine for docs/bench-tradeoff.md.
"""

from __future__ import annotations

import json
import os
import threading
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from imaging import metrics
from phantoms import Scene, SceneError
from sonofem import analysis, pipeline
from sonofem.bench_configs import (  # noqa: F401  (sonofem.bench's API: bench.Config, ...)
    CG_GAMG,
    MEMORY_BUDGET,
    MUMPS,
    MUMPS_MB_AT_27K,
    MUMPS_MB_EXPONENT,
    REFERENCE_LADDER,
    Config,
    Result,
    available_memory_mb,
    configurations,
    estimated_dofs,
    estimated_memory_mb,
    plan_memory,
    reference_config,
)


class _PeakMemory:
    """Samples the resident set size (``/proc/self/statm``) in a thread; peak in MB."""

    def __init__(self, interval_s: float = 0.005):
        self.interval_s = interval_s
        self.page_mb = os.sysconf("SC_PAGE_SIZE") / 2**20

    def _rss_mb(self) -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self.page_mb

    def __enter__(self):
        self.start_mb = self.peak_mb = self._rss_mb()
        self._stop = threading.Event()

        def sample():
            while not self._stop.is_set():
                self.peak_mb = max(self.peak_mb, self._rss_mb())
                self._stop.wait(self.interval_s)

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak_mb = max(self.peak_mb, self._rss_mb())

    @property
    def increase_mb(self) -> float:
        """Peak RSS above the level at entry, MB."""
        return self.peak_mb - self.start_mb


def _high_water_mb() -> float:
    """Peak RSS of this process image (``VmHWM``, reset by exec, unlike ``ru_maxrss``), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def timed_solve(scene: Scene, config: Config, depth_mm: float, repeats: int = 1):
    """Solve ``scene`` with ``config``: (deformation, median wall s, peak extra MB).

    The first solve compiles the forms (cached on disk); with ``repeats > 1`` it is
    not timed. P1's locking warning is silenced (it is what is measured).
    """
    import fem

    configured = config.apply(scene)
    times, peak = [], 0.0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="element P1 locks")
        if repeats > 1:
            fem.solve(configured, depths=depth_mm)
        for _ in range(max(1, repeats)):
            with _PeakMemory() as memory:
                start = time.perf_counter()
                deformation = fem.solve(configured, depths=depth_mm)
                times.append(time.perf_counter() - start)
            peak = max(peak, memory.increase_mb)
    return deformation, float(np.median(times)), peak


def has_bright_inclusion(scene: Scene, ratio: float = 3.0, clearance_mm: float = 1.0) -> bool:
    """Whether the zone images an inclusion whose top edge can be measured.

    That needs an object ``ratio`` x more echogenic than the tissue under the probe
    (the thesis's inclusion is 10 x), inside the imaged zone, and starting at least
    ``clearance_mm`` below the probe face (a bright skin layer is not an inclusion).
    """
    from phantoms.zone import zone_intersects_boxes

    zone = scene.zone
    below = np.asarray(zone.position_mm, float) + 0.5 * zone.depth_direction
    tissue = float(scene.phantom.weight(below[None, :])[0])
    dim = scene.grid.dimension_mm
    for o in scene.phantom.objects:
        if o.value < ratio * tissue:
            continue
        lo, hi = o.bounds_mm(dim)
        if not zone_intersects_boxes(zone, lo, hi)[0]:
            continue
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        if zone.world_to_probe(corners)[:, 2].min() >= clearance_mm:
            return True
    return False


def inclusion_distance_mm(scene: Scene, image) -> float:
    """Probe-to-inclusion distance on the image, mm (NaN without a bright inclusion)."""
    if not has_bright_inclusion(scene):
        return float("nan")
    return analysis.bright_extent_mm(image)[0]


@dataclass(frozen=True)
class Reference:
    """What the comparisons need from the reference solve (saved once per run).

    Attributes
    ----------
    label : str
        The reference configuration's :attr:`Config.label`.
    born_mm : (N, 3) ndarray
        Reference positions of the zone's scatterers (reference frame), world mm.
    displacement_mm : (N, 3) ndarray
        The reference displacement there, mm.
    envelope : (M, K) ndarray
        Envelope of the reference B-mode frame.
    inclusion_mm : float
        Probe-to-inclusion distance on the reference image, mm (NaN without one).
    wall_s, dofs, force_n
        Cost and reaction force (N) of the reference solve.
    """

    label: str
    born_mm: np.ndarray
    displacement_mm: np.ndarray
    envelope: np.ndarray
    inclusion_mm: float
    wall_s: float
    dofs: int
    force_n: float

    def save(self, path) -> None:
        """Write to an ``.npz`` file."""
        np.savez(path, **{k: np.asarray(v) for k, v in self.__dict__.items()})

    @classmethod
    def load(cls, path) -> Reference:
        """Read what :meth:`save` wrote."""
        with np.load(path) as data:
            raw = {k: data[k] for k in data.files}
        return cls(str(raw["label"]), raw["born_mm"], raw["displacement_mm"], raw["envelope"],
                   float(raw["inclusion_mm"]), float(raw["wall_s"]), int(raw["dofs"]),
                   float(raw["force_n"]))


def solve_reference(scene: Scene, depth_mm: float, config: Config) -> Reference:
    """Solve the reference configuration once and keep what the comparisons need."""
    deformation, wall, _ = timed_solve(scene, config, depth_mm)
    frame = pipeline.simulate(scene, deformation=deformation)
    born = analysis.reference_positions_mm(scene.grid, frame.scatterers)
    return Reference(config.label, born, deformation.displacement_at(born),
                     np.asarray(frame.image.envelope), inclusion_distance_mm(scene, frame.image),
                     wall, deformation.dofs, deformation.reaction_force_n)


def measure(scene: Scene, config: Config, reference: Reference, depth_mm: float,
            repeats: int = 1, *, process_peak: bool = False) -> Result:
    """Cost and error of ``config`` against ``reference`` in this process.

    ``peak_mb`` is the RSS increase during the solve, a lower bound (memory freed
    by earlier solves is reused), or with ``process_peak`` the process's max RSS
    right after the solves (what :func:`measure_isolated` uses in a fresh process).
    """
    deformation, wall, peak = timed_solve(scene, config, depth_mm, repeats)
    if process_peak:
        peak = _high_water_mb()
    err_um = 1e3 * np.linalg.norm(
        deformation.displacement_at(reference.born_mm) - reference.displacement_mm, axis=1)
    frame = pipeline.simulate(scene, deformation=deformation)
    distance = inclusion_distance_mm(scene, frame.image)
    return Result(
        config=config, dofs=deformation.dofs, wall_s=wall, peak_mb=peak,
        force_n=deformation.reaction_force_n,
        rms_um=float(np.sqrt(np.mean(err_um**2))), max_um=float(err_um.max()),
        ncc=metrics.ncc(frame.image.envelope, reference.envelope),
        inclusion_mm=distance, inclusion_error_mm=distance - reference.inclusion_mm,
    )


_CHILD = """
import json, pickle, sys
from sonofem import bench
scene = pickle.load(open(sys.argv[1], "rb"))
config = bench.Config(**json.loads(sys.argv[2]))
r = bench.measure(scene, config, bench.Reference.load(sys.argv[3]), float(sys.argv[4]),
                  int(sys.argv[5]), process_peak=True)
print(json.dumps({k: v for k, v in r.__dict__.items() if k != "config"}))
"""


def measure_isolated(scene_pickle, config: Config, reference_npz, depth_mm: float,
                     repeats: int = 1) -> Result:
    """:func:`measure` in a fresh Python process; ``peak_mb`` is its peak RSS after the solve.

    That includes the imports (about 200 MB of Python, dolfinx and PETSc).
    """
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(root), os.environ.get("PYTHONPATH", "")]), OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(scene_pickle), json.dumps(config.__dict__),
         str(reference_npz), repr(float(depth_mm)), str(int(repeats))],
        capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark of {config.label} failed:\n{proc.stderr[-2000:]}")
    return Result(config=config, **json.loads(proc.stdout.strip().splitlines()[-1]))


def scene_depth_mm(scene: Scene) -> float:
    """The scene's indentation (mm); a Force scene is refused (benchmark a depth)."""
    if not scene.indentation_mm:
        raise SceneError("the benchmark needs a scene with an Indentation > 0 mm "
                         "(the reference and every configuration are solved at that depth)",
                         "Indentation")
    return float(scene.indentation_mm)


def tradeoff(scene: Scene, configs, reference: Config, *, repeats: int = 1, workdir=None):
    """(Reference, list of Result) for every configuration at the scene's depth.

    The reference is solved once, here. With ``workdir`` (a folder) each
    configuration runs in its own process (:func:`measure_isolated`, true peak
    memory) and the reference is kept there as ``reference.npz``; without, all run
    in this process (:func:`measure`).
    """
    import pickle

    depth = scene_depth_mm(scene)
    ref = solve_reference(scene, depth, reference)
    if workdir is None:
        return ref, [measure(scene, c, ref, depth, repeats) for c in configs]
    work = Path(workdir)
    ref.save(work / "reference.npz")
    (work / "scene.pickle").write_bytes(pickle.dumps(scene))
    return ref, [measure_isolated(work / "scene.pickle", c, work / "reference.npz", depth,
                                  repeats) for c in configs]


def symmetry_saving(scene: Scene, config: Config, *, repeats: int = 1) -> dict:
    """Cost of the symmetric part against the full model, and their difference.

    Returns
    -------
    dict
        ``symmetric_s`` and ``full_s`` (median wall s), ``symmetric_dofs``,
        ``full_dofs``, ``max_difference_um`` and ``max_displacement_um`` (over the
        zone's scatterers at their reference positions), ``force_difference``
        (relative).
    """
    depth = scene_depth_mm(scene)
    sym, sym_s, _ = timed_solve(scene, replace(config, symmetry=True), depth, repeats)
    full, full_s, _ = timed_solve(scene, replace(config, symmetry=False), depth, repeats)
    frame = pipeline.simulate(scene, deformation=sym)
    born = analysis.reference_positions_mm(scene.grid, frame.scatterers)
    u_sym, u_full = sym.displacement_at(born), full.displacement_at(born)
    return {"symmetric_s": sym_s, "full_s": full_s, "symmetric_dofs": sym.dofs,
            "full_dofs": full.dofs,
            "max_difference_um": 1e3 * float(np.abs(u_sym - u_full).max()),
            "max_displacement_um": 1e3 * float(np.abs(u_full).max()),
            "force_difference": sym.reaction_force_n / full.reaction_force_n - 1}


def speckle_region(scene: Scene, image, margin_mm: float = 1.0) -> np.ndarray:
    """(M, K) bool mask of the envelope where the tissue is that under the probe.

    Points whose echogenicity equals the tissue's just under the probe, at least
    ``margin_mm`` away from any other object and from the probe face, in the
    reference (undeformed) frame.
    """
    from scipy.ndimage import binary_erosion

    depth, lateral = np.meshgrid(image.rf_depth_mm, image.rf_lateral_mm, indexing="ij")
    probe = np.stack([lateral.ravel(), np.zeros(depth.size), depth.ravel()], axis=1)
    weight = scene.phantom.weight(scene.zone.probe_to_world(probe)).reshape(depth.shape)
    below = np.asarray(scene.zone.position_mm, float) + 0.5 * scene.zone.depth_direction
    mask = np.isclose(weight, scene.phantom.weight(below[None, :])[0])
    steps = [max(1, int(round(margin_mm / float(np.diff(axis)[0]))))
             for axis in (image.rf_depth_mm, image.rf_lateral_mm)]
    mask = binary_erosion(mask, np.ones((2 * steps[0] + 1, 2 * steps[1] + 1), bool))
    return mask & (depth >= margin_mm)


def density_study(scene: Scene, samples_per_cell, *, repeats: int = 1) -> list[dict]:
    """Envelope SNR and time of the undeformed frame against ``SamplesPerCell``.

    The SNR is that of the homogeneous tissue under the probe
    (:func:`speckle_region`); 1.913 for fully developed speckle.

    Returns
    -------
    list of dict
        ``samples_per_cell``, ``scatterers``, ``snr`` (NaN when the zone has no speckle
        region, :func:`speckle_region`), ``seconds`` (scatterers +
        B-mode, median of ``repeats`` after one untimed run that builds the tile).
    """
    rows = []
    for n in samples_per_cell:
        s = replace(scene, grid=replace(scene.grid, samples_per_cell=int(n)))
        frame = pipeline.simulate(s, deform=False, depth_mm=0.0)
        seconds = []
        for _ in range(max(1, repeats)):
            frame = pipeline.simulate(s, deform=False, depth_mm=0.0)
            seconds.append(frame.timings_s["scatterers"] + frame.timings_s["bmode"])
        region = np.asarray(frame.image.envelope)[speckle_region(s, frame.image)]
        # a zone filled by objects has no speckle region: no SNR (NaN, "-" in the table)
        snr = metrics.envelope_snr(region) if region.size >= 2 else float("nan")
        rows.append({"samples_per_cell": int(n), "scatterers": len(frame.scatterers),
                     "snr": snr, "seconds": float(np.median(seconds))})
    return rows


def image_size_study(scene: Scene, zone_sizes_mm, *, pixels_per_mm: float = 10.0,
                     repeats: int = 1) -> list[dict]:
    """Time of the undeformed frame against the image size (zone Width x Depth).

    The display keeps ``pixels_per_mm`` (the thesis: 120 x 150 pixels for 12 x 15 mm).
    Zones that would leave the block are skipped.

    Returns
    -------
    list of dict
        ``size_mm`` (width, depth), ``pixels`` (lateral, axial), ``scatterers``,
        ``scatterers_s`` and ``bmode_s`` (medians of ``repeats``).
    """
    rows = []
    dim = np.asarray(scene.grid.dimension_mm, float)
    for width, depth in zone_sizes_mm:
        zone = replace(scene.zone, width_mm=float(width), depth_mm=float(depth))
        corners = zone.corners_mm()
        if corners.min() < -1e-9 or (corners > dim + 1e-9).any():
            continue
        pixels = (int(round(width * pixels_per_mm)), int(round(depth * pixels_per_mm)))
        s = replace(scene, zone=zone, imaging=replace(
            scene.imaging, pixels_lateral=pixels[0], pixels_axial=pixels[1]))
        frames = [pipeline.simulate(s, deform=False, depth_mm=0.0)
                  for _ in range(max(1, repeats))]
        rows.append({"size_mm": (float(width), float(depth)), "pixels": pixels,
                     "scatterers": len(frames[-1].scatterers),
                     "scatterers_s": float(np.median([f.timings_s["scatterers"] for f in frames])),
                     "bmode_s": float(np.median([f.timings_s["bmode"] for f in frames]))})
    return rows


def result_table(results, reference: Reference) -> str:
    """Markdown table of :class:`Result` rows.

    The "inclusion mm" column appears only when the reference measured one (see
    :func:`has_bright_inclusion`).
    """
    inclusion = not np.isnan(reference.inclusion_mm)
    head = "| config | dofs | wall s | peak MB | force N | RMS um | max um | NCC |"
    lines = [head + (" inclusion mm (error) |" if inclusion else ""),
             "|" + "---|" * (9 if inclusion else 8)]
    for r in results:
        inc = ""
        if inclusion:
            inc = " - |" if np.isnan(r.inclusion_mm) else (
                f" {r.inclusion_mm:.2f} ({r.inclusion_error_mm:+.2f}) |")
        lines.append(f"| {r.config.label} | {r.dofs:,} | {r.wall_s:.2f} | {r.peak_mb:.0f} | "
                     f"{r.force_n:.4f} | {r.rms_um:.1f} | {r.max_um:.1f} | {r.ncc:.4f} |{inc}")
    inc = f" {reference.inclusion_mm:.2f} |" if inclusion else ""
    lines.append(f"| reference {reference.label} | {reference.dofs:,} | "
                 f"{reference.wall_s:.2f} | | {reference.force_n:.4f} | 0 | 0 | 1 |{inc}")
    return "\n".join(lines)


def density_table(rows) -> str:
    """Markdown table of :func:`density_study` rows."""
    lines = ["| SamplesPerCell | scatterers | envelope SNR | scatterers + B-mode s |",
             "|---|---|---|---|"]
    lines += [f"| {r['samples_per_cell']} | {r['scatterers']:,} | "
              f"{'-' if np.isnan(r['snr']) else format(r['snr'], '.3f')} | "
              f"{r['seconds']:.3f} |" for r in rows]
    return "\n".join(lines)


def image_size_table(rows) -> str:
    """Markdown table of :func:`image_size_study` rows."""
    lines = ["| zone W x D mm | pixels | scatterers | scatterers s | B-mode s |",
             "|---|---|---|---|---|"]
    lines += [f"| {r['size_mm'][0]:g} x {r['size_mm'][1]:g} | {r['pixels'][0]} x "
              f"{r['pixels'][1]} | {r['scatterers']:,} | {r['scatterers_s']:.3f} | "
              f"{r['bmode_s']:.3f} |" for r in rows]
    return "\n".join(lines)


def pareto_front(results, rtol: float = 0.01) -> list[Result]:
    """The configurations no other beats on wall time and max error.

    Errors within ``rtol`` (relative) count as equal, so that a slower solver of
    the same discrete system (CG-GAMG against MUMPS) is not kept for round-off.
    """
    def beats(o, r):
        return o is not r and (
            (o.wall_s < r.wall_s and o.max_um <= r.max_um * (1 + rtol))
            or (o.wall_s <= r.wall_s and o.max_um < r.max_um * (1 - rtol)))

    return [r for r in results if not any(beats(o, r) for o in results)]


def pareto_plot(results, path) -> Path:
    """Wall time against max scatterer displacement error, one point per config (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 5))  # no pyplot: the caller's backend is left alone
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    markers = {"P1": "o", "P2": "s", "TH": "^"}
    for r in results:
        ax.loglog(r.wall_s, max(r.max_um, 1e-3), markers[r.config.element],
                  color="C0" if r.config.solver == MUMPS else "C1")
        ax.annotate(r.config.label, (r.wall_s, max(r.max_um, 1e-3)), fontsize=6,
                    textcoords="offset points", xytext=(3, 3))
    front = sorted(pareto_front(results), key=lambda r: r.wall_s)
    ax.loglog([r.wall_s for r in front], [max(r.max_um, 1e-3) for r in front], "k--", lw=0.8,
              label="Pareto front")
    for level in (10, 50):
        ax.axhline(level, color="grey", ls=":", lw=1)
    ax.set_xlabel("FEM wall time (s)")
    ax.set_ylabel("max scatterer displacement error (um)")
    ax.set_title("speed-accuracy trade (blue: MUMPS, orange: CG-GAMG)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    return path


QUICK_SAMPLES, FULL_SAMPLES = (1, 27), (1, 3, 9, 27, 81, 243)
QUICK_SIZES, FULL_SIZES = ((6, 7.5), (12, 15)), ((6, 7.5), (12, 15), (24, 20))


def run(scene: Scene, outdir, *, quick: bool = False, repeats: int = 1, configs=None,
        reference: Config | None = None, isolate: bool = True) -> tuple[str, list[Result]]:
    """The whole study of ``scene``: tables and ``outdir/pareto.png``.

    Parameters
    ----------
    scene : Scene
        Needs an ``Indentation``.
    outdir : str or Path
        Created if needed; gets ``pareto.png``, ``bench.md``, ``results.json`` (one
        object per configuration: :class:`Result` fields, ``config`` as a dict) and
        ``reference.npz``.
    quick : bool
        The short grid of :func:`configurations` and :func:`reference_config`.
    repeats : int
        Timed repeats per configuration (the median is reported).
    configs, reference : optional
        Override the grid and the reference configuration.
    isolate : bool
        Each configuration in its own process (true peak memory).

    Returns
    -------
    text : str
        The markdown tables (also written to ``outdir/bench.md``).
    results : list of Result
    """
    scene_depth_mm(scene)  # refuse a Force scene before any estimate
    reference, configs, notes = plan_memory(scene, configs or configurations(quick),
                                            reference or reference_config(quick), quick=quick)
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    ref, results = tradeoff(scene, configs, reference, repeats=repeats,
                            workdir=out if isolate else None)
    density = density_study(scene, QUICK_SAMPLES if quick else FULL_SAMPLES, repeats=repeats)
    sizes = image_size_study(scene, QUICK_SIZES if quick else FULL_SIZES, repeats=repeats)
    pareto_plot(results, out / "pareto.png")
    memory = "max RSS of the process" if isolate else "RSS increase during the solve"
    text = "\n\n".join([
        f"Depth {scene_depth_mm(scene):g} mm; errors against the reference (last row) over "
        f"the {len(ref.born_mm):,} scatterers of its zone; wall s: median of {repeats} "
        f"fem.solve; peak MB: {memory}."
        + "".join(f"\n- {n}" for n in notes),
        result_table(results, ref),
        "Scatterer density (undeformed frame; SNR of the homogeneous tissue, Rayleigh 1.913):",
        density_table(density),
        "Image size (undeformed frame, 10 pixels per mm):",
        image_size_table(sizes),
    ]) + "\n"
    (out / "bench.md").write_text(text)
    (out / "results.json").write_text(json.dumps(
        [{**r.__dict__, "config": r.config.__dict__} for r in results], indent=1))
    return text, results


def load_results(path) -> list[Result]:
    """The :class:`Result` rows of a ``results.json`` written by :func:`run`."""
    rows = json.loads(Path(path).read_text())
    return [Result(**{**row, "config": Config(**row["config"])}) for row in rows]

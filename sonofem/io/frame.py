"""Writing frames: ``frame.h5`` (arrays + provenance), ``bmode.png``, montages and GIFs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np

import imaging
from imaging.io import bmode_canvas, write_png
from phantoms import Scene
from sonofem.io.output import atomic_path

__all__ = ["GRID_DPI", "PANEL_INCHES", "colour_bar_pixels", "dolfinx_version", "fem_attrs",
           "frame_grid_pixels", "montage_rows", "scene_json", "write_force_depth",
           "write_frame_grid", "write_frame_h5", "write_frame_png", "write_gif",
           "write_montage"]


def scene_json(scene: Scene) -> str:
    """The validated scene as JSON (every default filled in), for provenance.

    The last scene's text is kept: a sweep's frames share one (frozen) scene, whose
    conversion costs about 1 ms per frame file.
    """
    if _LAST_SCENE[0] is not scene:
        _LAST_SCENE[:] = [scene, json.dumps(dataclasses.asdict(scene), default=_plain,
                                            sort_keys=True)]
    return _LAST_SCENE[1]


_LAST_SCENE = [None, ""]  # (scene, its JSON)


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def dolfinx_version() -> str:
    """The installed dolfinx version, or ``"none"`` (the reference path needs no dolfinx)."""
    try:
        import dolfinx
    except ImportError:
        return "none"
    return dolfinx.__version__


def write_frame_h5(frame, path) -> Path:
    """Write one frame to HDF5 (written under a temporary name, then renamed).

    Datasets: ``bmode`` (axial x lateral, dB), ``envelope``, ``rf`` (fine grid),
    ``lateral_mm``, ``depth_mm``, ``rf_lateral_mm``, ``rf_depth_mm``,
    ``scatterers/positions`` ((N, 3) probe frame: lateral, elevation, depth, mm),
    ``scatterers/amplitudes`` (N,). Attributes: ``force_N``, ``depth_mm``,
    ``dolfinx_version``, ``scene`` (JSON), ``timing_<stage>_s``, the deformation model's
    ``fem_model``, ``J_min``, ``newton_iterations``, ``load_steps``; the imaging model's
    ``imaging_model``, ``probe`` and datasets ``psf/depth_mm``, ``psf/fwhm_*_mm``
    (:func:`imaging.provenance`).
    """
    path = Path(path)
    img = frame.image
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        h5["bmode"] = img.bmode_db
        h5["envelope"] = img.envelope
        h5["rf"] = img.rf
        h5["lateral_mm"] = img.lateral_mm
        h5["depth_mm"] = img.depth_mm
        h5["rf_lateral_mm"] = img.rf_lateral_mm
        h5["rf_depth_mm"] = img.rf_depth_mm
        h5["scatterers/positions"] = frame.probe_positions_mm
        h5["scatterers/amplitudes"] = frame.scatterers.amplitudes
        h5.attrs["force_N"] = np.nan if frame.force_n is None else frame.force_n
        h5.attrs["depth_mm"] = frame.depth_mm
        h5.attrs["dolfinx_version"] = dolfinx_version()
        h5.attrs["scene"] = scene_json(frame.scene)
        h5.attrs["units"] = "mm, N, kPa, MHz, dB"
        for stage, seconds in frame.timings_s.items():
            h5.attrs[f"timing_{stage}_s"] = seconds
        h5.attrs.update(fem_attrs(frame.deformation))
        model_attrs, model_datasets = imaging.provenance(img)  # imaging_model, probe, psf/*
        h5.attrs.update(model_attrs)
        for name, data in model_datasets.items():
            h5[name] = data
    return path


def fem_attrs(deformation) -> dict:
    """Deformation-model attributes of a frame.

    ``fem_model``, ``J_min`` (min det F outside the rim layer), ``newton_iterations``,
    ``load_steps``, ``fem_solver`` (``mumps``, ``cg-gamg``, ``cg-hypre``; a neo-Hookean
    tangent's ``cholmod``, ``mumps``, ``gmres-gamg``, ``gmres-hypre``; ``none``),
    ``fem_dofs`` and ``krylov_iterations`` (0 for a direct solve); for a
    :class:`sonofem.ranks.DeformationRecord` (a frame computed on another MPI rank), the
    attributes recorded there.
    """
    recorded = getattr(deformation, "file_attrs", None)  # a frame from another MPI rank
    if recorded is not None:
        return dict(recorded)
    if deformation is None:
        return {"fem_model": "none", "J_min": np.nan, "newton_iterations": 0, "load_steps": 0,
                "fem_solver": "none", "fem_dofs": 0, "krylov_iterations": 0,
                **_contact_attrs(None)}
    return {
        "fem_model": getattr(deformation, "fem_model", "linear"),
        "J_min": float(getattr(deformation, "min_jacobian", np.nan)),  # nan: probe path
        "newton_iterations": int(getattr(deformation, "newton_iterations", 0)),
        "load_steps": int(getattr(deformation, "load_steps", 1)),
        "fem_solver": str(getattr(deformation, "fem_solver", "none")),
        "fem_dofs": int(getattr(deformation, "dofs", 0) or 0),
        "krylov_iterations": int(getattr(deformation, "krylov_iterations", 0)),
        **_contact_attrs(deformation),
    }


def _contact_attrs(deformation) -> dict:
    """Contact attributes of a frame (issue 16).

    ``contact_model`` (``prescribed`` | ``contact`` | ``none``), ``contact_width_mm``,
    ``contact_area_mm2``, ``max_penetration_mm``; NaN for the prescribed patch, which is
    the footprint (``FEM.Footprint``).
    """
    if deformation is None:
        return {"contact_model": "none", "contact_width_mm": np.nan,
                "contact_area_mm2": np.nan, "max_penetration_mm": np.nan}
    return {
        "contact_model": getattr(deformation, "contact_model", "prescribed"),
        "contact_width_mm": float(getattr(deformation, "contact_width_mm", np.nan)),
        "contact_area_mm2": float(getattr(deformation, "contact_area_mm2", np.nan)),
        "max_penetration_mm": float(getattr(deformation, "max_penetration_mm", np.nan)),
    }


def write_frame_png(frame, path, title: str | None = None) -> Path:
    """Write the frame's B-mode image as a PNG with mm axes and a dB colour bar."""
    if title is None:
        title = f"depth {frame.depth_mm:.2f} mm" + (
            f", force {frame.force_n:.3f} N" if frame.force_n is not None else " (reference)"
        )
    imaging.save_png(frame.image, path, title=title)
    return Path(path)


def write_montage(frames, path, columns: int | None = None, positions_mm=None) -> Path:
    """Write the B-mode images of a sweep as one PNG, ``columns`` (default <= 5) per row.

    ``positions_mm`` ((F,) lateral probe offsets, mm, for a probe path) adds the
    probe position to each title.
    """
    return write_frame_grid(montage_rows(frames, columns, positions_mm), path)


def montage_rows(frames, columns: int | None = None, positions_mm=None) -> list:
    """Rows ``(label, frames, notes)`` of a montage (see :func:`write_montage`)."""
    cols = columns or min(len(frames), 5)
    notes = [""] * len(frames) if positions_mm is None else [
        f"probe {float(p):+.2f} mm lateral" for p in positions_mm]
    return [("", frames[i : i + cols], notes[i : i + cols])
            for i in range(0, len(frames), cols)]


def write_frame_grid(rows: dict, path) -> Path:
    """Write labelled rows of B-mode images (mm axes, depth and force in each title).

    Parameters
    ----------
    rows : dict of str to list of Frame, or list of (str, list of Frame[, list of str])
        Row label (may be empty) -> frames of that row, left to right (and, optionally,
        one more title line per frame).
    path : path-like
        PNG file (written atomically).
    """
    return write_png(frame_grid_pixels(rows)[0], path)


PANEL_INCHES = (2.8, 3.5)  # one panel of a grid; the colour bar strip is 0.8 inch wide
GRID_DPI = 100
_PANEL_STYLE = {"labels": ("lateral (mm)", "depth (mm)", None),
                "fontsizes": {"title": 8, "label": 7, "tick": 6},
                "margins_in": (0.5, 0.4, 0.08, 0.12)}  # room for the labels and ticks


def frame_grid_pixels(rows) -> tuple[np.ndarray, list]:
    """The picture of :func:`write_frame_grid`: panels tiled, one dB colour bar at the right.

    Each panel is a 2.8 x 3.5 inch figure at 100 dpi (mm axes, title: row label, depth,
    force, note) drawn by :func:`imaging.io.bmode_canvas` (laid out once per geometry,
    then only the image and title per frame); the panels are tiled with NumPy.

    Returns
    -------
    pixels : (H, W) or (H, W, 4) ndarray of uint8
        ``H = 350 x rows``, ``W = 280 x columns + 80`` (grey unless a matplotlib style
        adds colour).
    titles : list of list of str
        The panels' titles, row by row.
    """
    rows = [(r[0], r[1], r[2] if len(r) > 2 else [""] * len(r[1]))
            for r in (rows.items() if isinstance(rows, dict) else rows)]
    cols = max(len(frames) for _, frames, _ in rows)
    width, height = (int(round(v * GRID_DPI)) for v in PANEL_INCHES)
    panels, titles, dr = {}, [], None
    for i, (label, frames, notes) in enumerate(rows):
        titles.append([])
        for j, (fr, note) in enumerate(zip(frames, notes, strict=False)):
            img, dr = fr.image, fr.scene.imaging.dynamic_range_db
            force = "" if fr.force_n is None else f", {fr.force_n:.2f} N"
            title = ((f"{label}\n" if label else "") + f"{fr.depth_mm:.1f} mm{force}"
                     + (f"\n{note}" if note else ""))
            extent = (img.lateral_mm[0], img.lateral_mm[-1], img.depth_mm[-1], img.depth_mm[0])
            canvas = bmode_canvas(np.shape(img.bmode_db), extent, dr, title=title,
                                             figsize=PANEL_INCHES, dpi=GRID_DPI,
                                             pad_inches=None, **_PANEL_STYLE)
            panels[i, j] = canvas.render(img.bmode_db, title)
            titles[-1].append(title)
    bar = colour_bar_pixels(dr, "amplitude (dB)", len(rows) * PANEL_INCHES[1])
    colour = bar.ndim == 3 or any(p.ndim == 3 for p in panels.values())
    shape = (len(rows) * height, cols * width + bar.shape[1]) + ((4,) if colour else ())
    pixels = np.full(shape, 255, np.uint8)
    for (i, j), panel in panels.items():
        pixels[i * height:(i + 1) * height, j * width:(j + 1) * width] = _as(panel, colour)
    pixels[:, cols * width:] = _as(bar, colour)
    return pixels, titles


def _as(pixels, colour: bool) -> np.ndarray:
    """Grey (H, W) pixels as (H, W, 4) RGBA when ``colour``."""
    if not colour or pixels.ndim == 3:
        return pixels
    return np.dstack([pixels, pixels, pixels, np.full_like(pixels, 255)])


def colour_bar_pixels(dynamic_range_db: float, label: str, height_in: float,
                      width_in: float = 0.8) -> np.ndarray:
    """A grey dB colour bar (-range .. 0 dB) 80 % of ``height_in`` tall, as pixels.

    Returns
    -------
    (H, W) or (H, W, 4) ndarray of uint8
        ``height_in`` x ``width_in`` inches at :data:`GRID_DPI`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=GRID_DPI)
    canvas = FigureCanvasAgg(fig)
    bar_in = 0.15  # bar width; ticks and label to its right
    cax = fig.add_axes([0.08, 0.1, bar_in / width_in, 0.8])
    fig.colorbar(ScalarMappable(Normalize(-float(dynamic_range_db), 0.0), "gray"), cax=cax,
                 label=label)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    grey = (rgba[..., 0] == rgba[..., 1]).all() and (rgba[..., 0] == rgba[..., 2]).all()
    return rgba[..., 0].copy() if grey else rgba.copy()


def write_gif(frames, path, fps: float = 4.0) -> Path:
    """Write the frames' B-mode images as an animated GIF (Pillow)."""
    from PIL import Image as PILImage

    dr = frames[0].scene.imaging.dynamic_range_db
    pictures = []
    for fr in frames:
        grey = np.clip((fr.image.bmode_db + dr) / dr, 0, 1)
        pictures.append(
            PILImage.fromarray((grey * 255).astype(np.uint8)).resize(
                (grey.shape[1] * 3, grey.shape[0] * 3)
            )
        )
    with atomic_path(Path(path)) as tmp:
        pictures[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=pictures[1:],
            duration=int(1000 / fps),
            loop=0,
        )
    return Path(path)


def write_force_depth(frames, csv_path, png_path, *, positions_mm=None) -> tuple[Path, Path]:
    """Write ``depth_mm,force_N`` for a sweep (or ``position_mm,force_N`` for a probe path).

    Parameters
    ----------
    frames : list of Frame
    csv_path, png_path : path-like
        The table and its plot.
    positions_mm : (F,) array_like, optional
        Lateral probe offsets in mm: the x column of a probe path instead of the depth.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if positions_mm is None:
        x, name, label = [f.depth_mm for f in frames], "depth_mm", "indentation (mm)"
    else:
        x, name, label = positions_mm, "position_mm", "lateral probe position (mm)"
    x = np.asarray(x, dtype=float)
    force = np.array([0.0 if f.force_n is None else f.force_n for f in frames])
    with atomic_path(Path(csv_path)) as tmp:
        np.savetxt(tmp, np.column_stack([x, force]), delimiter=",", fmt="%.6g",
                   header=f"{name},force_N", comments="")
    fig = Figure(figsize=(4, 3))  # no pyplot: the caller's backend is left alone
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot(x, force, "o-")
    ax.set_xlabel(label)
    ax.set_ylabel("reaction force (N)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(Path(png_path)) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    return Path(csv_path), Path(png_path)

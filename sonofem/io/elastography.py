"""Writing an elastography sequence: ``sequence.h5``, strain PNGs and a B-mode/strain GIF.

Every file goes through :func:`phantoms.atomic.atomic_path` (the CLI writes them into
a staging folder renamed into place), so no half-written file has a final name.
"""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path

import h5py
import numpy as np

from sonofem.io.frame import dolfinx_version, scene_json
from sonofem.io.output import atomic_path

__all__ = ["strain_range", "versions", "write_sequence", "write_sequence_gif",
           "write_sequence_h5", "write_strain_pngs"]


def versions() -> dict:
    """Versions of sonofem and the libraries that made a sequence (``"none"`` if absent)."""
    out = {"dolfinx": dolfinx_version()}
    for name in ("sonofem", "numpy", "scipy", "h5py", "pymust"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            # Debian's python3-h5py ships no distribution metadata (issue 25): the module's
            # own version, when it is installed
            out[name] = _module_version(name)
    return out


def _module_version(name: str) -> str:
    import importlib

    try:
        return str(importlib.import_module(name).__version__)
    except (ImportError, AttributeError):
        return "none"


def write_sequence_h5(seq, path) -> Path:
    """Write ``sequence.h5``.

    Datasets: ``frames/rf`` (K, Nz, Nx) float, ``frames/iq`` (K, Nz, Nx) complex (I/Q:
    ``rf = Re(iq exp(i k z))``, attribute ``carrier_rad_mm`` = k), ``frames/bmode_db`` (K, pixels),
    ``frames/depth_mm`` and ``frames/force_n`` (K,), ``axes/depth_mm`` (Nz) and
    ``axes/lateral_mm`` (Nx) of the RF grid, ``truth/displacement_mm`` (K-1, 2, Nz, Nx:
    axial positive away from the probe, then lateral, mm), ``truth/strain`` (K-1, Nz,
    Nx, axial), and ``estimate/displacement_mm``, ``estimate/strain``,
    ``estimate/correlation`` (K-1) when tracked. Attributes: ``scene`` (JSON),
    ``versions`` (JSON), ``units``, ``fem_model``, the tracker's window and strain kernel
    (mm) and stage timings.
    """
    path = Path(path)
    first = seq.frames[0]
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        h5["frames/rf"] = seq.rf
        if seq.iq is not None:
            h5["frames/iq"] = seq.iq
            h5["frames/iq"].attrs["carrier_rad_mm"] = seq.carrier_rad_mm
            h5["frames/iq"].attrs["description"] = (
                "I/Q on the RF grid: rf = Re(iq exp(i carrier_rad_mm depth_mm)), |iq| = envelope")
        h5["frames/bmode_db"] = np.stack([f.image.bmode_db for f in seq.frames])
        h5["frames/depth_mm"] = seq.frame_depths_mm
        h5["frames/force_n"] = seq.forces_n
        h5["axes/depth_mm"] = seq.depth_mm
        h5["axes/lateral_mm"] = seq.lateral_mm
        h5["axes/bmode_depth_mm"] = first.image.depth_mm
        h5["axes/bmode_lateral_mm"] = first.image.lateral_mm
        h5["truth/displacement_mm"] = seq.true_displacement_mm
        h5["truth/strain"] = seq.true_strain
        if seq.estimated_displacement_mm is not None:
            h5["estimate/displacement_mm"] = seq.estimated_displacement_mm
            h5["estimate/strain"] = seq.estimated_strain
            h5["estimate/correlation"] = seq.correlation
            for key, value in seq.tracking.items():
                h5["estimate"].attrs[key] = value
            h5["estimate"].attrs["method"] = (
                "pymust sptrack on the RF (bicubic resampling to a square grid, one pass, "
                "50 % overlap); strain: least-squares slope over the window centres "
                "(imaging.tracking)")
        h5.attrs["scene"] = scene_json(first.scene)
        h5.attrs["versions"] = json.dumps(versions(), sort_keys=True)
        h5.attrs["units"] = "mm, N; strain dimensionless (negative in compression)"
        h5.attrs["fem_model"] = next(
            (getattr(f.deformation, "fem_model", "linear") for f in seq.frames
             if f.deformation is not None), "none")
        for stage, seconds in seq.timings_s.items():
            h5.attrs[f"timing_{stage}_s"] = seconds
    return path


def strain_range(strain) -> tuple[float, float]:
    """Colour range of a strain stack: its 1st and 99th percentiles (finite values)."""
    finite = np.asarray(strain)[np.isfinite(strain)]
    if finite.size == 0:
        return -1e-3, 1e-3
    lo, hi = np.percentile(finite, [1, 99])
    return (float(lo), float(hi)) if hi > lo else (float(lo) - 1e-6, float(hi) + 1e-6)


def write_strain_pngs(seq, folder) -> list[Path]:
    """``strain_{k:03d}.png`` per pair: true and estimated axial strain, one colour bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    folder = Path(folder)
    vmin, vmax = strain_range(seq.true_strain)
    extent = [seq.lateral_mm[0], seq.lateral_mm[-1], seq.depth_mm[-1], seq.depth_mm[0]]
    depths = seq.frame_depths_mm
    panels = [("true", seq.true_strain)]
    if seq.estimated_strain is not None:
        panels.append(("estimated", seq.estimated_strain))
    fig = Figure(figsize=(3.2 * len(panels) + 1.0, 4.0), layout="constrained")  # no pyplot
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)
    paths = []
    for k in range(len(seq.true_strain)):
        shown = None
        for ax, (name, stack) in zip(axes[0], panels, strict=True):
            ax.clear()
            shown = ax.imshow(stack[k], cmap="viridis", vmin=vmin, vmax=vmax, extent=extent,
                              aspect="equal")
            ax.set_title(f"{name} axial strain\n{depths[k]:.2f} -> {depths[k + 1]:.2f} mm",
                         fontsize=8)
            ax.set_xlabel("lateral (mm)", fontsize=7)
            ax.set_ylabel("depth (mm)", fontsize=7)
            ax.tick_params(labelsize=6)
        if k == 0:
            fig.colorbar(shown, ax=axes.ravel().tolist(), label="axial strain", shrink=0.8)
        path = folder / f"strain_{k:03d}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        paths.append(path)
    return paths


def _rgb(values, vmin, vmax, cmap) -> np.ndarray:
    scaled = np.clip((np.nan_to_num(values, nan=vmin) - vmin) / (vmax - vmin), 0, 1)
    rgb = (cmap(scaled)[..., :3] * 255).astype(np.uint8)
    rgb[~np.isfinite(values)] = 0
    return rgb


def _resize_to(array, shape) -> np.ndarray:
    """Nearest-neighbour resampling of an (H, W, 3) image to ``shape`` (H', W')."""
    rows = np.minimum((np.arange(shape[0]) + 0.5) * array.shape[0] / shape[0], array.shape[0] - 1)
    cols = np.minimum((np.arange(shape[1]) + 0.5) * array.shape[1] / shape[1], array.shape[1] - 1)
    return array[rows.astype(int)][:, cols.astype(int)]


def write_sequence_gif(seq, path, fps: float = 4.0, height_px: int = 300) -> Path:
    """GIF of each pair: frame ``k``'s B-mode next to its true (and estimated) strain."""
    from matplotlib import colormaps
    from PIL import Image as PILImage

    dr = seq.frames[0].scene.imaging.dynamic_range_db
    vmin, vmax = strain_range(seq.true_strain)
    width_mm = float(seq.lateral_mm[-1] - seq.lateral_mm[0])
    depth_mm = float(seq.depth_mm[-1] - seq.depth_mm[0])
    shape = (height_px, max(1, round(height_px * width_mm / depth_mm)))
    gap = np.full((height_px, 6, 3), 255, np.uint8)
    cmap = colormaps["viridis"]
    pictures = []
    for k in range(len(seq.true_strain)):
        grey = np.clip((seq.frames[k].image.bmode_db + dr) / dr, 0, 1)
        tiles = [_resize_to(np.repeat((grey * 255).astype(np.uint8)[..., None], 3, -1), shape),
                 _resize_to(_rgb(seq.true_strain[k], vmin, vmax, cmap), shape)]
        if seq.estimated_strain is not None:
            tiles.append(_resize_to(_rgb(seq.estimated_strain[k], vmin, vmax, cmap), shape))
        row = np.concatenate([t for tile in tiles for t in (tile, gap)][:-1], axis=1)
        pictures.append(PILImage.fromarray(row))
    with atomic_path(Path(path)) as tmp:
        pictures[0].save(tmp, format="GIF", save_all=True, append_images=pictures[1:],
                         duration=int(1000 / fps), loop=0)
    return Path(path)


def write_sequence(seq, folder) -> list[Path]:
    """All of a sequence's files in ``folder``: h5, strain PNGs, GIF. Returns their paths."""
    folder = Path(folder)
    paths = [write_sequence_h5(seq, folder / "sequence.h5")]
    paths += write_strain_pngs(seq, folder)
    paths.append(write_sequence_gif(seq, folder / "sequence.gif"))
    return paths

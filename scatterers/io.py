"""Writing and reading scatterers: SCUS's three text formats and two binary ones.

Text formats (ASCII, mm, one scatterer per line, ``%.17g`` so that numbers
round-trip exactly, columns separated by one space):

``RAW``
    No header. ``lateral elevation depth amplitude`` in the probe frame of the zone.
``PROJECTED``
    Line 1: ``p``. Then ``depth elevation lateral amplitude`` in the probe frame.
``SPACE``
    Line 1: ``s``. Line 2: ``Dx Dy Dz``, the grid Dimension in mm. Lines 3-10: the
    8 corners ``x y z`` of the acquisition zone box in world mm, in the order of
    :meth:`phantoms.AcquisitionZone.corners_mm` (depth 0 then D; for each,
    elevation -H/2 then +H/2; for each, lateral -W/2 then +W/2). Then
    ``x y z amplitude`` in world coordinates.

Binary formats keep everything (cell and sample indices, the zone):
``NPZ`` (``numpy.savez``) and ``HDF5`` (h5py), both with the arrays
``positions_mm`` (N, 3), ``amplitudes`` (N,), ``cell_index`` (N,) int64 and
``sample_index`` (N,) int32, the zone as JSON (``zone``) and ``format`` =
:data:`BINARY_FORMAT`.

Every writer writes a temporary file in the target directory and renames it
over the target (``os.replace``): a reader never sees a half-written file.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np

from phantoms.atomic import atomic_path
from phantoms.zone import AcquisitionZone
from scatterers.model import Scatterers

TEXT_MODES = ("RAW", "PROJECTED", "SPACE")
BINARY_MODES = ("NPZ", "HDF5")
MODES = TEXT_MODES + BINARY_MODES
BINARY_FORMAT = "sonofem-scatterers-1"
_SPACE_HEADER_LINES = 10


def _mode(mode: str | None, path: Path) -> str:
    if mode is None:
        suffix = path.suffix.lower()
        if suffix == ".npz":
            return "NPZ"
        if suffix in (".h5", ".hdf5"):
            return "HDF5"
        with open(path) as f:
            first = f.readline().strip()
        return {"p": "PROJECTED", "s": "SPACE"}.get(first, "RAW")
    mode = str(mode).upper()
    if mode not in MODES:
        raise ValueError(f"OutFile.Mode must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def _zone_json(zone: AcquisitionZone) -> str:
    return json.dumps(dataclasses.asdict(zone))


def _zone_from_json(text: str) -> AcquisitionZone:
    d = json.loads(text)
    d["position_mm"], d["axis"] = tuple(d["position_mm"]), tuple(d["axis"])
    return AcquisitionZone(**d)


def write(
    path,
    scatterers: Scatterers,
    zone: AcquisitionZone,
    mode: str,
    *,
    grid_dimension_mm=None,
) -> Path:
    """Write scatterers to ``path`` in ``mode`` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        Target file (its directory must exist).
    scatterers : Scatterers
        World positions in mm.
    zone : AcquisitionZone
        Zone whose probe frame RAW/PROJECTED use; SPACE writes its corners.
    mode : str
        ``RAW``, ``PROJECTED``, ``SPACE``, ``NPZ`` or ``HDF5`` (SCUS ``OutFile.Mode``).
    grid_dimension_mm : (3,) array_like, optional
        Grid Dimension in mm, required by ``SPACE``.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    mode = _mode(mode, path)
    if mode in BINARY_MODES:
        arrays = {
            "positions_mm": scatterers.positions_mm,
            "amplitudes": scatterers.amplitudes,
            "cell_index": scatterers.cell_index,
            "sample_index": scatterers.sample_index,
        }
        with atomic_path(path) as tmp:
            if mode == "NPZ":
                with open(tmp, "wb") as f:
                    np.savez(f, **arrays, zone=_zone_json(zone), format=BINARY_FORMAT)
            else:
                import h5py

                with h5py.File(tmp, "w") as f:
                    for name, values in arrays.items():
                        f.create_dataset(name, data=values)
                    f.attrs["zone"] = _zone_json(zone)
                    f.attrs["format"] = BINARY_FORMAT
        return path
    header: list[str] = []
    if mode == "SPACE":
        if grid_dimension_mm is None:
            raise ValueError("SPACE output needs grid_dimension_mm (the Grid Dimension, mm)")
        dims = np.asarray(grid_dimension_mm, float).reshape(1, 3)
        header = ["s", *(" ".join(f"{v:.17g}" for v in row) for row in (*dims, *zone.corners_mm()))]
        columns = scatterers.positions_mm
    else:
        probe = scatterers.in_probe_frame(zone)
        columns = probe if mode == "RAW" else probe[:, ::-1]
        header = ["p"] if mode == "PROJECTED" else []
    table = np.column_stack([columns, scatterers.amplitudes])
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            if header:
                f.write("\n".join(header) + "\n")
            np.savetxt(f, table, fmt="%.17g")
    return path


def _load_table(path: Path, skiprows: int) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*input contained no data")
        table = np.loadtxt(path, skiprows=skiprows, ndmin=2)
    if table.size == 0:
        return np.empty((0, 4))
    if table.shape[1] != 4:
        raise ValueError(f"{path}: expected 4 columns per scatterer line, got {table.shape[1]}")
    return table


def read(path, *, mode: str | None = None, zone: AcquisitionZone | None = None) -> Scatterers:
    """Read scatterers written by :func:`write` (or by SCUS).

    Parameters
    ----------
    path : str or Path
    mode : str, optional
        Format; by default from the suffix (``.npz``, ``.h5``/``.hdf5``) or the
        first line (``p``: PROJECTED, ``s``: SPACE, else RAW).
    zone : AcquisitionZone, optional
        Needed for RAW and PROJECTED, whose coordinates are in its probe frame.

    Returns
    -------
    Scatterers
        World positions; text files carry no identities (``cell_index`` and
        ``sample_index`` are -1).
    """
    path = Path(path)
    mode = _mode(mode, path)
    if mode == "NPZ":
        with np.load(path, allow_pickle=False) as f:
            _check_format(path, str(f["format"]))
            return Scatterers(
                f["positions_mm"], f["amplitudes"], f["cell_index"], f["sample_index"]
            )
    if mode == "HDF5":
        import h5py

        with h5py.File(path, "r") as f:
            _check_format(path, str(f.attrs.get("format", "")))
            names = ("positions_mm", "amplitudes", "cell_index", "sample_index")
            return Scatterers(*(f[name][...] for name in names))
    if mode == "SPACE":
        table = _load_table(path, _SPACE_HEADER_LINES)
        positions = table[:, :3]
    else:
        if zone is None:
            raise ValueError(f"{path}: {mode} coordinates are in the probe frame; pass zone=")
        table = _load_table(path, 1 if mode == "PROJECTED" else 0)
        probe = table[:, :3] if mode == "RAW" else table[:, 2::-1]
        positions = zone.probe_to_world(probe)
    unknown = np.full(len(table), -1)
    return Scatterers(positions, table[:, 3], unknown, unknown)


def _check_format(path: Path, fmt: str) -> None:
    if fmt != BINARY_FORMAT:
        raise ValueError(f"{path}: not a sonofem scatterer file (format {fmt!r})")


def read_space_header(path) -> tuple[np.ndarray, np.ndarray]:
    """Grid Dimension ((3,) mm) and zone corners ((8, 3) world mm) of a SPACE file."""
    with open(path) as f:
        lines = [f.readline() for _ in range(_SPACE_HEADER_LINES)]
    if lines[0].strip() != "s":
        raise ValueError(
            f"{path}: not a SPACE file (first line {lines[0].strip()!r}, expected 's')"
        )
    values = np.array([[float(v) for v in line.split()] for line in lines[1:]])
    return values[0], values[1:]


def read_zone(path) -> AcquisitionZone:
    """The acquisition zone stored in an NPZ or HDF5 scatterer file."""
    path = Path(path)
    mode = _mode(None, path)
    if mode == "NPZ":
        with np.load(path, allow_pickle=False) as f:
            return _zone_from_json(str(f["zone"]))
    if mode == "HDF5":
        import h5py

        with h5py.File(path, "r") as f:
            return _zone_from_json(str(f.attrs["zone"]))
    raise ValueError(f"{path}: only NPZ and HDF5 files store the zone")

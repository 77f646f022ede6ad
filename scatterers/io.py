"""Writing and reading scatterers: SCUS's three text formats and two binary ones.

Text formats are SCUS's (reference/scus.md, "Outputs"): ASCII, mm, one scatterer
per line, numbers separated by one space, written by default as C++'s default
stream does (``%g``, 6 significant digits; ``precision="full"``: ``%.17g``, exact).

``RAW``
    No header. ``-lateral elevation depth amplitude`` in the probe frame of the
    zone (SCUS writes the negated lateral coordinate; its Field II and SIMUS
    scripts expect it).
``SPACE`` and ``PROJECTED``
    Line 1: ``s`` or ``p``. Line 2: the grid Dimension ``X Y Z`` (mm). Line 3: the
    number n of probe-element boxes (:data:`N_ELEMENT_BOXES` = 10). Then 8 n lines
    ``x y z``: the world corners of the boxes (:func:`element_box_corners`). Then
    one row per scatterer: SPACE ``x y z amplitude`` (world), PROJECTED
    ``depth elevation lateral amplitude`` (probe frame, no sign change).

:func:`read` also reads the text files of sonofem before issue 15 (recognised from
their header): SPACE with the 8 zone corners on lines 3-10, PROJECTED with the
``p`` line alone. Their RAW files (``+lateral``) cannot be told apart from SCUS's
(no header): read them with ``legacy_raw=True``.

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
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from phantoms.atomic import atomic_path
from phantoms.zone import AcquisitionZone
from scatterers.model import Scatterers
from scatterers.textformat import BLOCK_ROWS, check_precision, format_block_bytes, format_row

TEXT_MODES = ("RAW", "PROJECTED", "SPACE")
BINARY_MODES = ("NPZ", "HDF5")
MODES = TEXT_MODES + BINARY_MODES
BINARY_FORMAT = "sonofem-scatterers-1"
#: Probe-element boxes SCUS draws in SPACE and PROJECTED headers.
N_ELEMENT_BOXES = 10
#: Depth range of the element boxes in the zone frame, mm (just above the probe face).
ELEMENT_BOX_DEPTH_MM = (-0.75, -0.90)
LAYOUTS = ("scus", "sonofem-0")
#: Rows formatted per :func:`~scatterers.textformat.format_block_bytes` call by
#: :func:`write_chunks` (``full`` precision: ~3 MB of temporary Python floats).
STREAM_BLOCK_ROWS = 1 << 14


class TextHeader(NamedTuple):
    """What the header of a text scatterer file says.

    Attributes
    ----------
    mode : str
        ``RAW``, ``PROJECTED`` or ``SPACE``.
    layout : str
        ``scus`` (SCUS's header, also written by sonofem since issue 15) or
        ``sonofem-0`` (sonofem's earlier header: SPACE with the 8 zone corners,
        PROJECTED with no dimensions).
    dimension_mm : (3,) ndarray or None
        Grid Dimension (None for RAW and ``sonofem-0`` PROJECTED).
    corners_mm : (K, 3) ndarray
        ``scus``: the 8 n probe-element box corners; ``sonofem-0`` SPACE: the 8
        zone corners; else empty.
    rows_start : int
        Number of header lines before the first scatterer row.
    """

    mode: str
    layout: str
    dimension_mm: np.ndarray | None
    corners_mm: np.ndarray
    rows_start: int


def element_box_corners(zone: AcquisitionZone, n_boxes: int = N_ELEMENT_BOXES) -> np.ndarray:
    """(8 n, 3) world corners of the probe-element boxes of SCUS's headers, mm.

    Box ``i`` (0..n-1) spans, in the zone frame (depth, elevation, lateral), depth
    -0.75..-0.90 mm, elevation -H/2..H/2 and lateral ``s_i..e_i`` with
    ``s_i = L((2i - 0.125) / (2n))``, ``e_i = L((2i + 1.125) / (2n))``,
    ``L(t) = a + (b - a) t``, ``a = -W/2 + W/(8n)``, ``b = W/2 + W/(2n)``
    (reference/scus.md). Corner order per box: (-0.75, -H/2, s), (-0.90, -H/2, s),
    (-0.90, +H/2, s), (-0.75, +H/2, s), then the same four with ``e``.

    Computed as SCUS computes them, in single precision (:mod:`scatterers.scusfloat`:
    the zone's quaternion from ``Angle`` and ``Axis``, each corner rotated by it and
    moved by ``Position``), so the 6 significant digits written agree with SCUS's
    header line for line. A zone with several rotations (a ``Rotation`` list, which
    SCUS cannot express) is computed in double precision.
    """
    if not zone.then:
        from scatterers.scusfloat import element_box_corners_f32

        return element_box_corners_f32(zone.width_mm, zone.height_mm, zone.position_mm,
                                       zone.angle_deg, zone.axis, n_boxes)
    w, h = float(zone.width_mm), float(zone.height_mm)
    kerf, dec = w / (2 * n_boxes), w / (8 * n_boxes)
    a, b = -w / 2 + dec, w / 2 + kerf
    i = np.arange(n_boxes, dtype=float)
    start = a + (b - a) * ((2 * i - 0.125) / (2 * n_boxes))
    end = a + (b - a) * ((2 * i + 1.125) / (2 * n_boxes))
    d0, d1 = ELEMENT_BOX_DEPTH_MM
    quad = np.array([[d0, -h / 2], [d1, -h / 2], [d1, h / 2], [d0, h / 2]])  # (depth, elevation)
    local = np.empty((n_boxes, 2, 4, 3))
    local[:, :, :, :2] = quad
    local[:, 0, :, 2] = start[:, None]
    local[:, 1, :, 2] = end[:, None]
    local = local.reshape(-1, 3)
    return np.asarray(zone.position_mm, float) + local @ zone.rotation.T


def _mode(mode: str | None, path: Path) -> str:
    if mode is None:
        suffix = path.suffix.lower()
        if suffix == ".npz":
            return "NPZ"
        if suffix in (".h5", ".hdf5"):
            return "HDF5"
        return read_header(path).mode
    mode = str(mode).upper()
    if mode not in MODES:
        raise ValueError(f"OutFile.Mode must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def _zone_json(zone: AcquisitionZone) -> str:
    return json.dumps(dataclasses.asdict(zone))


def _zone_from_json(text: str) -> AcquisitionZone:
    d = json.loads(text)
    d["position_mm"], d["axis"] = tuple(d["position_mm"]), tuple(d["axis"])
    # further rotations (a Rotation list): JSON lists back to the zone's tuples; older
    # files have none
    d["then"] = tuple((float(a), tuple(axis)) for a, axis in d.get("then", ()))
    return AcquisitionZone(**d)


def write(
    path,
    scatterers: Scatterers,
    zone: AcquisitionZone,
    mode: str,
    *,
    grid_dimension_mm=None,
    precision: str = "scus",
) -> Path:
    """Write scatterers to ``path`` in ``mode`` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        Target file (its directory must exist).
    scatterers : Scatterers
        World positions in mm.
    zone : AcquisitionZone
        Zone whose probe frame RAW/PROJECTED use and whose probe-element boxes the
        SPACE/PROJECTED headers draw.
    mode : str
        ``RAW``, ``PROJECTED``, ``SPACE``, ``NPZ`` or ``HDF5`` (SCUS ``OutFile.Mode``).
    grid_dimension_mm : (3,) array_like, optional
        Grid Dimension in mm, required by ``SPACE`` and ``PROJECTED``.
    precision : {"scus", "full"}
        Text formats: ``scus`` writes 6 significant digits (``%g``, as SCUS);
        ``full`` writes 17 (exact). NPZ and HDF5 are always exact.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    mode = _mode(mode, path)
    check_precision(precision)
    if mode in BINARY_MODES:
        _write_binary(path, scatterers, zone, mode)
        return path
    header = _text_header(zone, mode, grid_dimension_mm, precision).encode()
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header)
            for start in range(0, len(scatterers), BLOCK_ROWS):
                table = _rows(scatterers, zone, mode, slice(start, start + BLOCK_ROWS))
                f.write(format_block_bytes(table, precision))
    return path


def _text_header(zone: AcquisitionZone, mode: str, grid_dimension_mm, precision: str) -> str:
    """SCUS's SPACE / PROJECTED header (module docstring); empty for RAW."""
    if mode not in ("SPACE", "PROJECTED"):
        return ""
    if grid_dimension_mm is None:
        raise ValueError(f"{mode} output needs grid_dimension_mm (the Grid Dimension, mm)")
    dims = np.asarray(grid_dimension_mm, float).reshape(3)
    corners = element_box_corners(zone)
    lines = [mode[0].lower(), format_row(dims, precision), str(N_ELEMENT_BOXES)]
    lines += [format_row(c, precision) for c in corners]
    return "\n".join(lines) + "\n"


def write_chunks(
    path,
    chunks: Iterable[tuple[np.ndarray, np.ndarray]],
    zone: AcquisitionZone,
    mode: str,
    *,
    grid_dimension_mm=None,
    precision: str = "scus",
) -> tuple[Path, int]:
    """Write a text file (RAW, PROJECTED, SPACE) from chunks of scatterers, as they come.

    The same text as :func:`write` of the chunks joined, in memory of one chunk:
    ``sonofem scatterers`` streams :func:`scatterers.iter_chunks` through it.

    Parameters
    ----------
    path : str or Path
    chunks : iterable of ((K, 3) ndarray, (K,) ndarray)
        World positions (mm) and amplitudes of consecutive scatterers.
    zone, mode, grid_dimension_mm, precision
        As in :func:`write` (text modes only).

    Returns
    -------
    (Path, int)
        The path written and the number of scatterers.
    """
    path = Path(path)
    mode = _mode(mode, path)
    if mode not in TEXT_MODES:
        raise ValueError(f"write_chunks writes the text modes {', '.join(TEXT_MODES)}, not {mode}")
    check_precision(precision)
    header = _text_header(zone, mode, grid_dimension_mm, precision).encode()
    count = 0
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header)
            for positions, amplitudes in chunks:
                for start in range(0, len(amplitudes), STREAM_BLOCK_ROWS):
                    rows = slice(start, start + STREAM_BLOCK_ROWS)
                    table = _table(positions[rows], amplitudes[rows], zone, mode)
                    f.write(format_block_bytes(table, precision))
                count += len(amplitudes)
    return path, count


def _table(positions: np.ndarray, amplitudes: np.ndarray, zone: AcquisitionZone,
           mode: str) -> np.ndarray:
    """(K, 4) table of scatterers (world mm, amplitudes) as the text ``mode`` writes them."""
    table = np.empty((len(amplitudes), 4))
    table[:, 3] = amplitudes
    if mode == "SPACE":
        table[:, :3] = positions
        return table
    probe = zone.world_to_probe(positions)  # lateral, elevation, depth
    if mode == "RAW":
        np.negative(probe[:, 0], out=table[:, 0])
        table[:, 1:3] = probe[:, 1:3]
    else:
        table[:, :3] = probe[:, ::-1]
    return table


def _rows(scatterers: Scatterers, zone: AcquisitionZone, mode: str, rows: slice) -> np.ndarray:
    """(K, 4) table of a block of scatterers as the text ``mode`` writes them."""
    return _table(scatterers.positions_mm[rows], scatterers.amplitudes[rows], zone, mode)


def _write_binary(path: Path, scatterers: Scatterers, zone: AcquisitionZone, mode: str) -> None:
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


def _numbers(path: Path, line_no: int, line: str, count: int | None, what: str) -> np.ndarray:
    """The numbers of one header line, checked (``count`` of them when given)."""
    try:
        values = np.array([float(v) for v in line.split()])
    except ValueError:
        values = None
    if values is None or (count is not None and len(values) != count):
        raise ValueError(
            f"{path}: line {line_no} should hold {what}, got {line.strip()[:60]!r}; not a "
            "SCUS or sonofem scatterer file (or a damaged one)"
        )
    return values


def read_header(path) -> TextHeader:
    """Recognise a text scatterer file (SCUS's layout or sonofem's earlier one) from its header.

    Raises
    ------
    ValueError
        With the line number and what was expected, when the file is neither.
    """
    path = Path(path)
    with open(path) as f:
        head = [f.readline() for _ in range(3)]
        first = head[0].strip()
        if first not in ("s", "p"):
            if first == "" or len(first.split()) == 4:
                if first:
                    _numbers(path, 1, head[0], 4, "4 numbers (RAW: -lateral elevation depth amp.)")
                return TextHeader("RAW", "scus", None, np.empty((0, 3)), 0)
            raise ValueError(
                f"{path}: line 1 is {first[:60]!r}; a scatterer text file starts with 's' "
                "(SPACE), 'p' (PROJECTED) or a row of 4 numbers (RAW)"
            )
        mode = "SPACE" if first == "s" else "PROJECTED"
        second, third = head[1].split(), head[2].split()
        if len(third) == 1 and len(second) == 3:  # SCUS: dims, then the number of boxes
            dims = _numbers(path, 2, head[1], 3, "the grid dimensions X Y Z (mm)")
            try:
                n_boxes = int(third[0])
            except ValueError:
                n_boxes = -1
            if n_boxes < 0:
                raise ValueError(
                    f"{path}: line 3 should be the number of probe-element boxes (an integer), "
                    f"got {head[2].strip()[:60]!r}"
                )
            corners = [
                _numbers(path, 4 + i, f.readline(), 3, "a box corner x y z (mm)")
                for i in range(8 * n_boxes)
            ]
            return TextHeader(mode, "scus", dims, np.array(corners).reshape(-1, 3), 3 + 8 * n_boxes)
        if mode == "SPACE" and len(second) == 3 and len(third) == 3:  # sonofem-0: 8 zone corners
            dims = _numbers(path, 2, head[1], 3, "the grid dimensions X Y Z (mm)")
            corners = [_numbers(path, 3, head[2], 3, "a zone corner x y z (mm)")]
            corners += [
                _numbers(path, 4 + i, f.readline(), 3, "a zone corner x y z (mm)") for i in range(7)
            ]
            return TextHeader(mode, "sonofem-0", dims, np.array(corners), 10)
        if mode == "PROJECTED" and len(second) in (0, 4):  # sonofem-0: rows right after 'p'
            return TextHeader(mode, "sonofem-0", None, np.empty((0, 3)), 1)
    raise ValueError(
        f"{path}: after {first!r} expected SCUS's header (line 2: X Y Z, line 3: the number "
        f"of element boxes) or sonofem's earlier one; got lines 2-3 {head[1].strip()[:40]!r}, "
        f"{head[2].strip()[:40]!r}"
    )


def _load_table(path: Path, skiprows: int) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*input contained no data")
        try:
            table = np.loadtxt(path, skiprows=skiprows, ndmin=2)
        except ValueError as err:
            raise ValueError(
                f"{path}: bad scatterer row after the {skiprows}-line header ({err}); "
                "expected 4 numbers per line"
            ) from None
    if table.size == 0:
        return np.empty((0, 4))
    if table.shape[1] != 4:
        raise ValueError(
            f"{path}: expected 4 numbers per line (scatterer rows), got {table.shape[1]}"
        )
    return table


def read(
    path,
    *,
    mode: str | None = None,
    zone: AcquisitionZone | None = None,
    legacy_raw: bool = False,
) -> Scatterers:
    """Read scatterers written by :func:`write`, by SCUS, or by sonofem before issue 15.

    Parameters
    ----------
    path : str or Path
    mode : str, optional
        Format; by default from the suffix (``.npz``, ``.h5``/``.hdf5``) or the
        header (:func:`read_header`: ``s`` SPACE, ``p`` PROJECTED, 4 numbers RAW).
    zone : AcquisitionZone, optional
        Needed for RAW and PROJECTED, whose coordinates are in its probe frame.
    legacy_raw : bool
        RAW written by sonofem before issue 15 (``+lateral``); by default RAW is
        SCUS's ``-lateral elevation depth amplitude``.

    Returns
    -------
    Scatterers
        World positions; text files carry no identities (``cell_index`` and
        ``sample_index`` are -1) and hold the printed precision only (6
        significant digits unless written with ``precision="full"``).

    Raises
    ------
    ValueError
        A file that is neither layout (the message names the line and what was
        expected), or RAW/PROJECTED without ``zone``.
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
    header = read_header(path)
    if header.mode != mode:
        raise ValueError(f"{path}: its header says {header.mode}, not {mode}")
    if mode != "SPACE" and zone is None:
        raise ValueError(f"{path}: {mode} coordinates are in the probe frame; pass zone=")
    table = _load_table(path, header.rows_start)
    if mode == "SPACE":
        positions = table[:, :3]
    elif mode == "RAW":
        lateral = table[:, 0] if legacy_raw else -table[:, 0]
        positions = zone.probe_to_world(np.column_stack([lateral, table[:, 1], table[:, 2]]))
    else:
        positions = zone.probe_to_world(table[:, 2::-1])
    unknown = np.full(len(table), -1)
    return Scatterers(positions, table[:, 3], unknown, unknown)


def _check_format(path: Path, fmt: str) -> None:
    if fmt != BINARY_FORMAT:
        raise ValueError(f"{path}: not a sonofem scatterer file (format {fmt!r})")


def read_space_header(path) -> tuple[np.ndarray, np.ndarray]:
    """Grid Dimension ((3,) mm) and header corners ((K, 3) world mm) of a SPACE file.

    The corners are the 8 n probe-element box corners in SCUS's layout, the 8 zone
    corners in sonofem's earlier one (see :func:`read_header`).
    """
    header = read_header(path)
    if header.mode != "SPACE":
        raise ValueError(f"{path}: not a SPACE file (its header says {header.mode})")
    return header.dimension_mm, header.corners_mm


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

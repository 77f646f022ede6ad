"""Scene keys of image volumes: GeomObj ``Volume`` and SCUS's ``Dicom`` weighting.

Called by :mod:`phantoms.load`; every problem is one :class:`phantoms.SceneError`
line naming the field, the file and the fix, or one :class:`phantoms.SceneWarning`.
File names are relative to the scene file's folder.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from phantoms.errors import SceneWarning
from phantoms.reader import Section
from phantoms.volume.files import read_dicom_series, read_volume
from phantoms.volume.shared import read_once_per_node
from phantoms.volume.voxels import (
    LabelMaterial,
    LabelVolume,
    ScusDicomWeighting,
    VoxelArray,
    placement_affine,
)

MAX_LABEL = 65535


def scene_folder(source: str) -> Path:
    """Folder relative file names are read from: the scene file's, else the working folder."""
    p = Path(source)
    return p.parent if p.is_file() else Path.cwd()


def _path(sec: Section, key: str, value) -> Path:
    if not isinstance(value, str) or not value:
        raise sec.error(key, f"must be a file name (string), got {value!r}")
    p = Path(value).expanduser()
    return p if p.is_absolute() else scene_folder(sec.source) / p


def dicom_weighting(sec: Section, dimension_mm) -> ScusDicomWeighting:
    """SCUS ``Dicom`` weighting: ``Files`` (one DICOM per slice, stacked along y in list order).

    ``Position`` is accepted and ignored, as SCUS ignores it for this type (its box
    starts at the origin).
    """
    files = sec.raw("Files")
    if not isinstance(files, list) or not files:
        raise sec.error("Files", "must be a non-empty list of DICOM file names, one per slice "
                        "(stacked along y in list order)")
    paths = [_path(sec, f"Files[{i}]", f) for i, f in enumerate(files)]
    sec.raw("Position", required=False)
    data, spacing = read_dicom_series(paths, sec.field("Files"), sec.source, window_8bit=True)
    affine = np.diag([*spacing, 1.0])  # sample [i, j, k] at (i b, j t, k a): corners on integers
    weighting = ScusDicomWeighting(VoxelArray(data, affine, str(paths[0].parent)),
                                   tuple(str(p) for p in paths))
    hi = weighting.box_mm[1]
    dim = np.asarray(dimension_mm, float)
    if np.any(hi < dim - 1e-9):
        warnings.warn(
            f"{sec.source}: {sec.path}.Files: the DICOM series covers [0, "
            f"{', '.join(f'{v:g}' for v in hi)}] mm, not the whole block "
            f"[{', '.join(f'{v:g}' for v in dim)}] mm: the weight is 0 outside it (as in SCUS)",
            SceneWarning, stacklevel=3,
        )
    return weighting


def _label_array(raw, sec: Section) -> np.ndarray:
    """The label map as uint8/uint16 (copied only when its dtype must change)."""
    data = raw.data
    name = Path(raw.path).name
    if data.dtype.kind == "b":
        data = data.view(np.uint8)
    if data.dtype.kind == "f":
        if not np.all(np.isfinite(data)) or not np.array_equal(data, np.round(data)):
            bad = data[~np.isclose(data, np.round(data))]
            example = f" (e.g. {bad.flat[0]:g})" if bad.size else ""
            raise sec.error("File", f"{name} is not a label map: it holds non-integer values"
                            f"{example}; give integer labels (0 = outside), or use it as "
                            "Echogenicity")
    elif data.dtype.kind not in "iu":
        raise sec.error("File", f"{name}: labels must be integers, got dtype {data.dtype}")
    lo, hi = (float(data.min()), float(data.max())) if data.size else (0.0, 0.0)
    if lo < 0 or hi > MAX_LABEL:
        raise sec.error("File", f"{name}: labels must lie in 0..{MAX_LABEL}, found {lo:g}..{hi:g}")
    target = np.uint8 if hi <= 255 else np.uint16
    return data if data.dtype == target else data.astype(target)


def _affine(raw, sec: Section) -> np.ndarray:
    spacing = sec.vector("Spacing", required=False, positive=True)
    position = sec.vector("Position", required=False)
    if spacing is None and raw.spacing_mm is not None:
        spacing = tuple(raw.spacing_mm)
    affine = placement_affine(raw.data.shape, spacing, position, raw.affine)
    if not np.all(np.isfinite(affine)) or abs(np.linalg.det(affine[:3, :3])) < 1e-12:
        raise sec.error("File", f"{Path(raw.path).name}: its affine has a zero voxel size "
                        "(spacing <= 0); give Spacing {\"x\":..,\"y\":..,\"z\":..} in mm")
    return affine


def _labels(sec: Section, material, present: dict[int, int]) -> tuple[LabelMaterial, ...]:
    table = sec.section("Labels", strict=True)
    out = []
    for key in list(table.data):
        if key.startswith("_"):
            continue
        try:
            label = int(key)
        except ValueError:
            raise table.error(key, "label keys must be whole numbers as strings, e.g. \"1\"") \
                from None
        if label < 1 or label > MAX_LABEL or str(label) != key.strip():
            raise table.error(key, f"label {key!r} must be a whole number 1..{MAX_LABEL} "
                              "(0 means outside the object: the other objects apply there)")
        entry = table.section(key, strict=True)
        name = entry.string("Name", f"label{label}")
        value = entry.number("Value", 1.0, minimum=0.0)
        e, nu = material(entry)
        entry.warn_unknown()
        out.append(LabelMaterial(label, name, value, e, nu))
    table.warn_unknown()
    known = {m.label for m in out}
    missing = sorted(k for k in present if k != 0 and k not in known)
    if missing:
        listed = ", ".join(f"{k} ({present[k]} voxels)" for k in missing)
        raise sec.error("Labels", f"labels in the volume with no material: {listed}; add "
                        f"them to Labels, e.g. \"{missing[0]}\": {{\"Name\": ..., \"Value\": ..., "
                        "\"E\": ..., \"nu\": ...}")
    unused = sorted(known - set(present))
    if unused:
        warnings.warn(f"{sec.source}: {sec.field('Labels')}: labels "
                      f"{', '.join(map(str, unused))} do not occur in the volume", SceneWarning,
                      stacklevel=4)
    return tuple(out)


def volume_object(sec: Section, index: int, material, dimension_mm) -> LabelVolume:
    """A GeomObj (or WeightingObject) of ``"Type": "Volume"``.

    Parameters
    ----------
    sec : Section
        The object's keys: ``File``, optional ``Dataset`` (HDF5), ``Position``
        (centre of the volume's box, mm), ``Spacing`` (voxel size, mm), ``Labels``,
        ``Echogenicity`` (file), ``EchogenicityScale``, ``Name``.
    index : int
        Position in the GeomObj list (for the default name).
    material : callable
        Section -> (E kPa, nu), with the scene's defaults and checks.
    dimension_mm : (3,) float
        Block size, mm.
    """
    path = _path(sec, "File", sec.raw("File"))
    dataset = sec.string("Dataset", "") or None
    def read_labels():  # the label map as uint8/uint16, once per node under MPI
        raw = read_volume(path, sec.field("File"), sec.source, dataset)
        return replace(raw, data=_label_array(raw, sec))

    raw = read_once_per_node(read_labels)
    labels = raw.data
    affine = _affine(raw, sec)
    voxels = VoxelArray(labels, affine, str(path))
    probe = LabelVolume(voxels, (), dimension_mm=tuple(dimension_mm))
    mats = _labels(sec, material, probe.voxel_counts)
    echo, scale = None, sec.number("EchogenicityScale", 1.0, minimum=0.0)
    echo_file = sec.raw("Echogenicity", required=False)
    if echo_file is not None:
        epath = _path(sec, "Echogenicity", echo_file)
        eraw = read_once_per_node(
            lambda: read_volume(epath, sec.field("Echogenicity"), sec.source))
        if eraw.data.shape != labels.shape:
            raise sec.error("Echogenicity", f"{epath.name} has shape {eraw.data.shape}, the "
                            f"labels {labels.shape}: give the echogenicity on the label grid")
        data = eraw.data if eraw.data.dtype.kind in "uif" else eraw.data.astype(np.float32)
        echo = VoxelArray(data, affine, str(epath))
    name = sec.string("Name", f"volume{index}")
    obj = probe.with_materials(mats, name, echo, scale)
    _warn_coverage(sec, obj, dimension_mm, path)
    return obj


def _warn_coverage(sec: Section, obj: LabelVolume, dimension_mm, path: Path) -> None:
    covered = obj.coverage(dimension_mm)
    if covered < 1.0 - 1e-9:
        lo, hi = obj.labels.box_mm()
        warnings.warn(
            f"{sec.source}: {sec.field('File')}: {path.name} spans "
            f"[{', '.join(f'{v:.3g}' for v in lo)}]..[{', '.join(f'{v:.3g}' for v in hi)}] mm "
            f"and covers {covered:.0%} of the block: the other objects and the Background "
            "fill the rest",
            SceneWarning, stacklevel=4,
        )


"""Summary lines of image-volume objects (``sonofem validate``)."""

from __future__ import annotations

from pathlib import Path

from phantoms.volume.voxels import LabelVolume, ScusDicomWeighting


def _mm(values) -> str:
    return ", ".join(f"{v:.4g}" for v in values)


def volume_lines(index: int, obj: LabelVolume) -> list[str]:
    """The object line and one line per label found (voxel count, material)."""
    lab = obj.labels
    lo, hi = lab.box_mm()
    nx, ny, nz = lab.shape
    sx, sy, sz = lab.spacing_mm
    lines = [
        f"  [{index}] Volume     {obj.name:<12} {Path(lab.path).name}: {nx} x {ny} x {nz} voxels "
        f"of {sx:.4g} x {sy:.4g} x {sz:.4g} mm ({lab.data.dtype}), box [{_mm(lo)}]..[{_mm(hi)}] mm",
    ]
    if obj.echogenicity is not None:
        lines.append(f"       echogenicity {Path(obj.echogenicity.path).name} "
                     f"x {obj.echogenicity_scale:g} (trilinear) multiplies each label's Value")
    counts = obj.voxel_counts
    mats = {m.label: m for m in obj.materials}
    for k in sorted(counts):
        if k == 0:
            lines.append(f"       label 0  {'(outside)':<14} {counts[k]:>11,} voxels: "
                         "other objects / Background")
            continue
        m = mats[k]
        lines.append(f"       label {k:<2} {m.name:<14} {counts[k]:>11,} voxels: Value "
                     f"{m.value:g}, E {m.youngs_modulus_kpa:g} kPa, nu {m.poisson_ratio:g}")
    return lines


def dicom_lines(w: ScusDicomWeighting) -> list[str]:
    """The SCUS ``Dicom`` weighting: slices, spacing and covered box."""
    nr, ns, nc = w.data.shape
    hi = w.box_mm[1]
    return [f"weighting  SCUS Dicom: {ns} slices of {nr} x {nc} (8-bit min-max per slice) from "
            f"{Path(w.files[0]).parent if w.files else '?'}, box [0, 0, 0]..[{_mm(hi)}] mm, "
            "trilinear, 0 outside; materials: Background"]

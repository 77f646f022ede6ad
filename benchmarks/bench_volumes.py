"""Image-volume phantoms: weight look-up and loading speed (issue 17).

Run from the repository root:  .venv/bin/python benchmarks/bench_volumes.py [--repeats 7]

* weights of 1M scatterer positions (a 64 x 1 x 64 mm zone of a 64 mm block, sorted
  by cell as the extraction makes them) against a 256^3 volume (0.25 mm voxels):
  label by nearest voxel (``Phantom.weight`` of a labelled volume), label times a
  trilinear ``Echogenicity`` volume, and SCUS's ``Dicom`` weighting (trilinear);
* loading a 512 x 512 x 300 uint8 label volume from ``.nii``, ``.nii.gz`` and
  ``.npy`` through the scene parser (read, label statistics, placement), and
  the bytes it holds.

Times are medians over ``--repeats`` runs; writes docs/bench-volumes.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from phantoms import SceneWarning, parse_scene  # noqa: E402
from phantoms.volume.voxels import ScusDicomWeighting, VoxelArray  # noqa: E402

BLOCK_MM = 64.0
N_POINTS = 1_000_000


def scene_dict(path, extra=None, dim=BLOCK_MM):
    labels = {"1": {"Name": "fat", "Value": 5, "E": 1.5, "nu": 0.49},
              "2": {"Name": "gland", "Value": 20, "E": 10, "nu": 0.49},
              "3": {"Name": "tumour", "Value": 3, "E": 40, "nu": 0.49}}
    obj = {"Type": "Volume", "File": str(path), "Labels": labels, **(extra or {})}
    return {"Grid": {"Dimension": {"x": dim, "y": dim, "z": dim}, "CellDim": 1,
                     "SamplesPerCell": 27,
                     "WeightingObject": {"Type": "Phantom", "GeomObj": [obj]}},
            "AcquisitionZone": {"Dimension": {"Width": 20, "Height": 1, "Depth": 20},
                                "Position": {"x": dim / 2, "y": dim, "z": dim / 2}}}


def labels_array(shape, seed=0):
    """Layered labels 1..3 with a ball of 3: smooth regions like a segmentation."""
    n0, n1, n2 = shape
    lab = np.ones(shape, np.uint8)
    lab[:, : n1 // 2, :] = 2
    x, y, z = np.ogrid[:n0, :n1, :n2]
    lab[(x - n0 / 2) ** 2 + (y - n1 / 3) ** 2 + (z - n2 / 2) ** 2 < (min(shape) / 6) ** 2] = 3
    return lab


def points(n=N_POINTS, seed=1):
    """(n, 3) positions in a 64 x 1 x 64 mm slab, sorted by 1 mm cell (extraction order)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 1, (n, 3)) * [BLOCK_MM, 1.0, BLOCK_MM] + [0, BLOCK_MM / 2, 0]
    cell = np.floor(p).astype(np.int64)
    order = np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))
    return np.ascontiguousarray(p[order])


def median_time(fn, repeats):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def bench_weights(tmp: Path, repeats: int):
    n = 256
    np.save(tmp / "labels256.npy", labels_array((n, n, n)))
    echo = (np.random.default_rng(2).random((n, n, n)) * 255).astype(np.uint8)
    np.save(tmp / "echo256.npy", echo)
    spacing = {"x": BLOCK_MM / n, "y": BLOCK_MM / n, "z": BLOCK_MM / n}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)
        plain = parse_scene(scene_dict(tmp / "labels256.npy", {"Spacing": spacing}))
        textured = parse_scene(scene_dict(tmp / "labels256.npy", {
            "Spacing": spacing, "Echogenicity": str(tmp / "echo256.npy"),
            "EchogenicityScale": 1 / 255}))
    dicom = ScusDicomWeighting(VoxelArray(echo, np.diag([0.25, 0.25, 0.25, 1.0])))
    p = points()
    rows = []
    for what, fn in [
        ("label (nearest) -> Value", lambda: plain.phantom.weight(p)),
        ("label x Echogenicity (trilinear)", lambda: textured.phantom.weight(p)),
        ("SCUS Dicom (trilinear, 8-bit)", lambda: dicom.weight(p)),
        ("label -> E (kPa)", lambda: plain.phantom.youngs_modulus_kpa(p)),
    ]:
        med, low = median_time(fn, repeats)
        rows.append((what, med, low))
    held = plain.phantom.objects[0].labels.data
    return rows, held.nbytes, held.dtype


def bench_load(tmp: Path, repeats: int):
    import nibabel as nib

    shape = (512, 512, 300)
    lab = labels_array(shape)
    affine = np.diag([0.1, 0.1, 0.1, 1.0])
    affine[:3, 3] = 0.05
    files = {".nii": tmp / "big.nii", ".nii.gz": tmp / "big.nii.gz", ".npy": tmp / "big.npy"}
    for suffix in (".nii", ".nii.gz"):
        img = nib.Nifti1Image(lab, affine)
        img.header.set_data_dtype(np.uint8)
        nib.save(img, str(files[suffix]))
    np.save(files[".npy"], lab)
    del lab
    rows = []
    for suffix, path in files.items():
        extra = {} if suffix != ".npy" else {"Spacing": {"x": 0.1, "y": 0.1, "z": 0.1}}

        def load(path=path, extra=extra):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SceneWarning)
                return parse_scene(scene_dict(path, extra, dim=30.0))

        med, low = median_time(load, max(1, repeats // 2))
        held = load().phantom.objects[0].labels.data
        rows.append((suffix, path.stat().st_size, med, low, held.nbytes))
    return rows


def bench_fem(tmp: Path, voxels=(1.0, 0.5, 0.25, 0.125)):
    """A stiff ball (r 3 mm, 500 kPa in 50 kPa, 3 mm under the probe) as a Sphere and as labels.

    Default preset; returns the Sphere object's force and, per voxel size and cell
    rule, the force difference, the largest zone displacement difference to the
    Sphere object and to the next coarser voxel size.
    """
    sys.path.insert(0, str(ROOT / "tests"))
    from volume_files import sphere_labels

    import fem
    import phantoms.phantom as pp

    centre, radius = (12.5, 19.0, 12.5), 3.0

    def scene(geom):
        return {"Grid": {"Dimension": {"x": 25, "y": 25, "z": 25}, "CellDim": 1,
                         "SamplesPerCell": 27,
                         "WeightingObject": {"Type": "Phantom", "GeomObj": [geom], "Background": {
                             "Value": 1, "E": 50, "nu": 0.49}}},
                "AcquisitionZone": {"Dimension": {"Width": 12, "Height": 1, "Depth": 15},
                                    "Position": {"x": 12.5, "y": 25, "z": 12.5}},
                "Indentation": 2.5, "FEM": {"Footprint": {"Width": 12, "Height": 1}}}

    lat, dep = np.meshgrid(np.linspace(-6, 6, 25), np.linspace(0.2, 15, 30))
    probe = np.stack([lat.ravel(), 0 * lat.ravel(), dep.ravel()], 1)

    def solve(geom):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SceneWarning)
            sc = parse_scene(scene(geom))
        t0 = time.perf_counter()
        d = fem.solve(sc)
        return d.reaction_force_n, d.displacement_at(sc.zone.probe_to_world(probe)), \
            time.perf_counter() - t0

    f0, u0, t0 = solve({"Type": "Sphere", "Position": dict(zip("xyz", centre, strict=True)),
                        "Size": radius, "Value": 10, "E": 500, "nu": 0.49})
    rows = []
    saved = pp.CELL_RULE_NAME
    try:
        for rule in ("majority", "voigt"):
            pp.CELL_RULE_NAME = rule
            previous = None
            for h in voxels:
                n = int(round(25 / h))
                np.save(tmp / "ball.npy", sphere_labels((n, n, n), centre, radius, (h, h, h)))
                f, u, t = solve({"Type": "Volume", "File": str(tmp / "ball.npy"),
                                 "Spacing": {"x": h, "y": h, "z": h},
                                 "Labels": {"1": {"Name": "ball", "Value": 10, "E": 500,
                                                  "nu": 0.49}}})
                step = np.nan if previous is None else np.linalg.norm(u - previous, axis=1).max()
                rows.append((rule, h, f, 100 * (f / f0 - 1),
                             1e3 * np.linalg.norm(u - u0, axis=1).max(), 1e3 * step, t))
                previous = u
    finally:
        pp.CELL_RULE_NAME = saved
    return f0, t0, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(ROOT / "docs" / "bench-volumes.md"))
    ap.add_argument("--no-fem", action="store_true", help="skip the sphere-as-labels solves")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        weights, held, dtype = bench_weights(tmp, args.repeats)
        loads = bench_load(tmp, args.repeats)
        fem = None if args.no_fem else bench_fem(tmp)
    lines = [
        "# Image-volume phantoms (issue 17)",
        "",
        f"`.venv/bin/python benchmarks/bench_volumes.py --repeats {args.repeats}`; "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; medians (min) over the repeats, single process; "
        f"{os.cpu_count()} cores, load average {load_before:.1f} at the start and "
        f"{os.getloadavg()[0]:.1f} at the end (a shared machine: other runs compete).",
        "",
        f"## Weights of {N_POINTS:,} scatterer positions against a 256^3 volume "
        "(target <= 0.1 s)",
        "",
        "| weight | median s | min s |",
        "|---|---|---|",
        *[f"| {w} | {m:.3f} | {lo:.3f} |" for w, m, lo in weights],
        "",
        f"The labels are held once as {dtype} ({held / 1e6:.1f} MB); a query never copies them.",
        "",
        "## Loading a 512 x 512 x 300 uint8 label volume through the scene parser "
        "(target <= 5 s)",
        "",
        "| file | size MB | median s | min s | held MB |",
        "|---|---|---|---|---|",
        *[f"| {s} | {b / 1e6:.1f} | {m:.2f} | {lo:.2f} | {h / 1e6:.1f} |"
          for s, b, m, lo, h in loads],
        "",
    ]
    if fem is not None:
        f0, t0, rows = fem
        lines += [
            "## Mechanics from labels: a ball as a label volume against the Sphere object",
            "",
            "Ball r = 3 mm, E 500 kPa in 50 kPa (nu 0.49), top 3 mm under the probe "
            "(centre (12.5, 19, 12.5) mm in the 25 mm block), 12 x 1 mm probe pushed 2.5 mm, "
            f"default preset. Sphere object: force {f0:.4f} N ({t0:.1f} s). Zone "
            "displacements compared on a 25 x 30 lattice of the imaging plane. Target: "
            "within 2 % and 30 um of the Sphere object.",
            "",
            "| cell rule | voxel mm | force N | vs Sphere | max zone du vs Sphere um | "
            "max du vs next coarser voxels um | solve s |",
            "|---|---|---|---|---|---|---|",
            *[f"| {r} | {h:g} | {f:.4f} | {df:+.2f} % | {du:.1f} | "
              f"{'-' if np.isnan(st) else f'{st:.1f}'} | {t:.1f} |"
              for r, h, f, df, du, st, t in rows],
            "",
            "`majority` (the default, phantoms.phantom.CELL_RULE): each cell takes the material "
            "found at most of its 21 sub-samples; `voigt`: the fraction-weighted mean E and nu.",
            "",
        ]
    text = "\n".join(lines)
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()

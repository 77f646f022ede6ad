"""Run a SCUS binary and keep the few numbers the tests compare with (issue 29).

SCUS (STORM-IRIT/scus, GPL) is not part of this repository: build it elsewhere
(docs/bench-scatterers.md, "Building SCUS") and give its binary:

    .venv/bin/python benchmarks/scus_reference.py --scus /tmp/scus-build/Scus

It writes tests/data/scus_reference.json with, from SCUS's own output files:

- ``regular_thesis``: the thesis zone (12 x 1 x 15 mm in a 25 mm block, 1 mm cells,
  27 per cell) with the ``regular`` sampler: the count, a SHA-256 of the sorted
  position lines and the first and last 10 of them;
- ``headers``: the 80 probe-element corner lines of SPACE files for random poses
  and for the poses of SCUS's example scenes (the single-precision header);
- ``files``: the first lines (header and 20 rows) of a SPACE, a PROJECTED and a
  RAW file of a tilted zone, for the round-trip test;
- ``counts``: scatterers SCUS writes for its tilted-cube example (its 0.7 mm probe
  lattice misses clipped cells: docs/scus-scenes.md).

No file of SCUS's is copied: the scenes are written here, key by key.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "data" / "scus_reference.json"


def grid(dim, cell, spc, sampler, seed, weighting):
    """SCUS's Grid section (every key SCUS requires)."""
    return {"Dimension": dict(zip("xyz", dim, strict=True)), "UseRot": True, "CellDim": cell,
            "SamplesPerCell": spc, "Sampler": sampler, "FixedSeed": seed,
            "WeightingObject": weighting}


def zone(width, height, depth, pos, angle, axis):
    """SCUS's AcquisitionZone section."""
    return {"Dimension": {"Width": width, "Height": height, "Depth": depth},
            "Position": dict(zip("xyz", pos, strict=True)),
            "Rotation": {"Angle": angle, "Axis": dict(zip("xyz", axis, strict=True))}}


SPHERE = {"Type": "Sphere", "Position": {"x": 1, "y": 1, "z": 1}, "Radius": 1}
CUBE = {"Type": "Cube", "Position": {"x": 12.5, "y": 12.5, "z": 12.5}, "Side": 4}
THESIS_REGULAR = {"Grid": grid((25, 25, 25), 1.0, 27, "regular", 19011998, CUBE),
                  "AcquisitionZone": zone(12, 1, 15, (12.5, 25, 12.5), -90, (0, 0, 1))}
TILTED = zone(20, 2.01, 15, (10, 20, 12), 30, (2, 0, 1))
"""A zone like SCUS's tilted-cube example's, small enough for the tests."""
EXAMPLE_POSES = {
    "tiltedCube": zone(50, 2.01, 60, (20, 50, 50), 30, (2, 0, 1)),
    "simu_sphere": zone(50, 1.01, 60, (25, 50, 50), 0, (0, 0, 1)),
}


def run_scus(scus: str, scene: dict, mode: str, tmp: Path) -> list[str]:
    """SCUS's output lines for ``scene`` written in ``mode``."""
    out = tmp / f"out_{mode}.txt"
    scene = dict(scene, OutFile={"Mode": mode, "Name": str(out)})
    path = tmp / "scene.json"
    path.write_text(json.dumps(scene))
    subprocess.run([scus, str(path)], check=True, capture_output=True)
    return out.read_text().splitlines()


def random_poses(n: int, seed: int = 29) -> list[dict]:
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        poses.append(zone(round(float(rng.uniform(2, 50)), 2), round(float(rng.uniform(1.1, 5)), 2),
                          round(float(rng.uniform(1, 20)), 2),
                          [round(float(v), 3) for v in rng.uniform(2, 18, 3)],
                          round(float(rng.uniform(-180, 180)), 3),
                          [round(float(v), 3) for v in rng.normal(size=3)]))
    return poses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scus", required=True, help="path of a SCUS binary (built -O3)")
    parser.add_argument("--poses", type=int, default=12, help="random poses for the headers")
    args = parser.parse_args()
    out: dict = {"command": ".venv/bin/python benchmarks/scus_reference.py --scus PATH "
                            "(PATH: SCUS built as docs/bench-scatterers.md says)"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lines = run_scus(args.scus, THESIS_REGULAR, "SPACE", tmp)
        rows = sorted(" ".join(line.split()[:3]) for line in lines[83:])
        out["regular_thesis"] = {
            "scene": THESIS_REGULAR, "count": len(rows),
            "positions_sha256": hashlib.sha256("\n".join(rows).encode()).hexdigest(),
            "first": rows[:10], "last": rows[-10:]}
        small = grid((20, 20, 20), 1.0, 1, "dart", 1, SPHERE)
        headers = []
        for name, pose in [*EXAMPLE_POSES.items(), *(("random", p) for p in random_poses(
                args.poses))]:
            lines = run_scus(args.scus, {"Grid": small, "AcquisitionZone": pose}, "SPACE", tmp)
            headers.append({"name": name, "zone": pose, "lines": lines[3:83]})
        out["headers"] = headers
        tilted = {"Grid": grid((25, 25, 25), 1.0, 8, "dart", 19011998, CUBE),
                  "AcquisitionZone": TILTED}
        out["files"] = {"scene": tilted, **{mode: run_scus(args.scus, tilted, mode, tmp)[
            :(83 if mode != "RAW" else 0) + 20] for mode in ("SPACE", "PROJECTED", "RAW")}}
        cube = {"Grid": grid((100, 100, 100), 1.0, 8, "dart", 19011998, {
            "Type": "Cube", "Position": {"x": 50, "y": 50, "z": 50}, "Side": 12.5}),
            "AcquisitionZone": EXAMPLE_POSES["tiltedCube"]}
        out["counts"] = {"tiltedCube": len(run_scus(args.scus, cube, "SPACE", tmp)) - 83}
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {OUT.relative_to(ROOT)}: regular thesis zone {out['regular_thesis']['count']} "
          f"scatterers, {len(out['headers'])} headers, tilted cube {out['counts']['tiltedCube']}")


if __name__ == "__main__":
    main()

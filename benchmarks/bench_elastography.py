"""Elastography: tracker and strain errors against the frame-to-frame step (issue 18).

Run from the repository root:  PYTHONPATH=. .venv/bin/python benchmarks/bench_elastography.py

On the thesis Table 4.1 stiff-inclusion scene (one linear solve at 2.5 mm, scaled),
one pair of frames centred on 2 mm of indentation per step. For each step: the
pair's median true axial strain in the zone (the frame-to-frame compression), the
tracker's axial displacement error against the truth (median |error|, median =
bias, 95th percentile of |error|), the median |error| of the estimated strain, the
inclusion/background strain ratio (true, estimated) and the motion-compensated
correlation, away from the zone's edges (depth 1-14 mm, |lateral| <= 5 mm; the
inclusion: tissue within 1.25 mm of the cube's centre; background: the same tissue
depths, 3.5-5.5 mm lateral). Writes docs/bench-elastography.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import phantoms  # noqa: E402
from sonofem import elastography  # noqa: E402

STEPS_MM = (0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8)
CENTRE_MM = 2.0


def measure(scene, base, step):
    depths = (CENTRE_MM - step / 2, CENTRE_MM + step / 2)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", elastography.TrackingWarning)
        seq = elastography.simulate_sequence(scene, depths, base=base)
    wall = time.perf_counter() - start
    z, x = np.meshgrid(seq.depth_mm, seq.lateral_mm, indexing="ij")
    inner = (z >= 1) & (z <= 14) & (np.abs(x) <= 5)
    true_u, est_u = seq.true_displacement_mm[0, 0], seq.estimated_displacement_mm[0, 0]
    err = (est_u - true_u)[inner]
    strain_err = (seq.estimated_strain[0] - seq.true_strain[0])[inner]
    tissue = elastography.true_motion(seq.frames[0], seq.frames[1],
                                      np.stack([x, 0 * x, z], -1)).tissue_mm
    inc = np.all(np.abs(tissue[..., 1:] - 12.5) <= 1.25, axis=-1)
    bg = (tissue[..., 1] >= 11) & (tissue[..., 1] <= 14) & (np.abs(x) >= 3.5) & (np.abs(x) <= 5.5)
    ratios = [np.median(s[inc]) / np.median(s[bg]) for s in (seq.true_strain[0],
                                                             seq.estimated_strain[0])]
    return {
        "step_mm": step,
        "compression_pct": -100 * float(np.median(seq.true_strain[0][inner])),
        "mae_um": 1e3 * float(np.median(np.abs(err))),
        "bias_um": 1e3 * float(np.median(err)),
        "p95_um": 1e3 * float(np.percentile(np.abs(err), 95)),
        "strain_mae": float(np.median(np.abs(strain_err))),
        "ratio_true": ratios[0], "ratio_est": ratios[1],
        "correlation": float(seq.correlation[0]),
        "warned": bool(caught),
        "wall_s": wall, "truth_s": seq.timings_s["truth"], "tracking_s": seq.timings_s["tracking"],
    }


def table(rows) -> str:
    head = ("| step (mm) | true compression (%) | median abs error (um) | bias (um) | "
            "95 % abs error (um) | strain median abs error | ratio true | ratio est. | "
            "ratio error | correlation | warned | truth s | tracking s |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = [f"| {r['step_mm']:g} | {r['compression_pct']:.3f} | {r['mae_um']:.3g} | "
             f"{r['bias_um']:+.3g} | {r['p95_um']:.3g} | {r['strain_mae']:.2e} | "
             f"{r['ratio_true']:.3f} | {r['ratio_est']:.3f} | "
             f"{100 * (r['ratio_est'] / r['ratio_true'] - 1):+.1f} % | {r['correlation']:.3f} | "
             f"{'yes' if r['warned'] else 'no'} | {r['truth_s']:.2f} | {r['tracking_s']:.2f} |"
             for r in rows]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", default=str(ROOT / "docs" / "bench-elastography.md"))
    args = parser.parse_args()
    import fem

    scene = phantoms.load_scene(ROOT / "examples" / "thesis_inclusion.json")
    scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, model="linear"))
    base = fem.solve(scene, depths=2.5)  # the measured table is the linear model's
    rows = [measure(scene, base, s) for s in STEPS_MM]
    text = table(rows)
    print(text, end="")
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
               f"load {os.getloadavg()[0]:.1f}")
    doc = (
        "# Elastography: errors against the step size (issue 18)\n\n"
        "`PYTHONPATH=. .venv/bin/python benchmarks/bench_elastography.py` "
        f"({machine}, shared with other sessions).\n\n"
        "Thesis Table 4.1(b) (500 kPa cube in 50 kPa tissue, 12 x 1 mm footprint), one linear "
        "solve, one pair of frames centred on 2 mm per step; RF grid 586 x 139 "
        "(0.0256 x 0.087 mm). Tracker: pymust `sptrack`, a coarse pass with 128-sample "
        "windows on the envelope, then 40-sample windows (0.51 mm) on the RF warped back by "
        "it, on a 0.0128 mm square grid; strain: least-squares "
        "slope over 3 window centres (0.51 mm). Errors away from the zone's edges (depth "
        "1-14 mm, |lateral| <= 5 mm); ratio = median strain in the inclusion's core (tissue "
        "within 1.25 mm of its centre) over the background at the same tissue depths, "
        "3.5-5.5 mm lateral. 'warned': the decorrelation warning (correlation < 0.8).\n\n"
        + text)
    Path(args.write).write_text(doc)
    print(args.write)


if __name__ == "__main__":
    main()

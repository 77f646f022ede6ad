"""Writing a sweep's files: milliseconds per frame beyond the computation (issue 18).

Run from the repository root:  PYTHONPATH=. .venv/bin/python benchmarks/bench_io.py

Computes the frames of ``sonofem sweep examples/thesis_inclusion.json --depths
0:4.5:0.1 --preset fast`` (46 frames, one linear solve) once, then writes that
sweep's files as the CLI does, ``--repeats`` times into a temporary folder: one PNG
and one HDF5 file per frame, the montage PNG, the GIF, the force-depth CSV (and its
plot). Prints the median wall and CPU (process) time of each kind over the repeats,
per frame (the kind's whole time / the number of frames) and in all; each repeat
lays the figures out again, as one CLI run does. The writers are called by their
public names (``sonofem.io.frame``; ``sonofem.frame_io`` in a tree before issue 24's
``sonofem/io/``), so the same script, copied into an older tree, times it for a
before/after table (``--label``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import imaging.io  # noqa: E402
import phantoms  # noqa: E402
from sonofem import pipeline  # noqa: E402

try:
    from sonofem.io import frame as frame_io
except ImportError:  # an older tree: the writers were sonofem/frame_io.py (before issue 24)
    from sonofem import frame_io

KINDS = ("png", "h5", "montage", "gif", "csv")


def write_once(frames, out: Path) -> dict:
    """Write the sweep's files into ``out``; (wall, CPU) seconds per kind."""
    t = {kind: [0.0, 0.0] for kind in KINDS}

    def timed(kind, write, *args, **kwargs):
        wall, cpu = time.perf_counter(), time.process_time()
        write(*args, **kwargs)
        t[kind][0] += time.perf_counter() - wall
        t[kind][1] += time.process_time() - cpu

    for i, fr in enumerate(frames):
        timed("png", frame_io.write_frame_png, fr, out / f"frame_{i:03d}.png")
        timed("h5", frame_io.write_frame_h5, fr, out / f"frame_{i:03d}.h5")
    timed("montage", frame_io.write_montage, frames, out / "montage.png")
    timed("gif", frame_io.write_gif, frames, out / "sweep.gif")
    timed("csv", frame_io.write_force_depth, frames, out / "force_depth.csv",
          out / "force_depth.png")
    return t


def table(times: list[dict], n_frames: int, label: str) -> str:
    """Markdown rows: kind, wall and CPU ms per frame (median over repeats), wall range."""
    rows = []
    for kind in (*KINDS, "total"):
        if kind == "total":
            wall = [sum(v[0] for v in t.values()) for t in times]
            cpu = [sum(v[1] for v in t.values()) for t in times]
        else:
            wall, cpu = [t[kind][0] for t in times], [t[kind][1] for t in times]
        per = 1e3 / n_frames
        rows.append(f"| {label} | {kind} | {per * np.median(wall):.1f} | "
                    f"{per * np.median(cpu):.1f} | {1e3 * np.median(wall):.0f} | "
                    f"{per * min(wall):.1f}-{per * max(wall):.1f} |")
    return "\n".join(rows) + "\n"


HEAD = ("| code | file kind | wall ms per frame (median) | CPU ms per frame (median) | "
        "wall ms in all (median) | wall ms per frame (min-max) |\n"
        "|---|---|---|---|---|---|\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--depths", default="0:4.5:0.1")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--label", default="this tree")
    args = parser.parse_args()
    import dataclasses

    from sonofem.cli import parse_depths

    scene = phantoms.load_scene(ROOT / "examples" / "thesis_inclusion.json")
    scene = dataclasses.replace(scene, fem=dataclasses.replace(scene.fem, preset="fast",
                                                               model="linear"))
    depths = parse_depths(args.depths)
    start = time.perf_counter()
    with warnings.catch_warnings():  # the deepest frames leave the linear range
        warnings.simplefilter("ignore")
        frames = pipeline.sweep(scene, depths)
    compute = time.perf_counter() - start
    times = []
    for _ in range(args.repeats):
        # as one CLI run: the figures are laid out again (cached per process since issue 18)
        getattr(imaging.io, "_CANVASES", {}).clear()
        with tempfile.TemporaryDirectory() as tmp:
            times.append(write_once(frames, Path(tmp)))
    print(f"{len(frames)} frames computed in {compute:.1f} s "
          f"({1e3 * compute / len(frames):.0f} ms per frame, solve included); "
          f"load {os.getloadavg()[0]:.1f}")
    print(HEAD + table(times, len(frames), args.label), end="")


if __name__ == "__main__":
    main()

"""The README's image pair: the breast scene at 4.5 mm, deformed and undeformed.

Reads the frames ``make demo`` writes (``out/demo/deformed`` and ``out/demo/reference``,
thesis Table 4.9 at 0 / 2.5 / 4.5 mm) and draws their last frames side by side into
``docs/images/readme-breast-pair.png``::

    make demo && .venv/bin/python examples/readme_figure.py [DEMO_DIR] [OUT_PNG]
"""

import sys
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def last_frame(folder: Path):
    """The B-mode (dB), its axes (mm) and attributes of a sweep's last frame."""
    path = sorted(folder.glob("frame_*.h5"))[-1]
    with h5py.File(path, "r") as f:
        return (f["bmode"][()], f["depth_mm"][()], f["lateral_mm"][()],
                {k: f.attrs[k] for k in ("depth_mm", "force_N", "fem_model") if k in f.attrs})


def main(argv) -> int:
    demo = Path(argv[1]) if len(argv) > 1 else ROOT / "out" / "demo"
    out = Path(argv[2]) if len(argv) > 2 else ROOT / "docs" / "images" / "readme-breast-pair.png"
    fig, axes = plt.subplots(1, 2, figsize=(7.2, 4.0), constrained_layout=True)
    for ax, name, title in zip(axes, ("deformed", "reference"),
                               ("deformed by the probe", "undeformed tissue"), strict=True):
        bmode, depth, lateral, attrs = last_frame(demo / name)
        extent = [lateral[0], lateral[-1], depth[-1], depth[0]]
        ax.imshow(bmode, cmap="gray", vmin=-50, vmax=0, extent=extent, aspect="equal")
        sub = f"{attrs['depth_mm']:g} mm"
        if name == "deformed":
            sub += f", {attrs.get('fem_model', '')}, {float(attrs['force_N']):.2f} N"
        ax.set_title(f"{title}\n({sub})", fontsize=10)
        ax.set_xlabel("lateral (mm)")
    axes[0].set_ylabel("depth (mm)")
    fig.savefig(out, dpi=100)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

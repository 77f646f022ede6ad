"""Benchmark: the convolution model against an independent shift-invariant SIMUS reference.

Run from the repository root (about 10 min of SIMUS on a loaded 2-core machine; the
reference's line responses are cached in benchmarks/.cache/):

    .venv/bin/python benchmarks/bench_scanner.py [--refresh] [--parts points,brightness,speckle]

The reference (``benchmarks/simus_reference.py``, pymust directly, not the backend
under test) is one L11-5v scan line at ``x = 0``, transmit focused at 15 mm (F# 2),
dynamic receive F# 1.5; points are moved under it (shift invariant). The model is
``imaging.simulate_bmode`` with the same probe and focus.

* ``points``: a point at 2, 5, 10, 15, 20, 25 mm (all six in each call), lateral
  offsets 0-1 mm in 0.02 mm steps (mirrored): lateral FWHM along the row of the
  peak, axial FWHM along the line; the model's point images measured alike.
  Target: within 10 %.
* ``brightness``: the mean intensity against depth of speckle, no TGC, as the
  expectation ``E[I(z)] = rho sum_k |h_k(z)|^2`` over scatterer positions: points on
  a grid (lateral 0-2 mm step 0.1, elevation 0-3 mm step 0.25, both mirrored by
  symmetry; depth 0.5-25.5 mm step 0.5, 26 points 1 mm apart per call) weighted by
  their cell; the model: 4 speckle realisations (200k scatterers, 12 x 26 mm,
  elevation +-3 mm), the mean over the central 8 mm. Both in 1 mm bins from 1 to
  25 mm, each normalised to its mean over the bins, dB. Target: within 1.5 dB.
* ``axial`` (not in the default parts): the axial FWHM of a point under the line at
  1-25.5 mm in 0.5 mm steps (two SIMUS calls, points 1 mm apart), against the model's
  axial kernel at each depth (the pulse of a focused line, ``imaging/pulse.py``) and
  against the one undispersed pulse (``imaging.beam.must_axial_fwhm_mm``), and the same
  element sum with pymust's four-Gaussian lens integral (``pfield``'s ``MGBMcoeff(4)``)
  in place of the exact Fresnel integral: what of the difference is SIMUS's
  approximation.
* ``backend`` (not in the default parts): the SIMUS backend's lateral point widths
  with lines 0.05 mm apart (one column each) and 0.3 mm apart (three columns, the scan
  before issue 30), points 0.16 mm off the centre, against the reference.
* ``speckle``: speckle size (FWHM of the intensity autocovariance). Reference: for
  fully developed speckle the intensity autocovariance is ``|R_h|^2``, ``R_h`` the
  autocorrelation of the complex point response summed over elevation (Wagner et
  al. 1983, IEEE Trans. Sonics Ultrason. 30:156), from the point responses at
  elevations 0-2.5 mm (step 0.5, mirrored) within +-1 mm of each depth; the model:
  ``imaging.metrics.speckle_size_mm`` in 4 mm bands around each depth (the band's
  quadratic depth trend of log intensity divided out), mean of 4 realisations (10
  scatterers per resolution cell). Target: within 10 %.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/ (the script's own folder)
from simus_reference import FOCUS_MM, Line

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imaging  # noqa: E402
from imaging import metrics  # noqa: E402
from phantoms.probes import settings_for_probe  # noqa: E402

POINT_DEPTHS = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0)
OFFSETS = np.round(np.arange(0.0, 1.0 + 1e-9, 0.02), 4)
MODEL = settings_for_probe("L11-5v", transmit_focus_mm=FOCUS_MM)
ZONE_DEPTH_MM = 26.0
CACHE = ROOT / "benchmarks" / ".cache"


def cached(name, compute, refresh):
    path = CACHE / f"scanner_{name}.npz"
    if path.exists() and not refresh:
        return dict(np.load(path))
    start = time.perf_counter()
    data = compute()
    data["seconds"] = time.perf_counter() - start
    CACHE.mkdir(exist_ok=True)
    np.savez_compressed(path, **data)
    return data


def mirrored(iq_by_offset):
    """(n_offsets, nz) at offsets 0..D -> (2 n - 1, nz) at -D..D (the line is symmetric)."""
    return np.concatenate([iq_by_offset[:0:-1], iq_by_offset])


def reference_points(line, elevations=(0.0,)):
    out = np.empty((len(elevations), OFFSETS.size, line.depth_mm.size), dtype=complex)
    for i, y in enumerate(elevations):
        for j, d in enumerate(OFFSETS):
            out[i, j] = line.iq([[d, y, z] for z in POINT_DEPTHS])
    return {"iq": out, "elevations": np.asarray(elevations), "depth": line.depth_mm}


def point_widths_reference(data):
    iq = mirrored(np.abs(data["iq"][0]))  # (offsets, depth)
    z = data["depth"]
    dz, dx = z[1] - z[0], OFFSETS[1] - OFFSETS[0]
    centre = OFFSETS.size - 1
    out = []
    for zs in POINT_DEPTHS:
        rows = np.flatnonzero(np.abs(z - zs) < 0.6)
        i = rows[np.argmax(iq[centre, rows])]
        out.append((metrics.fwhm(iq[:, i], dx), metrics.fwhm(iq[centre, rows], dz)))
    return out


def point_widths_model():
    out = []
    for zs in POINT_DEPTHS:
        image = imaging.simulate_bmode([[0.0, 0.0, zs]], [1.0], width_mm=4.0,
                                       depth_mm=ZONE_DEPTH_MM, settings=MODEL)
        env = image.envelope
        dz, dx = image.rf_spacing_mm
        i, j = np.unravel_index(np.argmax(env), env.shape)
        half = int(round(0.6 / dz))
        out.append((metrics.fwhm(env[i], dx), metrics.fwhm(env[i - half:i + half + 1, j], dz)))
    return out


def reference_brightness(line):
    xs = np.round(np.arange(0.0, 2.0 + 1e-9, 0.1), 4)
    ys = np.round(np.arange(0.0, 3.0 + 1e-9, 0.25), 4)
    energy = np.zeros(line.depth_mm.size)
    for x in xs:
        wx = 0.1 * (1.0 if x == 0 else 2.0)  # mirrored in x
        for y in ys:
            wy = 0.25 * (1.0 if y == 0 else 2.0)  # mirrored in y
            for start in (0.5, 1.0):
                iq = line.iq([[x, y, z] for z in np.arange(start, 25.6, 1.0)])
                energy += wx * wy * 0.5 * np.abs(iq) ** 2
    return {"intensity": energy, "depth": line.depth_mm}


def bins_db(intensity, depth):
    means = np.array([intensity[(depth >= a) & (depth < a + 1)].mean() for a in range(1, 25)])
    return 10 * np.log10(means / means.mean())


def model_speckle(seed, per_cell=None, width=12.0, half_height=3.0):
    rng = np.random.default_rng(seed)
    psf = imaging.psf_from_settings(MODEL, ZONE_DEPTH_MM)
    n = 200_000 if per_cell is None else int(
        per_cell * (width + 4) * (ZONE_DEPTH_MM + 0.5) * 2 * half_height
        / psf.resolution_cell_volume_mm3)
    pos = np.column_stack([rng.uniform(-width / 2 - 2, width / 2 + 2, n),
                           rng.uniform(-half_height, half_height, n),
                           rng.uniform(0.0, ZONE_DEPTH_MM + 0.5, n)])
    return imaging.simulate_bmode(pos, rng.standard_normal(n), width_mm=width,
                                  depth_mm=ZONE_DEPTH_MM, settings=MODEL)


def speckle_reference(data):
    """(axial, lateral) speckle FWHM at each point depth from |R_h|^2 summed over elevation."""
    from scipy import signal

    z = data["depth"]
    dz, dx = z[1] - z[0], OFFSETS[1] - OFFSETS[0]
    out = []
    for zs in POINT_DEPTHS:
        rows = np.flatnonzero(np.abs(z - zs) < 1.0)
        r = 0.0
        for y, iq in zip(data["elevations"], data["iq"], strict=True):
            h = mirrored(iq[:, rows]).T  # (depth, lateral)
            weight = 1.0 if y == 0 else 2.0
            r = r + weight * signal.correlate(h, h, mode="full", method="fft")
        c = np.abs(r) ** 2
        iz, ix = np.unravel_index(np.argmax(c), c.shape)
        out.append((metrics.fwhm(c[:, ix], dz), metrics.fwhm(c[iz], dx)))
    return out


def speckle_model(seeds=(0, 1, 2, 3)):
    sizes = []
    for seed in seeds:
        image = model_speckle(seed, per_cell=10.0, width=6.0)
        dz, dx = image.rf_spacing_mm
        z = image.rf_depth_mm
        row = []
        for zs in POINT_DEPTHS:
            rows = (z >= max(zs - 2.0, 0.5)) & (z < zs + 2.0)
            env = image.envelope[rows]
            # the beam's brightness changes with depth (up to 5 dB/mm near the face): a
            # quadratic fit to the log of the row-mean intensity is divided out first, or
            # the trend widens the autocovariance along depth
            log_i = np.log((env ** 2).mean(axis=1))
            trend = np.polyval(np.polyfit(z[rows], log_i, 2), z[rows])
            row.append(metrics.speckle_size_mm(env / np.exp(trend / 2)[:, None], dx, dz))
        sizes.append(row)
    return np.mean(sizes, axis=0), np.std(sizes, axis=0)


def reference_axial(line):
    """Axial FWHM (mm) of a point under the line at 1-25.5 mm, step 0.5 mm."""
    z = line.depth_mm
    depths, widths = [], []
    for start in (1.0, 1.5):
        points = np.arange(start, 25.6, 1.0)
        iq = np.abs(line.iq([[0.0, 0.0, d] for d in points]))
        for d in points:
            rows = np.flatnonzero(np.abs(z - d) < 0.4)
            depths.append(d)
            widths.append(metrics.fwhm(iq[rows], z[1] - z[0]))
    order = np.argsort(depths)
    return {"depth": np.asarray(depths)[order], "fwhm": np.asarray(widths)[order]}


def mgbm_axial_fwhm(depths):
    """The model's on-axis pulse FWHM (mm) with pymust's four-Gaussian strip (y = 0)."""
    import warnings

    from imaging import pulse

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pymust.pfield import MGBMcoeff
    a, b = MGBMcoeff(4)

    def strip(y, r, lam, height, focus):  # strip_factor's normalisation: / sqrt(j lam r)
        k = 2.0 * np.pi / lam
        alpha = 0.5j * (1.0 / focus - 1.0 / r)
        m = sum(an * np.sqrt(np.pi / (k * alpha + bn / height**2))
                for an, bn in zip(a, b, strict=True))
        return m / np.sqrt(1j * lam * r) * np.ones_like(y)

    exact = pulse.strip_factor
    pulse.strip_factor = strip
    try:
        p = MODEL
        return pulse.axial_tables.__wrapped__(
            tuple(depths), p.centre_frequency_mhz, p.bandwidth, p.speed_of_sound_m_s,
            p.pitch_mm, p.element_width_mm, p.elements, FOCUS_MM / p.f_number_transmit,
            FOCUS_MM, p.f_number_receive, p.element_height_mm, p.elevation_focus_mm)[0]
    finally:
        pulse.strip_factor = exact


def backend_widths(line_pitch_mm, columns, offset_mm):
    """The SIMUS backend's point widths (points ``offset_mm`` off the centre line), mm."""
    import dataclasses
    import io
    import warnings

    from imaging.simus import simulate_simus

    settings = dataclasses.replace(MODEL, model="simus", line_pitch_mm=line_pitch_mm,
                                   columns_per_line=columns)
    pos = np.array([[offset_mm, 0.0, zs] for zs in POINT_DEPTHS])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the undersampling warning, expected at 0.3 mm
        image = simulate_simus(pos, np.ones(len(pos)), width_mm=2.1, depth_mm=ZONE_DEPTH_MM,
                               settings=settings, stream=io.StringIO())
    dz, dx = image.rf_spacing_mm
    out = []
    for zs in POINT_DEPTHS:
        rows = np.flatnonzero(np.abs(image.rf_depth_mm - zs) < 0.6)
        sub = image.envelope[rows]
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        out.append(metrics.fwhm(image.envelope[rows[0] + i], dx))
    return out


def pct(model, ref):
    return 100.0 * (model / ref - 1.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--refresh", action="store_true", help="recompute the reference")
    parser.add_argument("--parts", default="points,brightness,speckle")
    args = parser.parse_args(argv)
    parts = args.parts.split(",")
    print(f"machine: {os.cpu_count()} CPUs, {cpu_model()}; numpy {np.__version__}, python "
          f"{platform.python_version()}; load average {os.getloadavg()[0]:.1f}")
    line = Line()
    verdicts = []
    if "points" in parts or "speckle" in parts:
        pts = cached("points", lambda: reference_points(line), args.refresh)
    if "points" in parts:
        ref, mod = point_widths_reference(pts), point_widths_model()
        print(f"\nPoint targets, envelope FWHM (mm); reference {float(pts['seconds']):.0f} s of "
              "SIMUS\n")
        print("| depth mm | lateral SIMUS ref. | lateral model | diff | axial SIMUS ref. | "
              "axial model | diff |")
        print("|---:|---:|---:|---:|---:|---:|---:|")
        worst = [0.0, 0.0]
        for zs, (rl, ra), (ml, ma) in zip(POINT_DEPTHS, ref, mod, strict=True):
            dl, da = pct(ml, rl), pct(ma, ra)
            worst = [max(worst[0], abs(dl)), max(worst[1], abs(da))]
            print(f"| {zs:g} | {rl:.3f} | {ml:.3f} | {dl:+.1f} % | {ra:.3f} | {ma:.3f} | "
                  f"{da:+.1f} % |")
        verdicts.append(("point FWHM lateral, 2-25 mm", "within 10 %", f"worst {worst[0]:.1f} %",
                         worst[0] <= 10))
        verdicts.append(("point FWHM axial, 2-25 mm", "within 10 %", f"worst {worst[1]:.1f} %",
                         worst[1] <= 10))
    if "brightness" in parts:
        br = cached("brightness", lambda: reference_brightness(line), args.refresh)
        ref = bins_db(br["intensity"], br["depth"])
        model = []
        for seed in range(4):
            image = model_speckle(seed)
            cols = np.abs(image.rf_lateral_mm) < 4.0
            model.append((image.envelope[:, cols] ** 2).mean(axis=1))
        mod = bins_db(np.mean(model, axis=0), image.rf_depth_mm)
        print(f"\nMean brightness, no TGC (dB, each normalised to its mean over 1-25 mm); "
              f"reference {float(br['seconds']):.0f} s of SIMUS\n")
        print("| depth mm | " + " | ".join(f"{a + 0.5:g}" for a in range(1, 25)) + " |")
        print("|---|" + "---:|" * 24)
        print("| SIMUS ref. | " + " | ".join(f"{v:+.1f}" for v in ref) + " |")
        print("| model | " + " | ".join(f"{v:+.1f}" for v in mod) + " |")
        print("| diff | " + " | ".join(f"{v:+.1f}" for v in mod - ref) + " |")
        worst = float(np.abs(mod - ref).max())
        verdicts.append(("brightness vs depth, 1 mm bins 1-25 mm", "within 1.5 dB",
                         f"worst {worst:.2f} dB", worst <= 1.5))
    if "speckle" in parts:
        sp = cached("speckle", lambda: reference_points(line, (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)),
                    args.refresh)
        ref = speckle_reference(sp)
        mean, sd = speckle_model()
        print(f"\nSpeckle size (FWHM of the intensity autocovariance, mm); reference from "
              f"|R_h|^2 ({float(sp['seconds']):.0f} s of SIMUS), model: mean of 4 realisations "
              "(+- sd)\n")
        print("| depth mm | lateral ref. | lateral model | diff | axial ref. | axial model "
              "| diff |")
        print("|---:|---:|---:|---:|---:|---:|---:|")
        worst = [0.0, 0.0]
        for zs, (ra, rl), (ma, ml), (sa, sl) in zip(POINT_DEPTHS, ref, mean, sd, strict=True):
            dl, da = pct(ml, rl), pct(ma, ra)
            worst = [max(worst[0], abs(dl)), max(worst[1], abs(da))]
            print(f"| {zs:g} | {rl:.3f} | {ml:.3f} +- {sl:.3f} | {dl:+.1f} % | {ra:.3f} | "
                  f"{ma:.3f} +- {sa:.3f} | {da:+.1f} % |")
        verdicts.append(("speckle size lateral", "within 10 %", f"worst {worst[0]:.1f} %",
                         worst[0] <= 10))
        verdicts.append(("speckle size axial", "within 10 %", f"worst {worst[1]:.1f} %",
                         worst[1] <= 10))
    if "axial" in parts:
        from imaging.beam import FWHM_PER_SIGMA, must_axial_fwhm_mm

        ax = cached("axial", lambda: reference_axial(line), args.refresh)
        beam = imaging.psf_from_settings(MODEL, ZONE_DEPTH_MM).beam
        model = FWHM_PER_SIGMA * np.interp(ax["depth"], beam.depth_mm, beam.sigma_axial_table_mm)
        one = must_axial_fwhm_mm(MODEL.centre_frequency_mhz, MODEL.bandwidth,
                                 MODEL.speed_of_sound_m_s)
        print("\nAxial FWHM of a point under the line (mm): the model's kernel at each depth "
              "and the one undispersed pulse\n")
        mgbm = mgbm_axial_fwhm(ax["depth"])
        print("| depth mm | SIMUS ref. | model | diff | one pulse | diff | model, pymust's "
              "strip | diff |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|")
        for d, r, m, g in zip(ax["depth"], ax["fwhm"], model, mgbm, strict=True):
            print(f"| {d:g} | {r:.3f} | {m:.3f} | {pct(m, r):+.1f} % | {one:.3f} | "
                  f"{pct(one, r):+.1f} % | {g:.3f} | {pct(g, r):+.1f} % |")
        for name, w in (("model", model), ("one pulse", one), ("model, pymust's strip", mgbm)):
            diff = np.abs(pct(np.broadcast_to(w, ax["fwhm"].shape), ax["fwhm"]))
            print(f"{name}: mean |diff| {diff.mean():.1f} %, worst {diff.max():.1f} % at "
                  f"{ax['depth'][diff.argmax()]:g} mm")
    if "backend" in parts:
        ref = point_widths_reference(cached("points", lambda: reference_points(line),
                                            args.refresh))
        fine = backend_widths(0.05, 1, 0.16)
        coarse = backend_widths(0.3, 3, 0.16)
        print("\nThe SIMUS backend (imaging/simus.py), points 0.16 mm off the centre, lateral "
              "FWHM (mm) against the reference\n")
        print("| depth mm | reference | backend, lines 0.05 mm, 1 column | diff | backend, lines "
              "0.3 mm, 3 columns | diff |")
        print("|---:|---:|---:|---:|---:|---:|")
        for zs, (rl, _), f, c in zip(POINT_DEPTHS, ref, fine, coarse, strict=True):
            print(f"| {zs:g} | {rl:.3f} | {f:.3f} | {pct(f, rl):+.1f} % | {c:.3f} | "
                  f"{pct(c, rl):+.1f} % |")
    if not verdicts:
        return
    print("\n| criterion | target | measured | verdict |\n|---|---|---|---|")
    for name, target, measured, ok in verdicts:
        print(f"| {name} | {target} | {measured} | {'met' if ok else 'MISSED'} |")


if __name__ == "__main__":
    main()

"""Benchmark: the convolution model against SIMUS (pymust) on the same scatterers (issue 14).

Run from the repository root (SIMUS takes minutes; the result is cached):

    .venv/bin/python benchmarks/bench_simus.py [--width 3] [--per-cell 10] [--write]
    .venv/bin/python benchmarks/bench_simus.py --snr-only --snr-density 4 --snr-width 0.6

L11-5v, one focused transmit per scan line at 15 mm (F# 2), dynamic receive F# 1.5.

* Point targets at 5, 10, 15, 20, 25 mm (alone, so that speckle does not bias
  their widths): envelope FWHM, lateral and axial, at each depth.
* Fully developed speckle: uniform scatterers, N(0, 1) amplitudes, at least
  ``--per-cell`` per resolution cell at the focus (the convolution model's
  FWHM_x FWHM_y FWHM_z there), in a ``--width`` mm wide zone from 3 to 27 mm,
  elevation +-0.75 mm (the same slab for both models). Speckle size (FWHM of
  the intensity autocovariance, ``imaging.metrics.speckle_size_mm``) and SNR in
  5 mm bands, the envelope divided by its smooth depth trend first (the beam's
  gain changes with depth: a quadratic fit to the log of the row-mean intensity
  in the band; dividing each row by its own mean would remove speckle variance
  and bias the SNR up); the mean brightness profile (1 mm bins, dB, each model normalised
  to its mean over 5-25 mm).
* ``--seeds``: speckle realisations imaged by both models (the tables give their
  mean); ``--realisations``: more convolution-only realisations, whose standard
  deviation is each estimator's own spread, and the SNR at 4x the density (fully
  developed speckle).
* ``--snr-density``: the SNR on fully developed speckle, both models: that many
  times ``--per-cell``, in a ``--snr-width`` mm zone (0.6: three scan lines) with
  scatterers only at 8.5-21.5 mm (the 10-15 and 15-20 mm bands, where the speckle
  is partly developed at ``--per-cell``; also pooled), ``--snr-seeds`` SIMUS images
  (each cached) taken together; the standard error from groups of as many
  convolution realisations. SIMUS's cost is scatterers x transmits: at 4x and
  0.6 mm, 52k scatterers x 3 transmits, 3-8 min per image (load 3-9, 2026-12-15).
  Alone: ``--snr-only`` (``--snr-cached-only`` leaves out seeds not cached).
* Wall time of each model on the speckle scatterers (speed ratio).

Prints Markdown tables; ``--write`` also writes docs/bench-simus.md and
docs/bench-simus.png (images side by side). The SIMUS images are cached in
``benchmarks/.cache/`` (delete the file to recompute).
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/ (the script's own folder)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imaging  # noqa: E402
from imaging import metrics  # noqa: E402
from imaging.simus import simulate_simus  # noqa: E402
from phantoms.probes import settings_for_probe  # noqa: E402

DEPTHS = (5.0, 10.0, 15.0, 20.0, 25.0)
BANDS = ((5.0, 10.0), (10.0, 15.0), (15.0, 20.0), (20.0, 25.0))
ZONE_DEPTH_MM = 28.0
HALF_HEIGHT_MM = 0.75
# the scan of the cached images: lines one element pitch (0.3 mm) apart, 3 columns each
# (issue 30: that undersamples the beam; benchmarks/bench_scanner.py is shift invariant)
SETTINGS = settings_for_probe("L11-5v", transmit_focus_mm=15.0, model="simus", line_pitch_mm=0.3,
                              columns_per_line=3)

#: Resolution cell at the focus (FWHM_x FWHM_y sigma_z, mm^3) that sets the speckle
#: scatterer count: the Gaussian-beam model's of 2026-12-14, frozen so that the
#: cached SIMUS run (46,147 scatterers at the defaults) stays valid as the model changes.
RESOLUTION_CELL_MM3 = 0.0390058195904052

#: Density factor of the convolution-only check of fully developed speckle (SNR).
DENSE_FACTOR = 4.0


#: ``--snr-density``: the SNR on fully developed speckle, SIMUS and convolution, in
#: a narrow zone (``--snr-width``) and only at these depths (the bands where the
#: speckle is partly developed at ``--per-cell``; the beam is alike in both, around
#: the 15 mm focus): scatterers from SNR_SCATTER_MM[0] to [1] mm deep, zone
#: SNR_ZONE_DEPTH_MM deep; the bands are also pooled (SNR of their pixels together).
SNR_BANDS = ((10.0, 15.0), (15.0, 20.0))
SNR_SCATTER_MM = (8.5, 21.5)
SNR_ZONE_DEPTH_MM = 22.0


def speckle_scatterers(width, per_cell, seed=0, z_range=(3.0, 27.0)):
    cell = RESOLUTION_CELL_MM3
    x0, x1, (z0, z1) = -width / 2 - 1.0, width / 2 + 1.0, z_range
    volume = (x1 - x0) * (z1 - z0) * 2 * HALF_HEIGHT_MM
    n = int(math.ceil(per_cell * volume / cell))
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(-HALF_HEIGHT_MM, HALF_HEIGHT_MM, n),
                           rng.uniform(z0, z1, n)])
    return pos, rng.standard_normal(n), cell


def simus_cache(name):
    return ROOT / "benchmarks" / ".cache" / f"simus_{name}.npz"


def cached_simus(name, pos, amp, width, refresh, depth_mm=ZONE_DEPTH_MM):
    cache = simus_cache(name)
    if cache.exists() and not refresh:
        data = np.load(cache)
        if data["positions"].shape == pos.shape and np.array_equal(data["positions"], pos):
            return data["envelope"], data["depth"], data["lateral"], float(data["seconds"])
    start = time.perf_counter()
    image = simulate_simus(pos, amp, width_mm=width, depth_mm=depth_mm, settings=SETTINGS)
    seconds = time.perf_counter() - start
    cache.parent.mkdir(exist_ok=True)
    np.savez_compressed(cache, positions=pos, envelope=image.envelope, depth=image.rf_depth_mm,
                        lateral=image.rf_lateral_mm, seconds=seconds)
    return image.envelope, image.rf_depth_mm, image.rf_lateral_mm, seconds


def convolution(pos, amp, width, repeats=5, depth_mm=ZONE_DEPTH_MM):
    conv = dataclasses.replace(SETTINGS, model="convolution")
    image = imaging.simulate_bmode(pos, amp, width_mm=width, depth_mm=depth_mm,
                                   settings=conv)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        imaging.simulate_bmode(pos, amp, width_mm=width, depth_mm=depth_mm, settings=conv)
        times.append(time.perf_counter() - start)
    return image, float(np.median(times))


def point_widths(envelope, depth, lateral):
    dz, dx = depth[1] - depth[0], lateral[1] - lateral[0]
    out = []
    for z in DEPTHS:
        rows = np.flatnonzero(abs(depth - z) < 1.0)
        sub = envelope[rows]
        i, j = np.unravel_index(np.argmax(sub), sub.shape)
        i += rows[0]
        half = int(round(0.6 / dz))
        out.append((metrics.fwhm(envelope[i], dx),
                    metrics.fwhm(envelope[i - half:i + half + 1, j], dz)))
    return out


def depth_trend(env, depth):
    """Smooth depth trend of the envelope: sqrt of a quadratic fit to log row-mean intensity."""
    log_i = np.log(np.mean(env**2, axis=1))
    fit = np.polyval(np.polyfit(depth - depth.mean(), log_i, 2), depth - depth.mean())
    return np.exp(fit / 2)[:, None]


def band_stats(envelope, depth, lateral, width):
    dz, dx = depth[1] - depth[0], lateral[1] - lateral[0]
    cols = np.abs(lateral) <= width / 2 - 0.5  # half a mm in from the zone's edges
    rows_all = []
    for z0, z1 in BANDS:
        rows = (depth >= z0) & (depth < z1)
        env = envelope[rows][:, cols]
        env = env / depth_trend(env, depth[rows])
        axial, lat = metrics.speckle_size_mm(env, dx, dz)
        rows_all.append((axial, lat, metrics.envelope_snr(env)))
    return rows_all


def brightness_db(envelope, depth, lateral, width, bin_mm=1.0):
    cols = np.abs(lateral) <= width / 2 - 0.5
    edges = np.arange(5.0, 25.0 + 1e-9, bin_mm)
    means = np.array([np.mean(envelope[(depth >= a) & (depth < b)][:, cols] ** 2)
                      for a, b in zip(edges[:-1], edges[1:], strict=True)])
    db = 10 * np.log10(means)
    return edges[:-1] + 0.5, db - np.mean(db)


def pct(a, b):
    return f"{100 * (a / b - 1):+.1f} %"


def single_transmit_widths():
    """Receive-beam FWHM at each point depth: SIMUS with one transmit, and the model.

    SIMUS: one transmit centred on the point, columns every 0.02 mm all beamformed
    with it, so the transmit weighs every column alike and the lateral profile is
    the receive beam alone (the line scan of :func:`imaging.simus.simulate_simus`
    beamforms three columns per transmit, lines one pitch apart). One SIMUS call
    per point: seconds. The model: :func:`imaging.beam.focused_lateral_field` with a
    one-element transmit (its beam is flat over the receive beam).
    """
    import warnings

    from imaging import simus

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import pymust
    pitch = SETTINGS.pitch_mm
    n_sub = 85
    param = simus._param(pymust, SETTINGS, n_sub)
    xe = (np.arange(n_sub) - (n_sub - 1) / 2) * pitch
    focus = SETTINGS.transmit_focus_mm
    delays = np.asarray(pymust.txdelay(0.0, focus * 1e-3, param), dtype=float).ravel()
    apod = (np.abs(xe) <= focus / SETTINGS.f_number_transmit / 2 + 1e-9).astype(float)
    dx = 0.02
    px = dx * np.arange(-40, 41)
    out = []
    for z in DEPTHS:
        pz = np.arange(z - 0.3, z + 0.3, 0.01)
        X, Z = np.meshgrid(px, pz)
        n_t = int(math.ceil((2 * math.hypot(z + 2, n_sub * pitch / 2) / 1540e3 + 4 / 7.6e6)
                            * param.fs)) + 8
        matrix = simus._das_matrix(pymust, (n_t, n_sub), X * 1e-3, Z * 1e-3,
                                   np.where(apod > 0, delays, np.nan), param)
        rf = simus._simus_rf(pymust, np.zeros(1), np.array([1e-6]), np.array([z * 1e-3]),
                             np.ones(1), delays, apod, param, n_t)
        env = np.abs(simus._beamform(pymust, rf, matrix, param, X.shape))
        i = np.unravel_index(np.argmax(env), env.shape)[0]
        s = SETTINGS
        h = imaging.beam.focused_lateral_field(
            [z], px, centre_frequency_mhz=s.centre_frequency_mhz, bandwidth=s.bandwidth,
            speed_of_sound_m_s=s.speed_of_sound_m_s, pitch_mm=pitch,
            element_width_mm=s.element_width_mm, elements=s.elements,
            transmit_aperture_mm=pitch, transmit_focus_mm=focus,
            f_number_receive=s.f_number_receive, element_height_mm=s.element_height_mm,
            elevation_focus_mm=s.elevation_focus_mm)[0]
        out.append((metrics.fwhm(env[i], dx), metrics.fwhm(np.abs(h), dx)))
    return out


def mean_sd(values):
    """Mean and sample standard deviation along axis 0."""
    a = np.asarray(values, dtype=float)
    return a.mean(axis=0), (a.std(axis=0, ddof=1) if a.shape[0] > 1 else np.zeros(a.shape[1:]))


def snr_of_bands(envelopes, depth):
    """SNR in each of SNR_BANDS and pooled over them, of images taken together.

    Parameters
    ----------
    envelopes : list of (rows, columns) arrays
        Images on the same grid (every column used: the scatterers reach 1 mm
        beyond the zone's sides, so the edge columns see speckle as the middle
        ones do).
    depth : (rows,) array, mm

    Returns
    -------
    (len(SNR_BANDS) + 1,) list of float
        The SNR of all the images' pixels in each band, then in the bands pooled.
        Each band of each image is divided by a depth trend whose shape is fitted
        to all the images together (:func:`depth_trend` of the images scaled to one
        mean intensity) and then by its own mean, so that one scalar per image and
        band is removed: a trend fitted to one narrow image absorbs part of its
        row-to-row speckle variance and biases its SNR up (+0.03 at 0.6 mm, 64
        convolution images), and images pooled without their own scale (narrow
        images' brightness differs by ~8 %) bias it down (-0.02 for 16 images).
    """
    return _snr_parts(envelopes, depth)[0]


def snr_each(envelopes, depth):
    """Each image's SNR values as :func:`snr_of_bands` gives them (trend shape from all)."""
    per_image = _snr_parts(envelopes, depth)[1]
    return [[metrics.envelope_snr(p) for p in parts]
            + [metrics.envelope_snr(np.vstack(parts))] for parts in per_image]


def _snr_parts(envelopes, depth):
    parts, per_image = [], [[] for _ in envelopes]
    for z0, z1 in SNR_BANDS:
        rows = (depth >= z0) & (depth < z1)
        band = [e[rows] / math.sqrt(np.mean(e[rows] ** 2)) for e in envelopes]
        trend = depth_trend(np.hstack(band), depth[rows])
        normed = [e / trend / np.mean(e / trend) for e in band]
        for i, e in enumerate(normed):
            per_image[i].append(e)
        parts.append(np.hstack(normed))
    pooled = [metrics.envelope_snr(p) for p in parts] + [metrics.envelope_snr(np.vstack(parts))]
    return pooled, per_image


def snr_check(args, say):
    """SIMUS and the convolution model at ``--snr-density`` x ``--per-cell`` (SNR only)."""
    width, density = args.snr_width, args.snr_density
    per_cell = density * args.per_cell
    seeds = [int(v) for v in args.snr_seeds.split(",") if v.strip()]
    conv = dataclasses.replace(SETTINGS, model="convolution")

    def conv_env(pos, amp):
        img = imaging.simulate_bmode(pos, amp, width_mm=width, depth_mm=SNR_ZONE_DEPTH_MM,
                                     settings=conv)
        return img.envelope, img.rf_depth_mm

    s_env, c_env, seconds, used = [], [], [], []
    n = speckle_scatterers(width, per_cell, z_range=SNR_SCATTER_MM)[0].shape[0]
    for seed in seeds:
        pos, amp, _ = speckle_scatterers(width, per_cell, seed=3000 + seed,
                                         z_range=SNR_SCATTER_MM)
        name = f"snr_w{width:g}_d{density:g}_n{n}_seed{seed}"
        if args.snr_cached_only and not simus_cache(name).exists():
            say(f"(SNR seed {seed}: no cached SIMUS image {simus_cache(name).name}, left out)")
            continue
        env, s_depth, _, sec = cached_simus(name, pos, amp, width, args.refresh,
                                            depth_mm=SNR_ZONE_DEPTH_MM)
        s_env.append(env)
        env, c_depth = conv_env(pos, amp)
        c_env.append(env)
        seconds.append(sec)
        used.append(seed)
    k = len(used)
    # the estimator's spread for k images of this zone, and its expectation: groups
    # of k convolution realisations, each group estimated as the k SIMUS images are
    groups, g_k = 32, max(k, 1)

    def group_stats(cell_count, base):
        vals = []
        for g in range(groups):
            envs = []
            for r in range(g_k):
                pos, amp, _ = speckle_scatterers(width, cell_count, seed=base + g * g_k + r,
                                                 z_range=SNR_SCATTER_MM)
                env, depth = conv_env(pos, amp)
                envs.append(env)
            vals.append(snr_of_bands(envs, depth))
        return mean_sd(vals)

    r_m, r_sd = group_stats(per_cell, 100_000)
    r1_m, r1_sd = group_stats(args.per_cell, 200_000)
    target, tol = metrics.RAYLEIGH_SNR, 0.05
    say(f"Speckle SNR on fully developed speckle: {density:g}x the density above "
        f"({per_cell:g} per resolution cell at the focus, {n:,} scatterers per "
        f"realisation), zone {width:g} mm wide ({width + 2:g} mm of scatterers) and "
        f"{SNR_ZONE_DEPTH_MM:g} mm deep, scatterers {SNR_SCATTER_MM[0]:g}-"
        f"{SNR_SCATTER_MM[1]:g} mm deep, every image column; SIMUS seeds "
        f"{','.join(str(v) for v in used) or '-'} ({k} images, {sum(seconds):.0f} s of "
        f"SIMUS in all, loaded machine) and the convolution model on the same scatterers, "
        f"the {k} images taken together (one depth trend per band); s.e.: the standard "
        f"deviation of that estimate over {groups} groups of {g_k} convolution "
        f"realisations of this zone; target {target:.3f} +- {tol:g}")
    say()
    say(f"| band mm | SIMUS, {k} images | SIMUS, each image | s.e. from SIMUS's own images "
        f"(sd / sqrt({k})) | convolution, same scatterers | s.e. | SIMUS - conv. "
        f"| conv. expectation ({groups} x {g_k} realisations) | the same at "
        f"{args.per_cell:g} per cell | verdict SIMUS / conv. |")
    say("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    labels = [f"{a:g}-{b:g}" for a, b in SNR_BANDS] + [
        f"{SNR_BANDS[0][0]:g}-{SNR_BANDS[-1][1]:g} pooled"]
    s_v = snr_of_bands(s_env, s_depth) if k else None
    s_each = np.array(snr_each(s_env, s_depth)) if k else None
    c_v = snr_of_bands(c_env, c_depth) if k else None
    verdicts = []
    for b, label in enumerate(labels):
        sem = r_sd[b]
        if k:
            sm, cm = s_v[b], c_v[b]
            verdict = " / ".join("met" if abs(v - target) <= tol else "MISSED" for v in (sm, cm))
            verdicts.append((label, sm, cm, sem))
            own = s_each[:, b].std(ddof=1) / math.sqrt(k) if k > 1 else float("nan")
            cols = (f"{sm:.3f} | {'/'.join(f'{v:.2f}' for v in s_each[:, b])} | {own:.3f} | "
                    f"{cm:.3f} | {sem:.3f} | {sm - cm:+.3f}")
        else:
            verdict, cols = "no SIMUS image", f"- | - | - | - | {sem:.3f} | -"
        say(f"| {label} | {cols} | {r_m[b]:.3f} +- {r_sd[b] / math.sqrt(groups):.3f} "
            f"| {r1_m[b]:.3f} +- {r1_sd[b] / math.sqrt(groups):.3f} | {verdict} |")
    say()
    return verdicts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--width", type=float, default=3.0, help="zone width, mm")
    parser.add_argument("--per-cell", type=float, default=10.0)
    parser.add_argument("--seeds", default="0,1",
                        help="speckle realisations imaged by both models (SIMUS: ~35 min "
                             "each unless cached)")
    parser.add_argument("--realisations", type=int, default=16,
                        help="extra convolution-only realisations: the estimators' spread")
    parser.add_argument("--refresh", action="store_true", help="recompute the SIMUS images")
    parser.add_argument("--snr-density", type=float, default=4.0,
                        help="SNR check at this multiple of --per-cell (0: skip it)")
    parser.add_argument("--snr-width", type=float, default=0.6,
                        help="zone width of the SNR check, mm (3 scan lines at 0.6)")
    parser.add_argument("--snr-seeds", default="0,1,2,3",
                        help="SIMUS images of the SNR check (3-8 min each, loaded "
                             "machine, unless cached)")
    parser.add_argument("--snr-cached-only", action="store_true",
                        help="leave out SNR seeds whose SIMUS image is not cached")
    parser.add_argument("--snr-only", action="store_true",
                        help="run only the SNR check (no tables above it, no --write)")
    parser.add_argument("--write", action="store_true",
                        help="write docs/bench-simus.md and docs/bench-simus.png")
    args = parser.parse_args(argv)
    seeds = [int(v) for v in args.seeds.split(",")]
    out = io.StringIO()

    def say(text=""):
        print(text, flush=True)
        out.write(text + "\n")

    from importlib.metadata import version

    say(f"machine: {os.cpu_count()} CPUs, {cpu_model()}; numpy {np.__version__}, "
        f"pymust {version('pymust')}, python {platform.python_version()}; load average "
        f"{os.getloadavg()[0]:.1f} (SIMUS times come from the run that filled the cache)")
    say(f"L11-5v, focused transmits at 15 mm (F# {SETTINGS.f_number_transmit:g}, one per "
        f"scan line, 0.3 mm apart, 3 image columns per line), receive F# "
        f"{SETTINGS.f_number_receive:g}; zone {args.width:g} x {ZONE_DEPTH_MM:g} mm")
    say()
    if args.snr_only:
        if args.snr_density > 0:
            snr_check(args, say)
        return
    # ---- point targets
    # elevation 1e-3 mm: pymust simulates in 2-D (no lens) when every y is 0
    pts = np.array([[0.0, 1e-3, z] for z in DEPTHS])
    s_env, s_depth, s_lat, _ = cached_simus("points", pts, np.ones(len(DEPTHS)), 2.0,
                                            args.refresh)
    c_img, _ = convolution(pts, np.ones(len(DEPTHS)), 2.0, repeats=1)
    s_w = point_widths(s_env, s_depth, s_lat)
    c_w = point_widths(c_img.envelope, c_img.rf_depth_mm, c_img.rf_lateral_mm)
    one_tx = single_transmit_widths()
    say("Point targets, envelope FWHM (mm); 'receive beam': the lateral profile with one "
        "transmit for every column (SIMUS: one transmit centred on the point; model: "
        "one-element transmit), a diagnostic:")
    say()
    say("| depth mm | lateral SIMUS | lateral conv. | diff | receive beam SIMUS / model | diff "
        "| axial SIMUS | axial conv. | diff |")
    say("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    worst_point = 0.0
    for z, (sl, sa), (cl, ca), (s1, m1) in zip(DEPTHS, s_w, c_w, one_tx, strict=True):
        worst_point = max(worst_point, abs(cl / sl - 1), abs(ca / sa - 1))
        say(f"| {z:g} | {sl:.3f} | {cl:.3f} | {pct(cl, sl)} | {s1:.3f} / {m1:.3f} | "
            f"{pct(m1, s1)} | {sa:.3f} | {ca:.3f} | {pct(ca, sa)} |")
    say()
    # ---- speckle: the same scatterers through both models, for each seed
    s_stats, c_stats, s_bright, c_bright, c_images = [], [], [], [], []
    s_band, c_band = [], []
    s_seconds = c_seconds = 0.0
    for seed in seeds:
        pos, amp, cell = speckle_scatterers(args.width, args.per_cell, seed=seed)
        name = f"speckle_w{args.width:g}_n{pos.shape[0]}" + (f"_seed{seed}" if seed else "")
        s_env, s_depth, s_lat, s_seconds = cached_simus(name, pos, amp, args.width,
                                                        args.refresh)
        c_img, c_seconds = convolution(pos, amp, args.width)
        s_stats.append(band_stats(s_env, s_depth, s_lat, args.width))
        c_stats.append(band_stats(c_img.envelope, c_img.rf_depth_mm, c_img.rf_lateral_mm,
                                  args.width))
        z_b, db = brightness_db(s_env, s_depth, s_lat, args.width)
        s_bright.append(db)
        c_bright.append(brightness_db(c_img.envelope, c_img.rf_depth_mm, c_img.rf_lateral_mm,
                                      args.width)[1])
        s_band.append(brightness_db(s_env, s_depth, s_lat, args.width, 5.0)[1])
        c_band.append(brightness_db(c_img.envelope, c_img.rf_depth_mm, c_img.rf_lateral_mm,
                                    args.width, 5.0)[1])
        c_images.append(c_img)
        if seed == seeds[0]:
            first = (s_env, s_depth, s_lat)
    # the estimators' own spread: more realisations of the convolution model (cheap)
    r_stats, r_bright, r_band = [], [], []
    conv_settings = dataclasses.replace(SETTINGS, model="convolution")
    for seed in range(1000, 1000 + args.realisations):
        pos_r, amp_r, _ = speckle_scatterers(args.width, args.per_cell, seed=seed)
        img = imaging.simulate_bmode(pos_r, amp_r, width_mm=args.width, depth_mm=ZONE_DEPTH_MM,
                                     settings=conv_settings)
        r_stats.append(band_stats(img.envelope, img.rf_depth_mm, img.rf_lateral_mm, args.width))
        r_bright.append(brightness_db(img.envelope, img.rf_depth_mm, img.rf_lateral_mm,
                                      args.width)[1])
        r_band.append(brightness_db(img.envelope, img.rf_depth_mm, img.rf_lateral_mm,
                                    args.width, 5.0)[1])
    # fully developed speckle: the same at DENSE_FACTOR x the scatterer density
    d_stats = []
    for seed in range(2000, 2000 + max(args.realisations // 2, 2)):
        pos_d, amp_d, _ = speckle_scatterers(args.width, DENSE_FACTOR * args.per_cell, seed=seed)
        img = imaging.simulate_bmode(pos_d, amp_d, width_mm=args.width, depth_mm=ZONE_DEPTH_MM,
                                     settings=conv_settings)
        d_stats.append(band_stats(img.envelope, img.rf_depth_mm, img.rf_lateral_mm, args.width))
    d_m, d_sd = mean_sd(d_stats)
    s_m, _ = mean_sd(s_stats)  # (bands, 3): axial, lateral, SNR
    c_m, _ = mean_sd(c_stats)
    r_m, r_sd = mean_sd(r_stats)
    k = len(seeds)
    say(f"Speckle: {pos.shape[0]:,} scatterers per realisation ({args.per_cell:g} per "
        f"resolution cell of {cell:.4f} mm^3 at the focus: the 2026-12-14 model's, frozen), "
        f"elevation +-{HALF_HEIGHT_MM:g} mm; "
        f"seeds {args.seeds} through both models (values: their mean); spread of one "
        f"realisation's estimate: standard deviation over {args.realisations} more "
        f"convolution realisations")
    say()
    say("| band mm | speckle lateral SIMUS / conv. (mm) | diff | speckle axial SIMUS / conv. (mm) "
        "| diff | SNR SIMUS (each seed) | SNR conv. (each seed) | SNR conv., "
        f"{args.realisations} realisations: mean +- sd | lateral size sd | SNR conv. at "
        f"{DENSE_FACTOR:g}x density, {len(d_stats)} realisations |")
    say("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    worst_speckle = 0.0
    for b, (z0, z1) in enumerate(BANDS):
        (sa, sl, _), (ca, cl, _) = s_m[b], c_m[b]
        worst_speckle = max(worst_speckle, abs(cl / sl - 1), abs(ca / sa - 1))
        s_each = "/".join(f"{st[b][2]:.2f}" for st in s_stats)
        c_each = "/".join(f"{st[b][2]:.2f}" for st in c_stats)
        say(f"| {z0:g}-{z1:g} | {sl:.3f} / {cl:.3f} | {pct(cl, sl)} | {sa:.3f} / {ca:.3f} | "
            f"{pct(ca, sa)} | {s_each} | {c_each} | {r_m[b][2]:.3f} +- {r_sd[b][2]:.3f} | "
            f"{r_sd[b][1]:.3f} mm | {d_m[b][2]:.3f} +- {d_sd[b][2]:.3f} |")
    s_db, c_db = np.mean(s_bright, axis=0), np.mean(c_bright, axis=0)
    r_db_sd = np.std(r_bright, axis=0, ddof=1) if args.realisations > 1 else np.zeros_like(s_db)
    diff = c_db - s_db
    say()
    say(f"Mean brightness (intensity, dB, each normalised to its mean over 5-25 mm; mean of "
        f"seeds {args.seeds}); 'sd 1 real.': one realisation's bin-to-bin spread "
        "(convolution):")
    say()
    say("| depth mm | " + " | ".join(f"{z:g}" for z in z_b) + " |")
    say("|---|" + "---:|" * len(z_b))
    say("| SIMUS | " + " | ".join(f"{v:+.1f}" for v in s_db) + " |")
    say("| conv. | " + " | ".join(f"{v:+.1f}" for v in c_db) + " |")
    say("| diff | " + " | ".join(f"{v:+.1f}" for v in diff) + " |")
    say("| sd 1 real. | " + " | ".join(f"{v:.1f}" for v in r_db_sd) + " |")
    say()
    band_diff = np.mean(c_band, axis=0) - np.mean(s_band, axis=0)
    band_sd = (np.std(r_band, axis=0, ddof=1) if args.realisations > 1
               else np.zeros_like(band_diff))
    say("The same in the 5 mm bands of the speckle table (dB):")
    say()
    say("| band mm | " + " | ".join(f"{a:g}-{b:g}" for a, b in BANDS) + " |")
    say("|---|" + "---:|" * len(BANDS))
    say("| SIMUS | " + " | ".join(f"{v:+.2f}" for v in np.mean(s_band, axis=0)) + " |")
    say("| conv. | " + " | ".join(f"{v:+.2f}" for v in np.mean(c_band, axis=0)) + " |")
    say("| diff | " + " | ".join(f"{v:+.2f}" for v in band_diff) + " |")
    say("| sd 1 real. | " + " | ".join(f"{v:.2f}" for v in band_sd) + " |")
    say()
    snr_rows = snr_check(args, say) if args.snr_density > 0 else []
    ratio = s_seconds / c_seconds
    # SNR: the models' means against 1.91; the uncertainty of a k-seed mean is sd / sqrt(k)
    snr_s, snr_c = s_m[:, 2], c_m[:, 2]
    sem = r_sd[:, 2] / math.sqrt(k)
    worst_snr = float(np.max(np.abs(np.concatenate([snr_s, snr_c]) - metrics.RAYLEIGH_SNR)))
    worst_db = float(np.max(np.abs(diff)))
    noise_db = float(np.median(r_db_sd)) / math.sqrt(k)
    say("| criterion | target | measured | verdict |")
    say("|---|---|---|---|")
    say(f"| point FWHM, lateral + axial, 5-25 mm | within 15 % | worst {100 * worst_point:.1f} % "
        f"| {'met' if worst_point <= 0.15 else 'MISSED'} |")
    say(f"| speckle size per 5 mm band (mean of {k} seeds) | within 15 % | worst "
        f"{100 * worst_speckle:.1f} % | {'met' if worst_speckle <= 0.15 else 'MISSED'} |")
    say(f"| speckle SNR (mean of {k} seeds) | 1.91 +- 0.05 both | SIMUS "
        f"{snr_s.min():.2f}-{snr_s.max():.2f}, conv. {snr_c.min():.2f}-{snr_c.max():.2f} "
        f"(+- {sem.max():.2f} each, 1 sd of a {k}-seed mean); worst {worst_snr:.3f} off | "
        f"{'met' if worst_snr <= 0.05 else 'MISSED'} |")
    for label, sm, cm, sem in snr_rows:
        ok = [abs(v - metrics.RAYLEIGH_SNR) <= 0.05 for v in (sm, cm)]
        say(f"| speckle SNR, fully developed ({args.snr_density:g}x density), {label} mm | "
            f"1.91 +- 0.05 both | SIMUS {sm:.3f}, conv. {cm:.3f} (s.e. {sem:.3f} each) | "
            f"{' / '.join('met' if v else 'MISSED' for v in ok)} |")
    say(f"| brightness vs depth, 1 mm bins (mean of {k} seeds) | within 1.5 dB | worst "
        f"{worst_db:.2f} dB (estimation noise of a {k}-seed bin ~{noise_db:.1f} dB) | "
        f"{'met' if worst_db <= 1.5 else 'MISSED'} |")
    worst_band = float(np.max(np.abs(band_diff)))
    say(f"| brightness vs depth, 5 mm bands (mean of {k} seeds) | within 1.5 dB | worst "
        f"{worst_band:.2f} dB (noise ~{float(np.median(band_sd)) / math.sqrt(k):.2f} dB) | "
        f"{'met' if worst_band <= 1.5 else 'MISSED'} |")
    say(f"| speed | - | SIMUS {s_seconds:.0f} s, convolution {1e3 * c_seconds:.1f} ms: "
        f"{ratio:,.0f}x | - |")
    if args.write:
        write_docs(out.getvalue(), first, c_images[0], args)


def write_docs(tables, simus, conv, args):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    s_env, s_depth, s_lat = simus
    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    FigureCanvasAgg(fig)
    for k, (env, depth, lat, title) in enumerate((
            (s_env, s_depth, s_lat, "SIMUS + DAS (pymust)"),
            (conv.envelope, conv.rf_depth_mm, conv.rf_lateral_mm, "convolution (beam)"))):
        ax = fig.add_subplot(1, 2, k + 1)
        db = 20 * np.log10(np.maximum(env / env.max(), 1e-3))
        ax.imshow(db, cmap="gray", vmin=-50, vmax=0, aspect="equal",
                  extent=(lat[0], lat[-1], depth[-1], depth[0]))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("Lateral (mm)")
        if k == 0:
            ax.set_ylabel("Depth (mm)")
    fig.savefig(ROOT / "docs" / "bench-simus.png", dpi=110)
    page = ROOT / "docs" / "bench-simus.md"
    page.write_text(
        "# Convolution model against SIMUS (issue 14)\n\n"
        "Written by `.venv/bin/python benchmarks/bench_simus.py "
        f"--width {args.width:g} --per-cell {args.per_cell:g} --seeds {args.seeds} "
        f"--realisations {args.realisations} --snr-density {args.snr_density:g} "
        f"--snr-width {args.snr_width:g} --snr-seeds {args.snr_seeds}"
        f"{' --snr-cached-only' if args.snr_cached_only else ''} --write` "
        f"({time.strftime('%Y-%m-%d')}). What is measured and how: the script's docstring.\n\n"
        + tables + "\n![SIMUS and the convolution model](bench-simus.png)\n\n" + NOTES)


NOTES = """## Reading the tables

* **The model** (`imaging/beam.py`, since 2026-12-15): the focused beam is the sum
  over the array's elements (transmit sub-aperture and delays, dynamic receive
  aperture, strip directivity, each element's elevation Fresnel factor at its own
  distance, MUST's pulse-echo spectrum); the elevation factor is the Fresnel
  integral of the lensed strip; the kernel's amplitude matches the energy of the
  lateral response and its quadratic phase gives it the response's speckle size.
  The Gaussian-beam model before it missed lateral at 10 mm by -21 % (a uniform
  aperture before its focus has an off-axis maximum at 10 mm: SIMUS's transmit
  field there is 19 % stronger 0.3 mm off the axis than on it), the lateral speckle
  size at 20-25 mm by +25 % (a real Gaussian kernel's speckle is as coarse as its
  envelope; the array's response has sign-changing side lobes and a curved
  wavefront) and the brightness near the face (against SIMUS seed 0 its 5 mm bands
  were +1.65 / -0.95 / -1.04 / +0.34 dB off, 1 mm bins up to 2.9 dB; this model's
  -0.14 / +0.24 / +0.15 / -0.25 dB, 1 mm bins up to 2.0 dB).
* **Line scan**: SIMUS beamforms three image columns per transmit, lines one pitch
  (0.3 mm) apart; the convolution model is shift invariant (a transmit for every
  column). The point images differ by that sampling of the transmit beam.
* **Receive beam** (diagnostic column): with one transmit for every column, the
  profile is the receive beam alone. SIMUS in 2-D (no elevation) and the model's
  element sum agree within 3 % at every depth (0.424 / 0.407 / 0.407 / 0.420 /
  0.422 mm against 0.414 / 0.401 / 0.416 / 0.408 / 0.416 mm at 5-25 mm); SIMUS in
  3-D is up to 10 % wider before the lens focus (10 mm); the model's per-element
  elevation phase gives about half of that (+5 %). Neither replacing the model's
  exact strip by SIMUS's four-Gaussian expansion of it nor making SIMUS update that
  expansion at every frequency (it does every ~20th) changes this (both tried); the
  rest is not explained.
* **Speckle SNR at 10 per cell** (first table): each 5 mm band holds about 160
  speckle cells, so one image's SNR scatters by 0.07-0.10 (the standard deviation
  over the extra convolution realisations): the target's +-0.05 is below one
  standard deviation of a single image, and about one of a two-seed mean. At this
  density (N(0, 1) amplitudes) the speckle is not fully developed where the cell
  is smallest (10-20 mm): the convolution model's mean SNR is 1.80 there; at four
  times the density 1.90-1.95 in every band (its last column).
* **Speckle SNR on fully developed speckle** (the SNR table, 2026-12-15): SIMUS at
  4x the density (40 per cell) in a 0.6 mm zone (three scan lines; scatterers
  8.5-21.5 mm deep, 2.6 mm wide), eight images (2203 s of SIMUS, load 3-9), the
  10-15 and 15-20 mm bands (around the focus) and both pooled. Pooled 10-20 mm:
  SIMUS 1.875, the convolution model on the same scatterers 1.930, s.e. 0.030
  each (SIMUS's own eight images give 0.046), the convolution model's expectation
  for this estimator 1.894 +- 0.005 (256 realisations; 1.818 at 10 per cell).
  Both within 1.913 +- 0.05, but the s.e. is close to the tolerance: the
  measurement places SIMUS at 1.875 +- 0.03-0.05 (1 s.e.), so it shows the
  criterion met at 1 s.e. and cannot resolve it at 2 s.e. SIMUS's per-image
  values scatter more than the convolution model's in 10-15 mm (sd 0.19 against
  0.12), from eight images. The estimator matters at this level: each narrow
  image's band divided by a quadratic trend fitted to that image alone gives
  SNRs 0.03-0.04 higher (SIMUS pooled 1.913 that way), because three fitted
  parameters absorb part of the row-to-row speckle variance of a 9-column image;
  pooling images without their own scale gives them 0.02 lower. The table's
  estimator fits one trend shape to all images and removes one scale per image
  and band; with it the convolution model's expectation is 1.894 +- 0.005 here
  (groups of 8), 0.02 below 1.913; an ad-hoc check at 16x (48 realisations in
  groups of 4: pooled 1.924 +- 0.012, against 1.911 +- 0.011 at 4x) shows no
  density dependence beyond 4x within its noise; the 0.02 is not explained
  (depth structure within a band that the quadratic does not follow is a guess).
* **Brightness**: a 1 mm bin holds about 30 speckle cells, so one image's bin
  scatters by 0.5-1.1 dB and the same-scatterer difference of the two models by
  about 0.9 dB (their speckle patterns correlate only in part, r = 0.46 for seed 0);
  a two-seed mean about 0.6 dB: the 1 mm criterion sits at about 2.5 standard
  deviations of its own noise. The 5 mm bands (noise about 0.3 dB for two seeds)
  measure the profile's shape.
* **Seeds**: SIMUS images of seed 0 (2047 s) and seed 1 (2314 s, 2026-12-15,
  load 8-11) are cached in `benchmarks/.cache/`; the seed-1 run used the new beam
  model for its per-line scatterer selection (6 two-way FWHM), a far side-lobe
  detail.
"""


if __name__ == "__main__":
    main()

"""A one-screen text summary of a scene (``sonofem validate``)."""

from __future__ import annotations

import numpy as np

from phantoms.pose import describe
from phantoms.probes import focal_zones
from phantoms.scene import Scene
from phantoms.volume.summary import dicom_lines, volume_lines


def zone_volume_in_grid_mm3(scene: Scene, samples: int = 40) -> float:
    """Volume of the acquisition zone inside the block, mm^3 (midpoint lattice estimate)."""
    zone = scene.zone
    t = (np.arange(samples) + 0.5) / samples
    lat, ele, dep = np.meshgrid(
        (t - 0.5) * zone.width_mm, (t - 0.5) * zone.height_mm, t * zone.depth_mm, indexing="ij"
    )
    world = zone.probe_to_world(np.stack([lat, ele, dep], -1).reshape(-1, 3))
    inside = np.all((world >= 0) & (world <= np.asarray(scene.grid.dimension_mm)), axis=1)
    return zone.width_mm * zone.height_mm * zone.depth_mm * float(inside.mean())


def expected_scatterers(scene: Scene) -> float:
    """Expected scatterer count in the reference zone: volume x SamplesPerCell / CellDim^3."""
    density = scene.grid.samples_per_cell / scene.grid.cell_dim_mm**3
    return zone_volume_in_grid_mm3(scene) * density


def summary(scene: Scene) -> str:
    """Human-readable summary: grid, cells, expected scatterers, objects, probe pose, load."""
    g, z = scene.grid, scene.zone
    nx, ny, nz = g.cells_per_axis
    lines = [
        f"scene      {scene.source}",
        f"grid       {g.dimension_mm[0]:g} x {g.dimension_mm[1]:g} x {g.dimension_mm[2]:g} mm, "
        f"cells {g.cell_dim_mm:g} mm: {nx} x {ny} x {nz} = {g.n_cells:,}",
        f"scatterers {g.samples_per_cell}/cell, sampler {g.sampler}, seed {g.fixed_seed}, "
        f"rotations {'on' if g.use_rot else 'off'}; "
        f"expected in zone ~{expected_scatterers(scene):,.0f}",
        f"zone       {z.width_mm:g} (lateral) x {z.height_mm:g} (elevation) x {z.depth_mm:g} "
        f"(depth) mm at ({', '.join(f'{v:g}' for v in z.position_mm)}) mm, "
        "rotation " + ", then ".join(
            f"{a:g} deg about ({', '.join(f'{v:g}' for v in ax)})" for a, ax in z.rotations),
    ]
    foot = scene.fem.footprint_mm
    source = ("default: zone Width x 5 mm element height" if scene.fem.footprint_default
              else "FEM.Footprint" if foot is not None else "zone Width x Height")
    lines += describe(z, foot, source)
    if scene.force_n is not None:
        lines.append(f"load       force {scene.force_n:g} N")
    elif scene.indentation_mm is not None:
        lines.append(f"load       indentation {scene.indentation_mm:g} mm")
    else:
        lines.append("load       none (no deformation: no mesh, no solve)")
    f = scene.fem
    lines.append(
        f"fem        preset {f.preset}, element {f.element or '(preset)'}, contact {f.contact}, "
        f"patch {f.patch}, model {f.model}"
    )
    bg = scene.phantom.background
    lines.append(
        f"objects    background: Value {bg.value:g}, E {bg.youngs_modulus_kpa:g} kPa, "
        f"nu {bg.poisson_ratio:g}"
    )
    if scene.phantom.intensity is not None:
        lines += dicom_lines(scene.phantom.intensity)
    for i, o in enumerate(scene.phantom.objects):
        if o.shape == "Volume":
            lines += volume_lines(i, o)
            continue
        lines.append(
            f"  [{i}] {o.shape:<10} {o.name:<12} size {o.size_mm:g} mm at "
            f"({', '.join(f'{v:g}' for v in o.position_mm)}): Value {o.value:g}, "
            f"E {o.youngs_modulus_kpa:g} kPa, nu {o.poisson_ratio:g}"
        )
    im = scene.imaging
    lines.append(
        f"imaging    {im.centre_frequency_mhz:g} MHz, bandwidth {im.bandwidth:.0%}, "
        f"DR {im.dynamic_range_db:g} dB, {im.pixels_lateral} x {im.pixels_axial} px"
    )
    if im.probe is not None:
        foci = focal_zones(im)
        focus = "mid-zone" if foci is None else f"{', '.join(f'{f:g}' for f in foci)} mm"
        tx = (f"focused at {focus} (F# {im.f_number_transmit:g})" if im.transmits == "focused"
              else f"{im.transmits} plane wave(s) within +-{im.plane_wave_angle_deg:g} deg")
        lines.append(
            f"probe      {im.probe}: {im.elements} x {im.pitch_mm:g} mm, height "
            f"{im.element_height_mm:g} mm, lens {im.elevation_focus_mm:g} mm; transmit {tx}; "
            f"receive F# {im.f_number_receive:g}; model {im.model}"
        )
    return "\n".join(lines)

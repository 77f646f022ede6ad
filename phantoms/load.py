"""Read and validate a JSON scene (SCUS settings plus the thesis's extensions).

The one place that turns scene units into checked dataclasses. See README.md for
the format; every error names the file, the field and what is allowed.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from phantoms import celldim
from phantoms.errors import SceneError, SceneWarning
from phantoms.phantom import Background, GeomObject, Phantom
from phantoms.pose import scene_default_footprint
from phantoms.probes import check_tgc, check_zone_fits, read_beam_keys
from phantoms.reader import Section
from phantoms.scene import (
    CONTACTS,
    DEFAULT_MODEL,
    ELEMENTS,
    MODELS,
    OUT_MODES,
    PATCHES,
    PRESETS,
    SAMPLERS,
    SOLVERS,
    FemSettings,
    Grid,
    ImagingSettings,
    OutFile,
    Scene,
)
from phantoms.volume import keys as volume_scene
from phantoms.zone import AcquisitionZone, zone_intersects_boxes

SAMPLER_HINTS = {
    "DT": ' ("DT" is not a SCUS sampler: SCUS silently falls back to "regular"; '
    'for blue noise use "dart")'
}
WEIGHTING_TYPES = ("Sphere", "Cube", "Plane", "Phantom", "Dicom", "Volume")
GEOM_TYPES = ("Sphere", "Cube", "ThickPlane", "Volume")
INSIDE_WEIGHT = 10.0  # SCUS: Sphere/Cube/Plane weigh 10 inside and 1 outside


def load_scene(path, *, lenient: bool = False) -> Scene:
    """Read a scene file.

    Parameters
    ----------
    path : str or Path
        JSON file.
    lenient : bool
        Unknown keys are warnings instead of errors (as the scene's ``"Lenient": true``).

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        Unreadable file, invalid JSON (with line and column) or an invalid field.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SceneError(f"cannot read the scene file: {exc.strerror}", source=str(path)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(
            f"invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}", source=str(path)
        ) from None
    return parse_scene(data, source=str(path), lenient=lenient)


def parse_scene(data: dict, source: str = "<dict>", *, lenient: bool = False) -> Scene:
    """Validate a scene given as a JSON-like dictionary.

    Parameters
    ----------
    data : dict
        The decoded JSON document.
    source : str
        Name used in messages.
    lenient : bool
        Unknown keys are warnings, not errors (also set by the scene's ``"Lenient": true``).

    Returns
    -------
    Scene
    """
    top = Section(data, "", source)
    top.lenient = top.boolean("Lenient", False) or lenient
    fem = _fem(top.section("FEM", required=False, aliases=("Fem",), strict=True))
    grid_sec = top.section("Grid")
    grid = _grid(grid_sec)
    phantom = _weighting(grid_sec.section("WeightingObject", required=False), grid, fem)
    grid_sec.warn_unknown()
    zone = _zone(top.section("AcquisitionZone", strict=True), grid)
    if fem.footprint_mm is None:  # a linear array's face (README "FEM.Footprint")
        foot = scene_default_footprint(zone, grid.dimension_mm)
        if foot is not None:
            fem = replace(fem, footprint_mm=foot, footprint_default=True)
    force = top.number("Force", unit="N", minimum=0.0)
    depth = top.number("Indentation", unit="mm", minimum=0.0)
    if force is not None and depth is not None:
        raise SceneError(
            "give either Force (N) or Indentation (mm), not both: the model is driven by one",
            "Force",
            source,
        )
    if depth is not None and depth >= _block_length_along(grid, zone.depth_direction):
        raise top.error("Indentation", f"{depth} mm is not smaller than the block along the push")
    imaging = _imaging(top.section("Imaging", required=False, strict=True))
    check_zone_fits(imaging, zone.width_mm, source)
    outfile = _outfile(top.section("OutFile", required=False))
    top.warn_unknown()
    return Scene(
        grid=grid,
        zone=zone,
        phantom=phantom,
        force_n=force,
        indentation_mm=depth,
        fem=fem,
        imaging=imaging,
        outfile=outfile,
        source=source,
    )


def _grid(sec: Section) -> Grid:
    dim = _whole_dimension(sec, sec.vector("Dimension", positive=True))
    cell = sec.number("CellDim", required=True, unit="mm", positive=True)
    for axis, d in zip("xyz", dim, strict=True):
        if not celldim.divides(d, cell):
            raise sec.error(
                "CellDim",
                f"{cell:g} mm does not divide Dimension.{axis} = {d:g} mm ({d / cell:.4f} "
                "cells); choose a CellDim that divides every dimension: "
                f"{celldim.describe(celldim.suggestions(dim, cell))} mm",
            )
    spc = sec.number("SamplesPerCell", required=True, integer=True, minimum=1)
    # SCUS reads "Dart", "DART" and "dart" alike (docs/scus-scenes.md): any case here
    sampler = sec.choice("Sampler", SAMPLERS, "dart", hints=SAMPLER_HINTS, ignore_case=True)
    seed = sec.number("FixedSeed", 19011998, integer=True, minimum=-1)
    if seed == -1:  # SCUS: time based; we fix it here so the summary can report it
        seed = int(time.time_ns() % (2**31))
    use_rot = sec.boolean("UseRot", True)
    return Grid(dim, cell, spc, sampler, seed, use_rot)


def _whole_dimension(sec: Section, dim) -> tuple[float, float, float]:
    """``Grid.Dimension`` truncated to whole mm, as SCUS reads it (with a warning)."""
    whole = tuple(float(int(d)) for d in dim)
    for axis, d, w in zip("xyz", dim, whole, strict=True):
        if d != w:
            warnings.warn(
                f"{sec.source}: {sec.field('Dimension')}.{axis} = {d:g} mm is not a whole "
                f"number: truncated to {w:g} mm, as SCUS reads it (it stores whole mm); write "
                f"{w:g} or {w + 1:g}",
                SceneWarning,
                stacklevel=3,
            )
    if min(whole) < 1:
        raise sec.error("Dimension", f"{dim} mm truncates to {whole} mm (SCUS reads whole "
                        "mm): every dimension must be at least 1 mm")
    return whole


def _material(sec: Section, default: Background, fem: FemSettings):
    e = sec.number("E", default.youngs_modulus_kpa, unit="kPa")
    nu = sec.number("nu", default.poisson_ratio, aliases=("Nu",))
    if e <= 0:
        raise sec.error("E", f"Young's modulus must be > 0 kPa, got {e}")
    if not -1.0 < nu <= 0.5:
        raise sec.error("nu", f"Poisson ratio must lie in (-1, 0.5), got {nu}")
    if nu == 0.5 and fem.element != "TH":
        raise sec.error(
            "nu",
            'nu = 0.5 (incompressible) needs FEM.Element "TH" (Taylor-Hood u-p); '
            "P1 and P2 cannot represent it: set it, or use nu <= 0.4999",
        )
    return e, nu


def _weighting(sec: Section | None, grid: Grid, fem: FemSettings) -> Phantom:
    dim = grid.dimension_mm
    if sec is None:
        return Phantom((), dim, Background())
    kind = sec.choice(
        "Type",
        WEIGHTING_TYPES,
        required=True,
        hints={"ThickPlane": ' (ThickPlane is a GeomObj inside "Type": "Phantom")'},
    )
    bg_sec = sec.section("Background", required=False, strict=True)
    background = Background()
    if bg_sec is not None:
        value = bg_sec.number("Value", 1.0, minimum=0.0)
        e, nu = _material(bg_sec, background, fem)
        background = Background(value, e, nu)
        bg_sec.warn_unknown()
    intensity = None
    if kind == "Phantom":
        objects = _geom_list(sec, background, fem, dim)
    elif kind == "Dicom":  # SCUS: the weight is the image, the mechanics the Background
        objects, intensity = (), volume_scene.dicom_weighting(sec, dim)
    elif kind == "Volume":
        objects = (volume_scene.volume_object(
            sec, 0, lambda s: _material(s, background, fem), dim),)
    else:
        objects = (_scus_object(sec, kind, background, fem, dim),)
    sec.warn_unknown()
    kept = []
    for i, obj in enumerate(objects):
        if obj.touches_grid(dim):
            kept.append(obj)
        else:
            warnings.warn(
                f"{sec.source}: {sec.path}.GeomObj[{i}] ({obj.shape}) lies outside the block "
                "and is ignored",
                SceneWarning,
                stacklevel=2,
            )
    return Phantom(tuple(kept), dim, background, intensity)


def _scus_object(sec, kind, background, fem, dim) -> GeomObject:
    e, nu = _material(sec, background, fem)
    value = sec.number("Value", INSIDE_WEIGHT, minimum=0.0)
    if kind == "Plane":
        height = sec.number("Height", required=True, unit="mm", positive=True)
        # weight 10 where y < Height: a slab from y = 0 up to y = Height
        return GeomObject("ThickPlane", (dim[0] / 2, height, dim[2] / 2), height, value, e, nu)
    pos = sec.vector("Position")
    size_key = "Radius" if kind == "Sphere" else "Side"
    size = sec.number(size_key, required=True, unit="mm", positive=True)
    return GeomObject(kind, pos, size, value, e, nu, name=kind.lower())


def _geom_list(sec: Section, background, fem, dim) -> tuple[GeomObject, ...]:
    items = sec.raw("GeomObj")
    if not isinstance(items, list):
        raise sec.error("GeomObj", "must be a list of objects [{...}, ...]")
    if not items and not sec.has("Background"):
        raise sec.error("GeomObj", "is empty: list objects [{...}, ...], or give a "
                        "Background {Value, E, nu} for a homogeneous block")
    out = []
    for i, item in enumerate(items):
        obj = sec.child(item, f"{sec.field('GeomObj')}[{i}]", strict=True)
        shape = obj.choice(
            "Type", GEOM_TYPES, required=True, hints={"Plane": ' (the slab is "ThickPlane")'}
        )
        if shape == "Volume":
            out.append(volume_scene.volume_object(
                obj, i, lambda s: _material(s, background, fem), dim))
            obj.warn_unknown()
            continue
        pos = obj.vector("Position")
        size = obj.number("Size", required=True, unit="mm", positive=True)
        value = obj.number("Value", 1.0, minimum=0.0)
        e, nu = _material(obj, background, fem)
        name = obj.string("Name", f"{shape.lower()}{i}")
        obj.warn_unknown()
        out.append(GeomObject(shape, pos, size, value, e, nu, name))
    return tuple(out)


def _zone(sec: Section, grid: Grid) -> AcquisitionZone:
    size = sec.vector("Dimension", ("Width", "Height", "Depth"), positive=True)
    pos = sec.vector("Position")
    rotations = _rotations(sec)
    kind = sec.raw("Type", required=False)  # SCUS's example scenes: "Single"; SCUS ignores it
    if kind is not None and (not isinstance(kind, str) or kind.lower() != "single"):
        raise sec.error("Type", f"{kind!r} is not a zone type: the only one (SCUS's) is "
                        '"Single", one acquisition zone; remove the key or write "Single"')
    sec.warn_unknown()
    (angle, axis), then = rotations[0], tuple(rotations[1:])
    zone = AcquisitionZone(size[0], size[1], size[2], pos, angle, axis, then)
    if not zone_intersects_boxes(zone, np.zeros(3), np.asarray(grid.dimension_mm))[0]:
        raise sec.error(
            None,
            f"the acquisition zone misses the grid [0, {grid.dimension_mm}] mm entirely: "
            "check Position and Rotation",
        )
    return zone


def _rotations(sec: Section) -> list:
    """``Rotation``: one ``{Angle, Axis}`` or a list of them applied in order (world axes)."""
    raw = sec.raw("Rotation", required=False)
    if raw is None:
        return [(-90.0, (0.0, 0.0, 1.0))]
    items, paths = ([raw], [sec.field("Rotation")]) if not isinstance(raw, list) else (
        raw, [f"{sec.field('Rotation')}[{i}]" for i in range(len(raw))])
    if not items:
        raise sec.error("Rotation", "is an empty list: give one {Angle, Axis} or a list of "
                        "them, applied in order about world axes")
    out = []
    for item, path in zip(items, paths, strict=True):
        if not isinstance(item, dict):
            raise sec.error("Rotation", "must be {Angle, Axis} or a list of {Angle, Axis}")
        rot = sec.child(item, path)
        angle = rot.number("Angle", required=True, unit="degrees")
        axis = rot.vector("Axis", unit="")
        if np.linalg.norm(axis) < 1e-12:
            raise rot.error("Axis", "the rotation axis must not be the zero vector; give a "
                            'direction such as {"x": 0, "y": 1, "z": 0}')
        rot.warn_unknown()
        out.append((float(angle), tuple(float(v) for v in axis)))
    return out


def _block_length_along(grid: Grid, direction) -> float:
    return float(np.abs(np.asarray(direction)) @ np.asarray(grid.dimension_mm))


def _fem(sec: Section | None) -> FemSettings:
    if sec is None:
        return FemSettings()
    preset = sec.choice("Preset", PRESETS, "balanced")
    element = sec.choice("Element", ELEMENTS, None, hints={"Taylor-Hood": ' (write "TH")'})
    contact = sec.choice("Contact", CONTACTS, "frictionless")
    solver = sec.choice("Solver", SOLVERS, None)
    resolution = sec.number("Resolution", None, positive=True)
    foot = sec.vector("Footprint", ("Width", "Height"), required=False, positive=True)
    symmetry = sec.boolean("Symmetry", True)
    model = sec.choice("Model", MODELS, DEFAULT_MODEL,
                       hints={"neo-Hookean": ' (write "neo-hookean")'})
    edge = sec.number("EdgeRadius", None, unit="mm", minimum=0.0)
    patch = sec.choice("Patch", PATCHES, "prescribed")
    sec.warn_unknown()
    return FemSettings(preset, element, contact, solver, resolution, foot, symmetry, model, edge,
                       patch=patch)


def _imaging(sec: Section | None) -> ImagingSettings:
    if sec is None:
        return ImagingSettings()
    d = ImagingSettings()
    f0 = sec.number(
        "CentreFrequency",
        d.centre_frequency_mhz,
        unit="MHz",
        positive=True,
        aliases=("CenterFrequency",),
    )
    bw = sec.number("Bandwidth", d.bandwidth, positive=True)
    if bw >= 2:
        raise sec.error("Bandwidth", f"fractional bandwidth must lie in (0, 2), got {bw}")
    c = sec.number("SpeedOfSound", d.speed_of_sound_m_s, unit="m/s", positive=True)
    lat = sec.number("LateralFWHM", None, unit="mm", positive=True)
    elev = sec.number("ElevationFWHM", None, unit="mm", positive=True)
    fnl = sec.number("FNumberLateral", d.f_number_lateral, positive=True)
    fne = sec.number("FNumberElevation", d.f_number_elevation, positive=True)
    dr = sec.number("DynamicRange", d.dynamic_range_db, unit="dB", positive=True)
    px = sec.section("Pixels", required=False)
    nl, na = d.pixels_lateral, d.pixels_axial
    if px is not None:
        nl = px.number("Lateral", nl, integer=True, minimum=1)
        na = px.number("Axial", na, integer=True, minimum=1)
        px.warn_unknown()
    att = sec.number("Attenuation", d.attenuation_db_cm_mhz, unit="dB/(cm MHz)", minimum=0.0)
    tgc = sec.raw("TGC", required=False)
    try:
        tgc = d.tgc if tgc is None else check_tgc(tgc)
    except ValueError as exc:
        raise sec.error("TGC", str(exc)) from None
    settings = read_beam_keys(sec, ImagingSettings(f0, bw, c, lat, elev, fnl, fne, dr, nl, na,
                                                   att, tgc))
    sec.warn_unknown()
    return settings


def _outfile(sec: Section | None) -> OutFile:
    if sec is None:
        return OutFile()
    mode = sec.choice("Mode", OUT_MODES, "SPACE")
    name = sec.string("Name", OutFile().name)
    sec.warn_unknown()
    return OutFile(mode, name)

"""Issue 16: the image zone moves with the probe face under deformation (sonofem.pipeline).

A level face keeps the thesis's rule (the zone moved by ``|u(Position)| (.) d``, which is
the face's travel ``depth d`` there); a tilted (rocked or fanned) face takes the zone along
its own axis to where fem.linear.contact put it: ``Position + (depth + t0) n``.
"""

import warnings

import numpy as np
import pytest
from mpi4py import MPI

import scatterers
from fem.api import face_travel_mm
from fem.linear import contact
from scatterers.cells import zone_contains
from sonofem import pipeline

from .test_probe_poses import BASE, _turn, block_scene

pytestmark = pytest.mark.filterwarnings(
    # dolfinx 0.5.2's FFCx JIT leaves its cache file open while compiling a new form
    "ignore:Exception ignored in.*libffcx:pytest.PytestUnraisableExceptionWarning"
)
COMM = MPI.COMM_SELF
ROCK_15 = [BASE, {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}]
HALF_WIDTH = 3.0  # the 6 x 2 mm face of block_scene below


def scene(rotation, **fem_keys):
    """16 x 8 x 16 mm block, 6 x 2 mm face at the top centre, coarse mesh (Resolution 2)."""
    return block_scene(rotation, dim=(16.0, 8.0, 16.0), footprint=(6.0, 2.0),
                       Resolution=2.0, **fem_keys)


def rocked_face_centre(s, depth_mm, radius_mm):
    """Analytic ``Position + (d + t0) n`` of a face rocked 15 degrees about its elevation axis.

    The lowest point of the face (a lateral end, less the edge radius R) reaches the
    undeformed top face when the centre has moved ``t0 = R - (R + a sin 15) / cos 15``
    along ``n`` (a the half width; R 0 for the prescribed face's plane), and
    ``n = (0, -cos 15, -sin 15)`` (the zone's depth axis, rock about x after -90 about z).
    """
    t = np.radians(15.0)
    t0 = radius_mm - (radius_mm + HALF_WIDTH * np.sin(t)) / np.cos(t)
    n = np.array([0.0, -np.cos(t), -np.sin(t)])
    return np.asarray(s.zone.position_mm, float) + (depth_mm + t0) * n


@pytest.mark.parametrize("patch, radius", [("contact", 1.0), ("prescribed", 0.0)])
def test_rocked_frame_zone_sits_at_the_face(patch, radius):
    fem_keys = {"Patch": patch, **({"EdgeRadius": radius} if radius else {})}
    s = scene(ROCK_15, **fem_keys)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frame = pipeline.simulate(s, depth_mm=1.0, comm=COMM)
    d = frame.deformation
    assert d.contact_model == patch
    # the zone's origin is the face centre (analytic, docstring above) to 1e-9 mm, same axes
    np.testing.assert_allclose(frame.zone.position_mm, rocked_face_centre(s, 1.0, radius),
                               rtol=0, atol=1e-9)
    np.testing.assert_array_equal(frame.zone.rotation, s.zone.rotation)
    # ... which is where the contact model itself put the face (its own t0 and axis)
    model = contact.build(s, 1.0, comm=COMM, patch=patch)
    try:
        np.testing.assert_allclose(frame.zone.position_mm, model.face_centre_mm(1.0),
                                   rtol=0, atol=1e-12)
    finally:
        model.release()
    # every scatterer kept lies in the deformed zone (zone_contains), and there are some
    assert len(frame.scatterers) > 0
    assert zone_contains(frame.zone, frame.scatterers.positions_mm).all()
    # the tissue touching the flat face is at the image's depth 0: touching nodes' deformed
    # positions in the probe frame are at depth <= 0 (on the face plane, or on the rounded
    # edge behind it) and the deepest is on the plane to 1e-6 mm (the contact tolerance;
    # measured -2e-11 contact, 1e-11 prescribed). The thesis's rule put the zone 0.04 mm
    # (prescribed) / 0.09 mm (contact) past the face here.
    touching = d.pressure_samples[:, :3]
    depth = frame.zone.world_to_probe(touching + d.displacement_at(touching))[:, 2]
    assert depth.max() == pytest.approx(0.0, abs=1e-6)
    if patch == "prescribed":  # the whole footprint is held on the plane
        assert np.abs(depth).max() < 1e-6


def test_rocked_sweep_frames_follow_the_face():
    # a sweep (one mesh, one solve per depth): each frame's zone at the face (analytic, as
    # above, prescribed plane R = 0) to 1e-9 mm, depth 0 included (the face resting where it
    # first touches the undeformed surface, t0 = -0.80 mm; the tissue undeformed)
    s = scene(ROCK_15)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = pipeline.sweep(s, [0.0, 0.5, 1.5], comm=COMM)
    assert frames[0].deformation is None and frames[0].force_n == 0.0
    assert frames[0].scene is s
    for f in frames:
        np.testing.assert_allclose(f.zone.position_mm, rocked_face_centre(s, f.depth_mm, 0.0),
                                   rtol=0, atol=1e-9)
        assert zone_contains(f.zone, f.scatterers.positions_mm).all()


def test_level_frame_keeps_the_thesis_rule():
    # regression against the code before the face rule: a level face's zone is moved by the
    # thesis's |u(Position)| (.) d exactly (scatterers.deformed_frame with its default rule,
    # same scatterers), and that is the face's travel d along -y to 1e-12 mm
    s = scene(BASE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frame = pipeline.simulate(s, depth_mm=0.2, comm=COMM)
    d = frame.deformation
    assert face_travel_mm(s, d) is None and pipeline._face_travel_mm(s, d) is None
    before, zone_before = scatterers.deformed_frame(
        s.grid, s.zone, d.displacement_at, d.max_abs_displacement_mm, weight=s.phantom.weight)
    np.testing.assert_array_equal(frame.zone.position_mm, zone_before.position_mm)
    np.testing.assert_array_equal(frame.scatterers.positions_mm, before.positions_mm)
    expected = np.asarray(s.zone.position_mm) + 0.2 * np.array([0.0, -1.0, 0.0])
    np.testing.assert_allclose(frame.zone.position_mm, expected, rtol=0, atol=1e-12)


def test_level_contact_face_moves_the_zone_by_the_depth():
    # a level contact face: t0 = 0, the zone moves d along -y (exactly: 0.3 x (0, -1, 0)).
    # The thesis rule would take |u(Position)|, which this coarse mesh interpolates 7 um
    # off the face (measured u_y -0.3071 mm at 0.3 mm; -0.3007 at Resolution 1)
    s = scene(BASE, Patch="contact", EdgeRadius=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frame = pipeline.simulate(s, depth_mm=0.3, comm=COMM)
    expected = np.asarray(s.zone.position_mm) + 0.3 * np.array([0.0, -1.0, 0.0])
    np.testing.assert_allclose(frame.zone.position_mm, expected, rtol=0, atol=1e-12)
    assert zone_contains(frame.zone, frame.scatterers.positions_mm).all()
    # a turned prescribed face is level: no face travel, the thesis rule (no solve needed)
    turned = block_scene(_turn(30), dim=(16.0, 8.0, 16.0), footprint=(6.0, 2.0))
    assert pipeline._face_travel_mm(turned, object()) is None


def test_probe_offset_is_checked():
    # a bad explicit offset is one clear ValueError naming the argument
    s = scene(BASE)
    with pytest.raises(ValueError, match="probe_offset_mm must be 3 finite numbers"):
        scatterers.deformed_frame(s.grid, s.zone, np.zeros_like, 0.0, probe_offset_mm=(1, 2))
    _, zone = scatterers.deformed_frame(s.grid, s.zone, np.zeros_like, 0.0,
                                        probe_offset_mm=(0.0, -0.5, 0.25))
    np.testing.assert_allclose(np.asarray(zone.position_mm) - s.zone.position_mm,
                               [0.0, -0.5, 0.25], rtol=0, atol=1e-15)

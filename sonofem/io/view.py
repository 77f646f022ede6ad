"""A 3D picture of a scene (``sonofem validate SCENE --view view.png``), off screen with pyvista.

Shows the block (outline), every object (spheres, cubes, slabs) or the surfaces of
every label of a labelled volume, the covered box of SCUS's ``Dicom`` weighting,
the probe footprint on the top face (red) and the acquisition zone (blue box).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from phantoms import Scene
from phantoms.atomic import atomic_path
from phantoms.pose import default_footprint_mm

COLOURS = ("#e6a23c", "#67c23a", "#909399", "#f56c6c", "#9b59b6", "#1abc9c", "#d35400")
MAX_VOXELS_PER_AXIS = 160
"""Label surfaces are extracted from a strided copy at most this many voxels across."""


def _quiet_vtk():
    try:
        from vtkmodules.vtkCommonCore import vtkLogger, vtkObject

        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)
        vtkObject.GlobalWarningDisplayOff()
    except ImportError:  # pragma: no cover - older VTK
        pass


def _hexahedron(pv, corners):
    """A wireframe-able 8-corner box from corners ordered (i, j, k) in {0, 1}^3."""
    c = np.asarray(corners, float).reshape(2, 2, 2, 3)
    return pv.StructuredGrid(c[..., 0], c[..., 1], c[..., 2])


def _object_mesh(pv, obj, dim):
    if obj.shape == "Sphere":
        return pv.Sphere(radius=obj.size_mm, center=obj.position_mm, theta_resolution=40,
                         phi_resolution=40).clip_box(_grid_bounds(dim), invert=False)
    lo, hi = obj.bounds_mm(dim)
    return pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))


def _grid_bounds(dim):
    return (0.0, float(dim[0]), 0.0, float(dim[1]), 0.0, float(dim[2]))


def label_surfaces(pv, obj):
    """(label, name, surface PolyData) of every label of a labelled volume, in grid mm."""
    data = obj.labels.data
    step = max(1, int(np.ceil(max(data.shape) / MAX_VOXELS_PER_AXIS)))
    sub = np.asarray(data[::step, ::step, ::step])
    img = pv.ImageData(dimensions=np.array(sub.shape) + 2)  # one layer of 0 around
    padded = np.zeros(np.array(sub.shape) + 2, sub.dtype)
    padded[1:-1, 1:-1, 1:-1] = sub
    affine = obj.labels.affine.copy()
    affine[:3, :3] = affine[:3, :3] * step
    affine[:3, 3] -= affine[:3, :3] @ np.ones(3)  # the padding layer sits at index -1
    out = []
    names = {m.label: m.name for m in obj.materials}
    for k in sorted(obj.voxel_counts):
        if k == 0:
            continue
        img.point_data["mask"] = (padded == k).astype(np.float32).ravel(order="F")
        surf = img.contour([0.5], scalars="mask")
        if surf.n_points:
            out.append((k, names.get(k, str(k)), surf.transform(affine, inplace=False)))
    return out


def intensity_slice(pv, weighting, zone):
    """The Dicom weighting's 0..255 values on the plane through the probe's elevation centre."""
    data = weighting.data.data
    step = max(1, int(np.ceil(max(data.shape) / MAX_VOXELS_PER_AXIS)))
    sub = np.asarray(data[::step, ::step, ::step], np.float32)
    img = pv.ImageData(dimensions=sub.shape, spacing=tuple(weighting.data.spacing_mm * step))
    img.point_data["weight"] = sub.ravel(order="F")
    normal = zone.elevation_direction
    return img.slice(normal=tuple(normal), origin=tuple(zone.position_mm))


def render_scene(scene: Scene, path, size=(1000, 800)) -> Path:
    """Write a PNG of the scene in 3D (off screen).

    Parameters
    ----------
    scene : phantoms.Scene
    path : str or Path
        PNG file (written under a temporary name, then renamed).
    size : (2,) int
        Image width and height in pixels.

    Returns
    -------
    Path
    """
    import pyvista as pv

    _quiet_vtk()
    dim = np.asarray(scene.grid.dimension_mm, float)
    plot = pv.Plotter(off_screen=True, window_size=list(size))
    plot.set_background("white")
    plot.add_mesh(pv.Box(bounds=_grid_bounds(dim)).outline(), color="black", line_width=2)
    colour = iter(COLOURS * 10)
    ph = scene.phantom
    if ph.intensity is not None:
        lo, hi = ph.intensity.box_mm
        plot.add_mesh(pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])).outline(),
                      color="#7f8c8d", line_width=2, label="Dicom weighting (covered box)")
        plot.add_mesh(intensity_slice(pv, ph.intensity, scene.zone), cmap="gray",
                      show_scalar_bar=False, opacity=0.8)
    for obj in ph.objects:
        if obj.shape == "Volume":
            total = sum(obj.voxel_counts.values())
            for k, name, surf in label_surfaces(pv, obj):
                big = obj.voxel_counts[k] > 0.5 * total
                plot.add_mesh(surf, color=next(colour), opacity=0.1 if big else 0.45,
                              label=f"{obj.name}: {name}")
        else:
            big = obj.volume_in_grid_mm3(dim) > 0.5 * float(np.prod(dim))
            plot.add_mesh(_object_mesh(pv, obj, dim), color=next(colour),
                          opacity=0.1 if big else 0.45, label=obj.name or obj.shape)
    zone = scene.zone
    width, height = scene.fem.footprint_mm or default_footprint_mm(zone)
    foot = zone.probe_to_world(np.array([[s * width / 2, t * height / 2, 0.0]
                                         for s in (-1, 1) for t in (-1, 1)]))
    plot.add_mesh(pv.StructuredGrid(*(foot[:, i].reshape(2, 2, 1) for i in range(3))),
                  color="red", label="probe footprint")
    box = zone.probe_to_world(np.array([[s * zone.width_mm / 2, t * zone.height_mm / 2, d]
                                        for s in (-1, 1) for t in (-1, 1)
                                        for d in (0.0, zone.depth_mm)]))
    plot.add_mesh(_hexahedron(pv, box), style="wireframe", color="blue", line_width=3,
                  label="acquisition zone")
    plot.add_legend(bcolor="white", face="rectangle", size=(0.3, 0.25))
    plot.add_text(Path(scene.source).name, font_size=10, color="black")
    plot.show_axes()
    centre = dim / 2  # y is up: look from above, in front and to the side
    plot.camera_position = [tuple(centre + np.array([1.3, 1.6, 2.2]) * dim.max()),
                            tuple(centre), (0.0, 1.0, 0.0)]
    plot.reset_camera()
    with atomic_path(path, suffix=".png") as tmp:
        plot.screenshot(str(tmp))
    plot.close()
    return Path(path)

"""Real-time deformation: a precomputed probe response, exact within the discrete model.

The stiffness ``K`` is factorised once with only the bottom clamped. With ``B``
the unit vectors of the top-surface degrees of freedom that any allowed footprint
can touch (the normal component for frictionless contact, all three for bonded),
the precomputation keeps ``Z = K^-1 B`` on a region of the value lattice (where
the acquisition zone can reach) and the compliance ``G = B^T K^-1 B``. A contact
patch ``S`` pushed ``d`` mm is then the small dense solve ``G_SS f = d_S``
(Cholesky), the superposition ``u = Z[:, S] f`` and the force ``F = -sum f_y``:
the same displacement and force as a full solve with ``u_S = d_S`` prescribed
(Lagrange multipliers ``f``), to round-off. A depth sequence on one footprint is
one patch solve scaled (linear model).

For frames, the superposition can instead be done at fixed points (the scene's
scatterers of the region): :meth:`ProbeResponse.point_table` interpolates ``Z`` there
once (``H``, :mod:`fem.realtime.points`), and ``u = H[rows, S] f`` is the same
linear map as evaluating ``Z[:, S] f``, to round-off.

The precomputation is cached on disk (:mod:`fem.realtime.cache`), keyed by everything it
depends on; :class:`PatchDeformation` has the interface of :class:`fem.Deformation`
that the pipeline uses (``displacement_at``, ``max_abs_displacement_mm``,
``reaction_force_n``, ``depth_mm``, ``scaled``).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from mpi4py import MPI
from scipy import linalg

from fem import presets
from fem.evaluation.lattice import TensorField
from fem.linear.model import ELEMENT_DEGREE, check_depth
from fem.mesh.probe import Probe
from fem.mesh.turn import TurnMap
from fem.mesh.volume import Volume, mirror_reflect
from fem.realtime import cache, memory
from fem.realtime.patch import PatchDeformation, SlabField, UnitPatch  # noqa: F401
from fem.realtime.plan import MARGIN_PER_MM_DEPTH, ResponsePlan, plan_response, turn_parameters
from fem.realtime.points import BoxField, PointTable, PointValues
from fem.realtime.precompute import TwistedVolume, compute_columns
from phantoms.errors import SceneError
from phantoms.scene import Scene

_TOL_MM = 1e-7


class ProbeResponse:
    """The condensed response of a scene's block to its probe at many positions.

    Build it with :meth:`for_scene`; query with :meth:`deformation` (or
    :meth:`unit_patch` for a depth sequence).

    Attributes
    ----------
    key : str
        sha256 of everything the arrays depend on (the cache key).
    from_cache : bool
        Whether the arrays were read from the disk cache (no factorisation).
    cache_path : pathlib.Path or None
    axes_mm : tuple of 3 ndarray
        The mesh's node coordinates (with the footprint band).
    element, contact : str
    lateral_axis : int
    footprint_mm : (2,) tuple of float
        (width, elevation) of the footprint, mm.
    top_coords_mm : (m, 3) ndarray
        Position of each condensed top dof.
    top_components : (m,) ndarray of int
        Its displacement component (1 = y only, for frictionless contact).
    compliance : (m, m) ndarray
        ``G``, mm/N.
    region_boxes : (3, 2) ndarray of int
        Box ranges of the region where ``Z`` is kept.
    max_depth_mm : float
        Deepest indentation the region was sized for.
    timings : dict of str to float
        Precompute (or cache read) seconds.
    turn_map : fem.mesh.turn.TurnMap or None
        For a probe turned off the world axes: the twist of the aligned path mesh
        (``axes_mm``, ``top_coords_mm``, ``top_box_mm`` and the region are on the
        aligned lattice; queries take world points, :meth:`to_reference`).
    """

    def __init__(self, arrays: dict, attrs: dict, *, key: str, from_cache: bool, cache_path=None):
        self.key, self.from_cache, self.cache_path = key, from_cache, cache_path
        self.axes_mm = tuple(np.asarray(arrays[f"axis_{i}"], float) for i in range(3))
        self.top_coords_mm = np.asarray(arrays["top_coords_mm"], float)
        self.top_components = np.asarray(arrays["top_components"], np.int64)
        self.compliance = np.asarray(arrays["compliance"], float)
        self.region_boxes = np.asarray(arrays["region_boxes"], np.int64)
        self._z = np.asarray(arrays["region_response"], float)
        self.block_mm = np.asarray(arrays["block_mm"], float)
        self.element = str(attrs["element"])
        self.contact = str(attrs["contact"])
        self.lateral_axis = int(attrs["lateral_axis"])
        self.footprint_mm = (float(attrs["width_mm"]), float(attrs["elevation_mm"]))
        self.max_depth_mm = float(attrs["max_depth_mm"])
        self.dofs = int(attrs["dofs"])
        self.scene_sha256 = str(attrs["scene_sha256"])
        self._checked_scene = None
        self.degree = ELEMENT_DEGREE[self.element]
        self.timings = {k: float(attrs[k]) for k in attrs if k.endswith("_s")}
        self._region_axes = [a[b0 : b1 + 1] for a, (b0, b1) in zip(self.axes_mm,
                                                                   self.region_boxes, strict=True)]
        self.top_box_mm = np.asarray(arrays["top_box_mm"], float)
        self.mirror_xz_mm = tuple(float(v) for v in arrays["mirror_xz_mm"])
        self.symmetry_planes = {int(a): float(c) for a, c in
                                np.asarray(arrays["symmetry_planes"]).reshape(-1, 2)}
        reflect = mirror_reflect(self.axes_mm, self.mirror_xz_mm)
        self._region_reflect = [r[b0:b1] for r, (b0, b1) in zip(reflect, self.region_boxes,
                                                                 strict=True)]
        self._locator = None
        turn = arrays.get("turn_map")
        self.turn_map = None if turn is None else TurnMap(
            (float(turn[1]), float(turn[2])), float(turn[0]), float(turn[3]), float(turn[4]))

    # -- construction ---------------------------------------------------------------------

    @classmethod
    def for_scene(cls, scene: Scene, centres_mm, *, max_depth_mm: float, sizes=None,
                  cache_dir=None, use_cache: bool = True) -> ProbeResponse:
        """Precompute (or read from the cache) the response for footprints at ``centres_mm``.

        Parameters
        ----------
        scene : Scene
            Grid, phantom, zone (its size and pose; its position is the default
            footprint) and ``scene.fem`` (element P1/P2, contact, preset sizes).
        centres_mm : sequence of (2,) float
            Footprint centres (x, z) on the top face, world mm. Every later query must
            lie on the resulting mesh's nodes inside the union of these footprints.
        max_depth_mm : float
            Deepest indentation to serve, mm (sizes the region kept).
        sizes : fem.MeshSizes, optional
            Default: the scene's preset (and resolution).
        cache_dir : path, optional
            Default :func:`fem.realtime.cache.cache_dir`.
        use_cache : bool
            False: always recompute (and do not write).

        Raises
        ------
        phantoms.SceneError
            For element TH, a footprint off the top face, a bad depth; a precompute
            predicted not to fit the memory (:func:`fem.realtime.memory.check_precompute`,
            ``FEM.Preset``, before the mesh).
        """
        plan = plan_response(scene, centres_mm, max_depth_mm=max_depth_mm, sizes=sizes)
        key = cache.cache_key(plan.description(scene.phantom))
        path = cache.entry_path(key, cache_dir)
        if use_cache:
            start = time.perf_counter()
            hit = cache.load(path, key)
            if hit is not None:
                arrays, attrs = hit
                attrs = dict(attrs, read_s=time.perf_counter() - start)
                return cls(arrays, attrs, key=key, from_cache=True, cache_path=path)
        memory.check_precompute(memory.plan_estimate(plan), scene.fem.preset)  # before the mesh
        arrays, attrs = _precompute(scene, plan)
        attrs["max_depth_mm"] = float(max_depth_mm)
        attrs["scene_sha256"] = plan.scene_fingerprint(scene)
        if use_cache:
            start = time.perf_counter()
            cache.save(path, key, arrays, attrs)
            attrs["write_s"] = time.perf_counter() - start
        return cls(arrays, attrs, key=key, from_cache=False, cache_path=path if use_cache else None)

    # -- queries --------------------------------------------------------------------------

    def to_reference(self, points_mm) -> np.ndarray:
        """(N, 3) points of the aligned lattice for (N, 3) world points, mm.

        The identity, unless the probe is turned (:attr:`turn_map`: the path mesh is
        the aligned one twisted about the path's centre, :mod:`fem.mesh.turn`).
        """
        p = np.asarray(points_mm, float).reshape(-1, 3)
        return p if self.turn_map is None else self.turn_map.to_reference(p)

    def _lateral_reach(self, umax) -> float:
        """Largest displacement along the lattice's lateral axis the bound ``umax`` allows."""
        if self.turn_map is None:
            return float(umax[self.lateral_axis])
        return float(np.hypot(umax[0], umax[2]))  # world x, z mix along a turned lateral axis

    @property
    def nbytes(self) -> int:
        """Bytes of the condensed arrays (``Z`` and ``G``)."""
        return int(self._z.nbytes + self.compliance.nbytes)

    @property
    def region_values(self) -> int:
        """Lattice values (nodes x 3 components) of the region ``Z`` is kept on."""
        return int(self._z.shape[0] * self._z.shape[2])

    @property
    def region_locator(self) -> TensorField:
        """A zero field on the region's mesh (locates points, gives its lattice shape)."""
        if self._locator is None:
            shape = [self.degree * (len(a) - 1) + 1 for a in self._region_axes]
            self._locator = TensorField(self._region_axes, self.degree, np.zeros((*shape, 3)),
                                        reflect=self._region_reflect)
        return self._locator

    def point_table(self, points_mm) -> PointTable:
        """``H`` at fixed reference points (e.g. the scatterers of the region), for frames.

        Parameters
        ----------
        points_mm : (N, 3) array_like
            World mm; those outside the precomputed region are left out.

        Returns
        -------
        fem.realtime.points.PointTable
            Pass it as ``points`` to :meth:`unit_patch`; about ``24 N m`` bytes.
        """
        return PointTable(self, points_mm)

    def _patch_columns(self, centre_xz_mm):
        x, z = (float(v) for v in centre_xz_mm)
        top = float(self.block_mm[1])
        where = f"footprint at (x, z) = ({x:g}, {z:g}) mm"
        rx, rz = x, z
        if self.turn_map is not None:  # the aligned footprint on the reference mesh
            rx, _, rz = self.turn_map.to_reference([x, top, z])[0]
            where += (f" (turned {self.turn_map.angle_deg:+.3g} degrees; ({rx:.6g}, {rz:.6g}) "
                      "mm on the aligned path mesh)")
        probe = Probe((float(rx), top, float(rz)), *self.footprint_mm, self.lateral_axis)
        lo, hi = probe.bounds_mm()
        for axis, name in ((0, "x"), (2, "z")):
            if lo[axis] < self.top_box_mm[0, axis] - _TOL_MM or \
                    hi[axis] > self.top_box_mm[1, axis] + _TOL_MM:
                raise SceneError(
                    f"{where} spans {name} = [{lo[axis]:g}, "
                    f"{hi[axis]:g}] mm, outside the precomputed surface {name} = "
                    f"[{self.top_box_mm[0, axis]:g}, {self.top_box_mm[1, axis]:g}] mm; include "
                    "this position when building the ProbeResponse", "positions_mm")
            a = self.axes_mm[axis]
            # a mirror plane is a footprint's centre line (the top box is one footprint
            # wide across it): only the edge above it is meshed
            plane = self.symmetry_planes.get(axis)
            for edge in (lo[axis], hi[axis]) if plane is None else (hi[axis],):
                if np.abs(a - edge).min() > _TOL_MM:
                    raise SceneError(
                        f"{where} has an edge at {name} = "
                        f"{edge:g} mm, which is not a mesh node: the patch would not be exact; "
                        "use positions on the step of the precomputed path", "positions_mm")
        c = self.top_coords_mm
        inside = np.flatnonzero(
            (c[:, 0] >= lo[0] - _TOL_MM) & (c[:, 0] <= hi[0] + _TOL_MM)
            & (c[:, 2] >= lo[2] - _TOL_MM) & (c[:, 2] <= hi[2] + _TOL_MM)
        )
        if len(inside) and np.array_equal(inside, np.arange(inside[0], inside[-1] + 1)):
            return probe, slice(int(inside[0]), int(inside[-1]) + 1)
        return probe, inside

    def _slab(self, probe: Probe, margin_mm: float):
        """Box range of the region along the lateral axis covering the zone +- margin."""
        lat = self.lateral_axis
        c = probe.centre_mm[lat]
        half = probe.width_mm / 2.0 + margin_mm  # the zone is as wide as ``probe``
        a = self._region_axes[lat]
        k0 = int(np.clip(np.searchsorted(a, c - half + 1e-9, "right") - 1, 0, len(a) - 2))
        k1 = int(np.clip(np.searchsorted(a, c + half - 1e-9, "left"), k0 + 1, len(a) - 1))
        return k0, k1

    def _superpose(self, forces, cols, k0, k1):
        """(n_lat, ..., 3) lattice values ``Z[:, S] f`` on region boxes ``k0:k1`` laterally."""
        d = self.degree
        if isinstance(cols, slice):
            block = self._z[d * k0 : d * k1 + 1, cols, :]
        else:
            block = self._z[d * k0 : d * k1 + 1][:, cols, :]
        values = np.matmul(forces, block)  # (n_lat, rest)
        lat = self.lateral_axis
        shape = [d * (len(a) - 1) + 1 for a in self._region_axes]
        others = [s for i, s in enumerate(shape) if i != lat]
        return np.moveaxis(values.reshape(values.shape[0], *others, 3), 0, lat)

    def unit_patch(self, centre_xz_mm, zone_width_mm: float | None = None,
                   points: PointTable | None = None) -> UnitPatch:
        """The response to the footprint centred at ``centre_xz_mm`` (x, z) pushed 1 mm.

        Parameters
        ----------
        centre_xz_mm : (2,) float
            Footprint centre on the top face, world mm.
        zone_width_mm : float, optional
            Lateral width of the acquisition zone (default: the footprint's width).
        points : fem.realtime.points.PointTable, optional
            With a table (:meth:`point_table`), the displacement is superposed at its
            points of the zone's lateral slab only (``H[rows, S] f``) and on the boxes
            of any other point queried; without, on the whole slab of the lattice.

        Raises
        ------
        phantoms.SceneError
            When the footprint leaves the precomputed surface or its edges are not
            mesh nodes.
        """
        timings = {}
        start = time.perf_counter()
        probe, cols = self._patch_columns(centre_xz_mm)
        comps = self.top_components[cols]
        prescribed = np.where(comps == 1, -1.0, 0.0)  # unit depth along -y; bonded: no slip
        factor = linalg.cho_factor(self.compliance[cols][:, cols], check_finite=False)
        forces = linalg.cho_solve(factor, prescribed, check_finite=False)
        timings["patch_solve_s"] = time.perf_counter() - start
        start = time.perf_counter()
        if zone_width_mm is not None and zone_width_mm > probe.width_mm:
            probe = Probe(probe.centre_mm, float(zone_width_mm), probe.elevation_mm,
                          probe.lateral_axis)
        # the slab must hold the zone grown by the bound the scatterer update will use
        # (1.1 x nodal max, up to 1.25 x more when exceeded) at the deepest depth
        margin = MARGIN_PER_MM_DEPTH[0] * self.max_depth_mm
        if points is not None:
            return self._unit_at_points(centre_xz_mm, probe, forces, cols, comps, margin, points,
                                        timings, start)
        for _attempt in range(3):
            k0, k1 = self._slab(probe, margin)
            values = self._superpose(forces, cols, k0, k1)
            umax = np.abs(values.reshape(-1, 3)).max(axis=0)
            needed = 1.4 * self._lateral_reach(umax) * self.max_depth_mm
            if needed <= margin:
                break
            margin = needed
        axes, reflect = list(self._region_axes), list(self._region_reflect)
        axes[self.lateral_axis] = axes[self.lateral_axis][k0 : k1 + 1]
        reflect[self.lateral_axis] = reflect[self.lateral_axis][k0:k1]
        slab = SlabField(axes, self.degree, values, self.block_mm, reflect)
        timings["superpose_s"] = time.perf_counter() - start
        return UnitPatch(
            centre_mm=self._world_centre(centre_xz_mm), forces_n=forces, patch=cols,
            field=slab, stiffness_n_per_mm=float(-forces[comps == 1].sum())
            * 2 ** len(self.symmetry_planes),  # the mirrored parts push too
            max_abs_unit_mm=umax, element=self.element, dofs=self.dofs,
            symmetry_planes=dict(self.symmetry_planes), timings=timings,
            point_map=self.turn_map,
        )

    def _world_centre(self, centre_xz_mm) -> tuple:
        x, z = (float(v) for v in centre_xz_mm)
        return (x, float(self.block_mm[1]), z)

    def _unit_at_points(self, centre_xz_mm, probe, forces, cols, comps, margin, table, timings,
                        start):
        """:meth:`unit_patch` from a point table (the same slab rule, on its points)."""
        lat = self.lateral_axis
        c = probe.centre_mm[lat]
        # grow the range until it holds the zone grown by the bound its own points give
        # (as on the lattice), superposing only the points it gains each time
        margin *= 0.5
        p0 = p1 = int(table.rows(c, c)[0])
        values = np.empty((0, 3))
        for _attempt in range(8):
            half = probe.width_mm / 2.0 + margin
            q0, q1 = table.rows(c - half, c + half)
            values = np.concatenate([table.values(forces, cols, q0, p0), values,
                                     table.values(forces, cols, p1, q1)])
            p0, p1 = q0, q1
            umax = np.abs(values).max(axis=0) if len(values) else np.zeros(3)
            needed = 1.4 * self._lateral_reach(umax) * self.max_depth_mm
            if needed <= margin or (p0 == 0 and p1 == len(table)):
                break
            margin = needed
        timings["superpose_s"] = time.perf_counter() - start
        return UnitPatch(
            centre_mm=self._world_centre(centre_xz_mm), forces_n=forces, patch=cols,
            field=BoxField(self, forces, cols), stiffness_n_per_mm=float(
                -forces[comps == 1].sum()) * 2 ** len(self.symmetry_planes),
            max_abs_unit_mm=umax, element=self.element, dofs=self.dofs,
            symmetry_planes=dict(self.symmetry_planes), timings=timings,
            points=PointValues(table, p0, p1, values), point_map=self.turn_map,
        )

    def deformation(self, centre_xz_mm, depth_mm: float, **kwargs) -> PatchDeformation:
        """The footprint at ``centre_xz_mm`` (x, z, mm) pushed ``depth_mm`` (mm) in.

        Raises
        ------
        phantoms.SceneError
            For a depth < 0 or beyond ``max_depth_mm``, or a footprint the response
            does not cover (see :meth:`unit_patch`).
        """
        self.check_depth(depth_mm)
        return PatchDeformation(self.unit_patch(centre_xz_mm, **kwargs), float(depth_mm))

    def check_scene(self, scene: Scene) -> None:
        """Raise :class:`phantoms.SceneError` unless ``scene`` is the one this was built for.

        Compares the materials of every cell of this mesh, the element, contact, block
        and zone shape (not the probe path or imaging settings); remembers the last
        scene checked.
        """
        if self._checked_scene is scene:
            return
        plan = ResponsePlan(presets.resolve(scene.fem), None, None, self.axes_mm,
                            self.top_box_mm, self.region_boxes, self.max_depth_mm,
                            dict(self.symmetry_planes), self.turn_map)
        try:
            same = plan.scene_fingerprint(scene) == self.scene_sha256
        except SceneError:
            same = False
        if not same:
            raise SceneError(
                "this probe response was computed for another scene (materials, element, "
                "contact, block or zone differ): build it for this scene with "
                "sonofem.realtime.probe_response(scene, ...)", "ProbeResponse")
        self._checked_scene = scene

    def check_depth(self, depth_mm: float) -> None:
        """Raise :class:`phantoms.SceneError` unless ``0 <= depth_mm <= max_depth_mm``."""
        check_depth(depth_mm, float(self.block_mm[1]))
        if depth_mm > self.max_depth_mm + 1e-12:
            raise SceneError(
                f"depth {depth_mm:g} mm exceeds the {self.max_depth_mm:g} mm the probe response "
                "was precomputed for; rebuild it with a larger max_depth_mm", "Indentation")


def _precompute(scene: Scene, plan: ResponsePlan):
    """Arrays and attributes of a new response (the dolfinx part)."""
    start = time.perf_counter()
    fps, axes, sizes, resolved = plan.footprints, plan.axes_mm, plan.sizes, plan.resolved
    top_box, boxes = plan.top_box_mm, plan.region_boxes
    top = float(scene.grid.dimension_mm[1])
    union = fps.union_probe(scene.grid)
    if plan.turn is None:
        volume = Volume(scene.grid, scene.phantom, union, sizes, axes_mm=axes,
                        mirror_xz_mm=plan.mirror_xz_mm,
                        symmetry_planes=plan.symmetry_planes or {}, comm=MPI.COMM_SELF)
    else:  # the aligned path mesh twisted about the path's centre (fem.mesh.turn)
        turned = replace(union, turn_deg=float(plan.turn.angle_deg))
        volume = TwistedVolume(scene.grid, scene.phantom, turned, sizes,
                               point_map=plan.turn, axes_mm=axes,
                               mirror_xz_mm=plan.mirror_xz_mm, comm=MPI.COMM_SELF)
    lat, elev = fps.lateral_axis, 2 - fps.lateral_axis
    components = (1,) if resolved.contact == "frictionless" else (0, 1, 2)

    def top_dofs(coords):
        on = np.flatnonzero(
            (np.abs(coords[:, 1] - top) < 1e-9)
            & (coords[:, 0] >= top_box[0, 0] - _TOL_MM) & (coords[:, 0] <= top_box[1, 0] + _TOL_MM)
            & (coords[:, 2] >= top_box[0, 2] - _TOL_MM) & (coords[:, 2] <= top_box[1, 2] + _TOL_MM)
        )
        order = np.lexsort((coords[on, elev], coords[on, lat]))  # lateral-major
        nodes = on[order]
        values = (3 * nodes[:, None] + np.asarray(components)).ravel()
        for axis, plane in plan.symmetry_planes.items():  # held at 0 by the plane already
            held = (values % 3 == axis) & (np.abs(coords[values // 3, axis] - plane) < 1e-9)
            values = values[~held]
        return values

    columns, top_values, top_coords = compute_columns(volume, resolved.element, top_dofs, boxes,
                                                      lat)
    arrays = {
        **{f"axis_{i}": a for i, a in enumerate(axes)},
        "top_coords_mm": top_coords, "top_components": top_values % 3,
        "compliance": columns.compliance, "region_response": columns.region_response,
        "region_boxes": boxes, "top_box_mm": top_box,
        "mirror_xz_mm": np.asarray(plan.mirror_xz_mm),
        "symmetry_planes": np.array(sorted(plan.symmetry_planes.items()), float).reshape(-1, 2),
        "block_mm": np.asarray(scene.grid.dimension_mm, float),
    }
    if plan.turn is not None:
        arrays["turn_map"] = np.asarray(turn_parameters(plan.turn))
    attrs = {
        "element": resolved.element, "contact": resolved.contact, "lateral_axis": lat,
        "width_mm": fps.width_mm, "elevation_mm": fps.elevation_mm, "dofs": columns.dofs,
        "mesh_s": volume.timings["mesh_s"], **columns.timings,
        "precompute_s": time.perf_counter() - start,
    }
    return arrays, attrs


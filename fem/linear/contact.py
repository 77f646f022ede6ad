"""Unilateral frictionless contact of the linear block with the rigid rounded probe face.

``FEM.Patch "contact"`` (issue 16). The probe is a rigid body whose surface is the
set of points at distance ``R`` (``FEM.EdgeRadius``) from the rectangle ``Q`` of the
footprint's size, held ``R`` behind the face plane: a flat face (the footprint) with
edges rounded by ``R`` (:mod:`fem.mesh.probe_face`'s profile), in any pose (turned, rocked,
fanned; the face frame is the zone's lateral, elevation and depth axes). With the
face pushed ``d``, a tissue point at ``x = X + u`` penetrates the probe by

``g(x) = R - dist(x, Q(d))``   (> 0: inside the probe).

The patch is part of the solution: the tissue may separate from the face and may not
enter it (frictionless: the face pushes along its normal only). The linear model's
stiffness ``K`` is fixed; the contact set is found by a primal-dual active set
(:mod:`fem.linear.contact_pdas`: one numeric MUMPS factorisation of ``K`` plus stiff nodal
springs per round, the symbolic analysis kept) on the top nodes, each held on the face's
tangent plane: outside the probe ``g(x + w) ~ g(x) - nu . w`` with ``nu`` the face's
normal at the point closest to ``x``; where the face was pushed past ``x`` the face's
point straight ahead of ``x`` along the face axis and its normal. The probe is convex,
so the tangent planes keep every node outside it (no penetration at the nodes).
``gap="exact"`` (default) takes ``x`` where the nodes are and updates the face's point
and normal until they settle (:data:`GEOMETRY_TOL_MM`; 5-14 factorisations on the thesis
scene): the exact-gap solution, equal to the augmented-Lagrangian Newton this replaced to
3e-7 (docs/bench-poses.md). ``gap="linearised"`` keeps ``x`` at the nodes' reference
positions (3-6 factorisations; 1.3 % / 95 um from the exact gap at 2.5 mm on the thesis
scene). Nodal contact forces and pressures: the nodal rule (:func:`nodal_rule`) gives
each top node its area, so the pressure's integral is the sum of the nodal forces, the
push force.

Depth: the face's travel along its own axis ``n`` (the zone's depth direction) from
first touch: the face centre is at ``Position + (d + t0) n``, where ``t0 <= 0`` is
where the rounded face first touches the undeformed top face (0 for a level face).

``patch="prescribed"`` here is ``FEM.Patch "prescribed"`` for a tilted probe: the
surface inside the footprint (the face rectangle projected along its axis) is held on
the face's plane both ways (bilateral: the patch is fixed, and where the plane is still
above the surface it pulls the tissue up), the depth counted from the plane's first
touch; for a level face it is the linear model's frictionless prescribed footprint
(:class:`fem.linear.model.FEM`) imposed by the same solve (tested to 1e-6).
"""

from __future__ import annotations

import time
from dataclasses import replace

import dolfinx.fem
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI

from fem import compat
from fem.evaluation.deformation import (
    RIM_LAYER_MM,
    ContactDeformation,
    FemSolverError,
    UnitSolution,
)
from fem.evaluation.lattice import sample_centroids_mm
from fem.linear.contact_pdas import MAX_ROUNDS as MAX_ACTIVE_SET_ROUNDS
from fem.linear.contact_pdas import SPRING_FACTOR, ActiveSetSolver, stiffness_matrix
from fem.linear.model import FEM, check_depth, displacement_form, lame_parameters, strain
from fem.mesh.probe_face import penetration_mm, touch_offset_mm
from fem.mesh.volume import Volume
from fem.solvers.anderson import AndersonMixer
from fem.solvers.limits import check_direct_size
from phantoms.errors import SceneError

PENETRATION_TOL_MM = 1e-6
"""No top-surface node may lie deeper than this inside the probe face (issue 16), mm."""

MAX_ROUNDS = MAX_ACTIVE_SET_ROUNDS
"""Active-set rounds per solve before the contact solve gives up."""

GEOMETRY_UPDATES = 20
"""Updates of the face's position across its axis at each node (``gap="exact"``)."""

ANDERSON_DEPTH = 5
"""Past updates of the face's position that Anderson's mixing combines
(:mod:`fem.solvers.anderson`; ``gap="exact"``). The plain update converges linearly, by
only 0.66 per update on the thesis scene rocked 30 degrees at 4.5 mm: 22 updates, beyond
:data:`GEOMETRY_UPDATES` (issue 16)."""

GEOMETRY_TOL_MM = 3e-5
"""``gap="exact"`` stops when no node's face position ``s`` moves more than this, mm.
With Anderson's mixing (:data:`ANDERSON_DEPTH`) the force is then within 1.2e-6 of the
1e-9 mm fixed point at 1.5-4.5 mm on the thesis scene, level (``balanced``; 6 / 10 / 10 /
9 factorisations at 1.5 / 2.5 / 3.5 / 4.5 mm along a sweep; the plain update stopped at
1e-4 mm took 6 / 11 / 12 / 12 and was up to 1.1e-5 high); alone at 1 / 2.5 mm within
8e-6 / 1.2e-6 with 6 / 13 factorisations (plain at 1e-4: 1.2e-5 / 6e-6 in force, 0.12 /
0.16 um in the zone, 6 / 14 factorisations; 11 / 23 to 1e-9 mm). The tangent planes keep
every node out of the face whatever the tolerance."""

GAPS = ("exact", "linearised")
"""The gap where the nodes are (default: the face's point and normal updated until they
settle, one factorisation per update: the exact-gap solution), or at the nodes' reference
positions (one factorisation per round; measured 0.05 / 0.5 / 1.3 % in force and 2 / 30
/ 95 um in the zone from the exact gap at 0.5 / 1.5 / 2.5 mm on the thesis scene:
beyond the mesh's tolerance from about 1 mm, docs/bench-poses.md)."""


def nodal_rule(degree: int) -> dict:
    """Measure metadata: a facet quadrature whose points are the facet's Lagrange nodes.

    The 3 vertices (P1), or the vertices and edge midpoints with equal weights (P2,
    exact for linear integrands): integrals over the top surface become sums over its
    nodes, each weighted by its share of the area (the nodal contact force over that
    weight is the node's pressure).
    """
    if degree == 1:
        points = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    else:
        points = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0],
                           [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]])
    weights = np.full(len(points), 0.5 / len(points))  # the reference triangle's area 1/2
    return {"quadrature_rule": "custom", "quadrature_degree": 1,
            "quadrature_points": points, "quadrature_weights": weights}


class ContactFEM(FEM):
    """The linear block pressed by the rigid rounded face with unilateral contact.

    Parameters
    ----------
    volume : Volume
        Its ``probe`` gives the footprint's size, turn and (``frame``) tilt.
    edge_radius_mm : float
        ``R`` > 0, mm.
    patch : str
        ``contact`` (unilateral) or ``prescribed`` (the face plane imposed on the
        footprint, see the module docstring).
    bottom : str
        ``clamped`` or ``sliding``.
    contact : str
        ``frictionless`` (the face pushes along its normal only) or ``bonded``
        (``FEM.Contact``: a touching node is also held across the face axis, ``u = s n``,
        moving straight along ``n`` onto the face; released when it pulls).
    gap : str
        ``exact`` (default): the face's point and normal updated where the nodes are
        until they settle (:data:`GEOMETRY_TOL_MM`); ``linearised``: the gap at each top
        node linearised at its reference position (module docstring), one factorisation
        per active-set round (cheaper, accurate only at small depths: :data:`GAPS`).
    """

    def __init__(self, volume: Volume, *, edge_radius_mm: float, patch="contact",
                 bottom="clamped", element="P2", gap="exact", contact="frictionless"):
        if contact not in ("frictionless", "bonded"):
            raise SceneError(f"unknown contact {contact!r}; use frictionless or bonded",
                             "FEM.Contact")
        self.bonded = contact == "bonded"
        if gap not in GAPS:
            raise ValueError(f"unknown contact gap {gap!r}; use one of {GAPS}")
        self.gap = gap
        if patch == "contact" and not (np.isfinite(edge_radius_mm) and edge_radius_mm > 0):
            raise SceneError(f'FEM.Patch "contact" needs a rounded face: FEM.EdgeRadius > 0 mm, '
                             f"got {edge_radius_mm}", "FEM.EdgeRadius")
        if patch not in ("contact", "prescribed"):
            raise SceneError(f"unknown patch {patch!r}; use contact or prescribed", "FEM.Patch")
        self.edge_radius_mm = float(edge_radius_mm)
        self.patch = patch
        probe = volume.probe
        frame = probe.frame
        if frame is None:  # level face: lateral and elevation along the (turned) footprint
            lat, elev = probe.directions()
            frame = np.stack([lat, elev, [0.0, -1.0, 0.0]], 1)
        self.frame = np.asarray(frame, float)
        self.half_sizes_mm = (probe.width_mm / 2, probe.elevation_mm / 2)
        # first touch of the rounded face (contact) or of the flat face's plane (prescribed)
        self.touch_mm = touch_offset_mm(self.frame, *self.half_sizes_mm,
                                        self.edge_radius_mm if patch == "contact" else 0.0)
        e_max = float(np.max(volume.youngs_modulus.x.array))
        self._e_max = volume.comm.allreduce(e_max, op=MPI.MAX)
        self.rounds = 0
        super().__init__(volume, element=element, contact=contact, solver="mumps",
                         bottom=bottom)

    # -- set-up ---------------------------------------------------------------------------

    def _build_space(self):
        msh = self.volume.mesh
        degree = {"P1": 1, "P2": 2}.get(self.element)
        if degree is None:
            raise SceneError(f'FEM.Patch "contact" uses P1 or P2, not {self.element}',
                             "FEM.Element")
        self.space = compat.vector_space(msh, degree)
        self.displacement_space = self.space
        V = self.space
        self._u = dolfinx.fem.Function(V, name="displacement_mm")
        u, v, du = self._u, ufl.TestFunction(V), ufl.TrialFunction(V)
        E, nu = self.volume.youngs_modulus, self.volume.poisson_ratio
        mu, lmbda = lame_parameters(E, nu)

        def stress(w):
            return 2.0 * mu * strain(w) + lmbda * ufl.tr(strain(w)) * ufl.Identity(3)

        self._bilinear_ufl = displacement_form(du, v, E, nu)
        scalar = compat.scalar_space(msh, degree)
        top_facets = self._facets(lambda x: np.abs(x[1] - self.volume.bounds_mm[1, 1]) < 1e-9)
        fdim = msh.topology.dim - 1
        order = np.argsort(top_facets)
        tags = dolfinx.mesh.meshtags(msh, fdim, top_facets[order].astype(np.int32),
                                     np.ones(len(top_facets), dtype=np.int32))
        ds = ufl.Measure("ds", domain=msh, subdomain_data=tags, subdomain_id=1,
                         metadata=nodal_rule(degree))
        # each top node's share of the area (mm^2): nodal force / weight = pressure
        weights = compat.petsc.assemble_vector(dolfinx.fem.form(ufl.TestFunction(scalar) * ds))
        weights.ghostUpdate(addv=compat.ADD, mode=compat.REVERSE)
        self._nodal_area = dolfinx.fem.Function(scalar)
        self._nodal_area.x.array[: len(weights.array_r)] = weights.array_r
        self._nodal_area.x.scatter_forward()
        weights.destroy()
        self._v_r = dolfinx.fem.Function(V)
        self._support_form = dolfinx.fem.form(
            ufl.inner(stress(u), strain(self._v_r)) * ufl.dx)
        imap = V.dofmap.index_map
        self.dofs = int(imap.size_global * V.dofmap.index_map_bs)

    def _build_bcs(self):
        self._static_bcs = self._support_bcs()
        self.bcs = list(self._static_bcs)
        V, msh = self.space, self.volume.mesh
        fdim = msh.topology.dim - 1
        top = self._facets(lambda x: np.abs(x[1] - self.volume.bounds_mm[1, 1]) < 1e-9)
        bottom = self._facets(lambda x: np.abs(x[1] - self.volume.bounds_mm[0, 1]) < 1e-9)
        self._top_nodes = self._component_dofs(top, fdim)
        self._bottom_nodes = self._component_dofs(bottom, fdim)
        # top nodes: block index (for u and lambda: the same node numbering) and coordinates
        blocks = self._top_nodes[0] // 3
        coords = V.tabulate_dof_coordinates()
        self._top_blocks = blocks
        self._top_coords = coords[blocks]
        n_owned = V.dofmap.index_map.size_local
        self._top_owned = blocks < n_owned

    def _component_dofs(self, facets, fdim):
        """Per component, the unrolled dofs (in ``space``) on ``facets``."""
        out = []
        for c in range(3):
            sub = self.space.sub(c)
            collapsed, _ = sub.collapse()
            pair = dolfinx.fem.locate_dofs_topological((sub, collapsed), fdim, facets)
            out.append(np.asarray(pair[0]))
        return out

    def _assemble(self):
        self._previous = None  # (depth, lambda, active set) of the last solve: the next start
        fixed = np.zeros((len(self._top_blocks), 3), bool)
        for axis, plane in self.volume.symmetry_planes.items():  # held normal components
            fixed[:, axis] = np.abs(self._top_coords[:, axis] - plane) < 1e-9
        K = stiffness_matrix(self._bilinear_ufl, self._static_bcs)
        self.spring = SPRING_FACTOR * self._e_max * float(self.volume.sizes.h_min_mm)
        self.active_set = ActiveSetSolver(K, self.space, self._top_blocks, fixed,
                                          self.frame[:, 2], self.spring, self.prefix,
                                          bonded=self.bonded)

    # -- the face -------------------------------------------------------------------------

    def face_centre_mm(self, depth_mm: float) -> np.ndarray:
        """(3,) the flat face's centre pushed ``depth_mm`` from first touch, world mm."""
        n = self.frame[:, 2]
        return np.asarray(self.volume.probe.centre_mm, float) + (depth_mm + self.touch_mm) * n

    def _set_face(self, depth_mm: float) -> None:
        centre = self.face_centre_mm(depth_mm)
        self._face_centre = centre

    # -- solve ----------------------------------------------------------------------------

    def solve(self, depth_mm: float, progress=None) -> ContactDeformation:
        """The deformation with the face pushed ``depth_mm`` (mm, > 0) from first touch.

        Raises
        ------
        fem.FemSolverError
            When the factorisation fails or the contact set does not settle.
        """
        check_depth(depth_mm, self.volume.grid.dimension_mm[1])
        if depth_mm <= 0:
            raise SceneError('FEM.Patch "contact" needs a depth > 0 mm', "Indentation")
        start = time.perf_counter()
        self._set_face(float(depth_mm))
        frame = self._solve_active_set(float(depth_mm), progress)
        self.timings["contact_s"] = time.perf_counter() - start
        return frame

    def face_offsets_mm(self, across_mm=None):
        """The linearised face at the top nodes: ``(s, reach, normals)``.

        For a top node at ``X``, ``p`` is the face's surface point straight ahead of it
        along the face axis ``n`` (at ``X``'s position across the axis, or at
        ``X + across_mm``), ``nu`` the face's unit normal there (into the tissue: ``n``
        on the flat face, tilted on the rounded edge), and ``s = (p - X) . nu``: the
        node touches the face's tangent plane at ``p`` when ``u . nu = s``. For a node
        outside the probe ``p`` is the face's point closest to it (``s = g(X)``).

        Returns
        -------
        s : (T,) ndarray
            mm.
        reach : (T,) ndarray of bool
            Nodes the face can reach (within ``R`` of the flat face across the axis,
            ``contact``; inside the footprint, ``prescribed``).
        normals : (T, 3) ndarray
            ``nu``, unit.
        """
        X = self._top_coords
        lat, elev, n = self.frame.T
        a, b = self.half_sizes_mm
        centre = self._face_centre
        if self.patch == "prescribed":
            rx = X - centre
            inside = (np.abs(rx @ lat) <= a + 1e-7) & (np.abs(rx @ elev) <= b + 1e-7)
            return (centre - X) @ n, inside, np.broadcast_to(n, X.shape)
        radius = self.edge_radius_mm
        r0 = X - (centre - radius * n)
        r = r0 if across_mm is None else r0 + across_mm
        tl, te = r @ lat, r @ elev
        dl = tl - np.clip(tl, -a, a)
        de = te - np.clip(te, -b, b)
        reach = dl**2 + de**2 < radius**2
        if self.bonded:  # held straight along n onto the face (no slip across the axis)
            h = np.sqrt(np.maximum(radius**2 - dl**2 - de**2, 0.0))
            return h - r0 @ n, reach, np.broadcast_to(n, X.shape)
        # outside the probe: its closest point, g(X + u) ~ R - dist(X, Q) - nu . u; inside
        # (the face pushed past the reference surface): the face's point straight ahead
        # along n and its normal, g ~ (p - X) . nu - nu . u (the same on the surface)
        d = np.outer(dl, lat) + np.outer(de, elev) + np.outer(r @ n, n)
        dist = np.linalg.norm(d, axis=1)
        h = np.sqrt(np.maximum(radius**2 - dl**2 - de**2, 0.0))
        outside = (dist >= radius) & (r @ n > 0)
        ahead = (np.outer(dl, lat) + np.outer(de, elev) + np.outer(h, n)) / radius
        normals = np.where(outside[:, None], d / np.maximum(dist, 1e-300)[:, None], ahead)
        s = np.where(outside, radius - dist, (h - r @ n) * (ahead @ n))
        if across_mm is not None:  # the moved point's gap, as a condition on u . nu
            s = s + np.einsum("ij,ij->i", across_mm, normals)
        return s, reach, normals

    def _exact_penetration(self, u_top) -> np.ndarray:
        """(T,) ``g(X + u)`` of the top nodes against the face, mm (> 0: inside)."""
        return penetration_mm(self._top_coords + u_top, self.frame, self._face_centre,
                              self.half_sizes_mm, self.edge_radius_mm)

    def _solve_active_set(self, depth, progress):
        """One depth by the primal-dual active set (:mod:`fem.linear.contact_pdas`)."""
        solver = self.active_set
        s, reach, normals = self.face_offsets_mm()
        solver.set_normals(normals)
        flat = reach & (s > 0)  # the flat face's overlap with the undeformed surface
        if self.patch == "contact":
            a, b = self.half_sizes_mm
            rx = self._top_coords - self._face_centre
            flat &= (np.abs(rx @ self.frame[:, 0]) <= a + 1e-7) & (
                np.abs(rx @ self.frame[:, 1]) <= b + 1e-7)
        lam = np.zeros(len(s))
        active = flat if self.patch == "contact" else reach
        if self._previous is not None:  # the last depth's set and forces, scaled
            last_depth, last_lam, last_active = self._previous
            active = (last_active | flat) & reach
            lam = last_lam * (depth / last_depth)
        f0, s0 = solver.factorisations, solver.solves
        rounds = 0
        mixer = AndersonMixer(self.comm, depth=ANDERSON_DEPTH)
        for _ in range(GEOMETRY_UPDATES + 1):
            un, lam, active, r = solver.solve(
                s, reach, active, lam, tol_mm=PENETRATION_TOL_MM,
                bilateral=self.patch == "prescribed",
                penetration=self._exact_penetration if self.bonded else None)
            rounds += r
            if self.patch == "prescribed" or self.gap == "linearised" or self.bonded:
                break  # (bonded: the touching nodes do not move across the axis)
            # exact gap: the face's point and normal where the node now is across the axis
            u = solver.u.x.array.reshape(-1, 3)[self._top_blocks]
            n = self.frame[:, 2]
            across = u - np.outer(u @ n, n)
            s_new, reach_new, normals = self.face_offsets_mm(across)
            residual = np.where(reach_new | reach, s_new - s, 0.0)[self._top_owned]
            change = self.comm.allreduce(float(np.max(np.abs(residual), initial=0.0)),
                                         op=MPI.MAX)
            if change <= GEOMETRY_TOL_MM:
                break
            # the next planes: Anderson's mixing of the updates so far (the first is plain)
            nxt = mixer.update(across, residual)
            if mixer.mixed:
                s_new, reach_new, normals = self.face_offsets_mm(nxt)
            solver.set_normals(normals)
            s, reach = s_new, reach_new
        else:
            raise FemSolverError(f"contact model: the face's position across its axis did not "
                                 f"settle in {GEOMETRY_UPDATES} updates at {depth:g} mm")
        self._u.x.array[:] = solver.u.x.array
        if self.patch == "contact":  # the measure: the exact face at the nodes
            x = self._top_coords + self._u.x.array.reshape(-1, 3)[self._top_blocks]
            g = penetration_mm(x, self.frame, self._face_centre, self.half_sizes_mm,
                               self.edge_radius_mm)
            worst = self.comm.allreduce(float(np.max(g[self._top_owned], initial=0.0)),
                                        op=MPI.MAX)
        else:
            worst = 0.0
        if progress is not None:
            progress(f"{self.patch} face at {depth:.4g} mm: {rounds} active-set rounds, "
                     f"{solver.solves - s0} solves, max penetration {worst:.2e} mm")
        self.rounds = rounds
        self._previous = (depth, lam.copy(), active.copy())
        owned = self._top_owned
        mirror = self._mirror_factor()
        along = solver.nodal_n @ self.frame[:, 2]  # each node's force along the face axis
        force = self.comm.allreduce(float((lam * along)[owned].sum()), op=MPI.SUM) * mirror
        weight = self._nodal_area.x.array[self._top_blocks]
        touching = active & (lam > 0) if self.patch == "contact" else active
        area = self.comm.allreduce(float(weight[touching & owned].sum()), op=MPI.SUM) * mirror
        pressure = np.where(weight > 0, lam / np.where(weight > 0, weight, 1.0), 0.0)
        return self._deformation(depth, rounds, solver.solves - s0, worst, force, area,
                                 touching & owned, pressure, solver.factorisations - f0)

    def solve_force(self, force_n: float, *, rtol: float = 1e-6, progress=None,
                    max_depth_mm: float | None = None) -> ContactDeformation:
        """The deformation whose push force is ``force_n`` (N): secant steps on the depth.

        Each step is a contact solve warm-started from the last; the first two depths
        come from the prescribed footprint's stiffness (the contact patch is at least the
        footprint, so its force is at least as large: the secant then closes in).

        Raises
        ------
        fem.FemSolverError
            When the force is not reached within 30 steps or below ``max_depth_mm``.
        """
        if not (np.isfinite(force_n) and force_n > 0):
            raise SceneError(f"force must be a finite number > 0 N, got {force_n}", "Force")
        height = self.volume.grid.dimension_mm[1]
        limit = float(max_depth_mm or 0.95 * height)
        linear = FEM(self.volume, element=self.element)
        try:
            stiffness = linear.unit_solution().stiffness_n_per_mm
        finally:
            linear.release()
        d0 = min(force_n / stiffness, limit)
        f0 = self.solve(d0, progress=progress).reaction_force_n
        d1 = min(d0 * (force_n / f0) ** (1.0 if f0 < force_n else 0.7), limit)
        for _ in range(30):
            frame = self.solve(d1, progress=progress)
            f1 = frame.reaction_force_n
            if abs(f1 / force_n - 1.0) <= rtol:
                return frame
            if f1 == f0:
                break
            d2 = d1 + (force_n - f1) * (d1 - d0) / (f1 - f0)
            d0, f0 = d1, f1
            d1 = float(np.clip(d2, 0.25 * d1, limit))
            if d1 >= limit and f1 < force_n and d0 >= limit:
                break
        raise FemSolverError(f"contact model: the force {force_n:g} N was not reached (last "
                             f"{f1:.4g} N at {d1:.4g} mm); use a smaller Force")

    def _support_n(self) -> float:
        """Reaction of the bottom along the face axis ``n``, N (whole block)."""
        self._v_r.x.array[:] = 0.0
        n = self.frame[:, 2]
        for c in range(3):
            self._v_r.x.array[self._bottom_nodes[c]] = n[c]
        local = dolfinx.fem.assemble_scalar(self._support_form)
        return float(-self.comm.allreduce(local, op=MPI.SUM) * self._mirror_factor())

    def _mirror_factor(self) -> int:
        return 2 ** len(self.volume.symmetry_planes)

    def _width_mm(self, touching) -> float:
        """Lateral extent of the touching owned top nodes (mirrored, all ranks), mm."""
        lateral = self.frame[:, 0].copy()
        lateral[1] = 0.0
        lateral /= np.linalg.norm(lateral)
        pts = self._top_coords[touching]
        for axis, plane in self.volume.symmetry_planes.items():  # the mirrored halves
            mirrored = pts.copy()
            mirrored[:, axis] = 2 * plane - mirrored[:, axis]
            pts = np.concatenate([pts, mirrored])
        s = (pts - np.asarray(self.volume.probe.centre_mm)) @ lateral
        parts = self.comm.allgather((s.min(initial=np.inf), s.max(initial=-np.inf)))
        lo, hi = min(p[0] for p in parts), max(p[1] for p in parts)
        return float(hi - lo) if hi >= lo else 0.0

    def _deformation(self, depth, rounds, its, worst, force, area, touching, pressure,
                     factorisations) -> ContactDeformation:
        start = time.perf_counter()
        w = dolfinx.fem.Function(self.space)
        w.x.array[:] = self._u.x.array / depth
        field = self._gather(w)
        support = self._support_n()
        width = self._width_mm(touching)
        samples = np.column_stack([self._top_coords[touching], pressure[touching]])
        samples = np.concatenate(self.comm.allgather(samples))
        saved = self._u.x.array.copy()
        self.timings["gather_s"] = time.perf_counter() - start

        def writer(path, scale, _values=saved):
            out = dolfinx.fem.Function(self.space)
            out.x.array[:] = _values
            self._solution = out
            FEM.write_xdmf(self, path, 1.0)

        probe = getattr(self.volume, "reference_probe", self.volume.probe)
        unit = UnitSolution(
            field=field,
            symmetry_planes=dict(self.volume.symmetry_planes),
            stiffness_n_per_mm=float(force) / depth,
            dofs=self.dofs,
            element=self.element,
            timings={**self.volume.timings, **self.timings},
            writer=writer,
            guard_samples=probe.rim_distance_mm(sample_centroids_mm(field)) > RIM_LAYER_MM,
            point_map=getattr(self.volume, "point_map", None),
        )
        return ContactDeformation(
            unit, float(depth), contact_model=self.patch, contact_width_mm=width,
            contact_area_mm2=float(area), max_penetration_mm=float(max(worst, 0.0))
            if self.patch == "contact" else 0.0, pressure_force_n=float(force),
            support_force_n=support, rounds=int(rounds), solves=int(its),
            factorisations=int(factorisations), gap=self.gap, pressure_samples=samples)

    def release(self) -> None:
        """Free the matrices and the factorisation (the solution and mesh stay for output)."""
        solver = getattr(self, "active_set", None)
        if solver is not None:
            solver.K.destroy()
            solver.destroy()
            self.active_set = None


def build(scene, max_depth_mm: float, *, comm=MPI.COMM_WORLD, patch=None,
          gap="exact", mesh="auto", **overrides):
    """The contact model of a scene, meshed for depths up to ``max_depth_mm``.

    ``gap``: see :class:`ContactFEM`. ``mesh``: ``auto``: for the presets of
    :data:`fem.mesh.contact_band.ROUNDED_FACE_PRESETS` (``fast``, ``balanced``) the linear axes of
    the preset named there, without a band (the rounded face has no rim singularity:
    measured against the banded meshes in docs/bench-poses.md), otherwise as ``band``:
    the preset's linear axes with a band of small elements beyond the footprint as far
    as the rounded face reaches at ``max_depth_mm`` (:mod:`fem.mesh.contact_band`). Twisted for
    a turned footprint (:mod:`fem.mesh.turn`).
    """
    m = contact_mesh(scene, max_depth_mm, mesh=mesh, **overrides)
    volume = Volume(scene.grid, scene.phantom, m["probe"], m["sizes"], symmetry=m["symmetry"],
                    axes_mm=m["axes"], comm=comm)
    return ContactFEM(volume, edge_radius_mm=m["radius"], element=m["element"],
                      patch=patch or "contact", gap=gap, contact=m["resolved"].contact)


def contact_mesh(scene, max_depth_mm: float, *, mesh="auto", **overrides) -> dict:
    """What :func:`build` meshes, decided and size-checked without a mesh (no solve).

    Returns
    -------
    dict
        ``resolved``, ``radius`` (mm), ``probe``, ``symmetry``, ``sizes``, ``axes`` (3 node
        arrays, mm), ``element`` and ``dofs``.

    Raises
    ------
    phantoms.SceneError
        ``FEM.Preset``: a mesh beyond :data:`fem.solvers.limits.MAX_DIRECT_DOFS`.
    """
    from fem import presets
    from fem.mesh.contact_band import ROUNDED_FACE_PRESETS, contact_axes
    from fem.mesh.probe import Probe
    from fem.mesh.probe_face import contact_margin_mm, edge_radius_mm
    from fem.mesh.symmetry import detect_symmetry
    from phantoms.pose import MAX_TILT_DEG

    settings = replace(scene.fem, **overrides) if overrides else scene.fem
    r = presets.resolve(settings)
    radius = edge_radius_mm(replace(scene, fem=settings))
    probe = Probe.from_zone(scene.zone, scene.grid, r.footprint_mm, max_tilt_deg=MAX_TILT_DEG)
    symmetry = detect_symmetry(scene, probe) if r.symmetry else (False, False)
    reach = float(max_depth_mm)
    if probe.frame is not None:  # tilted: the far end of the face presses deeper
        reach += float(np.sin(np.radians(30.0)) * max(probe.width_mm, probe.elevation_mm))
    if mesh not in ("auto", "band"):
        raise ValueError(f"unknown contact mesh {mesh!r}; use auto or band")
    sizes, margin = r.sizes, contact_margin_mm(reach, radius)
    if mesh == "auto" and settings.preset in ROUNDED_FACE_PRESETS:
        coarse = replace(settings, preset=ROUNDED_FACE_PRESETS[settings.preset])
        sizes, margin = presets.resolve(coarse).sizes, 0.0
    axes = contact_axes(scene.grid, scene.phantom, probe.reference(), sizes, symmetry, margin)
    element = settings.element or "P2"
    dofs = check_direct_size(  # before the mesh (issue 25: 1.93M dofs, then MUMPS INFOG -13)
        axes, element, f"the contact mesh of FEM.Preset {settings.preset!r}"
        + (f" (a contact band of {sizes.h_min_mm:g} mm elements under the {radius:g} mm "
           "rounded face)" if margin > 0 else ""),
        'use FEM.Preset "balanced" (the contact mesh without a band: 0.10 % in force and 19 '
        'um from the finest banded mesh, docs/bench-poses.md) or a larger FEM.Resolution',
        system="the contact model's stiffness", error=lambda m: SceneError(m, "FEM.Preset"))
    return {"resolved": r, "radius": radius, "probe": probe, "symmetry": symmetry,
            "sizes": sizes, "axes": axes, "element": element, "dofs": dofs}

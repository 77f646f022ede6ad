"""A precomputed large-deformation probe response: probe-frame snapshots, interpolated.

The neo-Hookean displacement ``u(x; s, d)`` of a scene whose aligned, level probe
(rounded face) slides ``s`` mm along its lateral axis and presses ``d`` mm is
sampled offline (:mod:`fem.reduced.train`) on a training grid ``s_i x d_j``:
one load path per slide position gives every depth on it as a converged load
step. Each snapshot is stored *in the probe's frame*, ``w_ij(r) = u(c(s_i) + r;
s_i, d_j)`` with ``c(s)`` the footprint centre, on a uniform lattice of offsets
``r`` covering the region the acquisition zone can reach (float32). A frame at
an off-grid pose is the tensor-product Lagrange interpolation of the nearby
snapshots (linear or cubic per parameter), evaluated trilinearly at the
scatterers (:func:`fem.reduced.kernel.blend`): ``u(x; s, d) ~ sum_k a_k(s, d)
w_k(x - c(s))``. Writing the snapshots in the probe frame keeps the sharp
features under the face in place as the probe slides (in the tissue's frame a
sliding footprint would need a new snapshot every few micrometres); this is the
"snapshot interpolation in the probe frame" of /work/shared/reference
(Goksel and Salcudean, IEEE TMI 2009, interpolate a precomputed linear model the
same way; Amsallem and Farhat, AIAA J 2008, discuss when one interpolated basis
is not enough). A global POD basis with RBF-interpolated coefficients was
measured against it (docs/bench-realtime.md, ``benchmarks/bench_reduced.py``).

``FEM.Model "auto"`` is honoured per frame as the full frame does
(:func:`fem.api.solve`): below the depth where the linear solution's
compression passes :data:`fem.models.AUTO_MAX_COMPRESSION` at that slide, the frame
is the linear one (sharp prescribed patch), from linear unit snapshots at the
same slides, scaled by the depth.

Poses outside the training grid are refused (:meth:`ReducedResponse.check_pose`),
never extrapolated. Each frame's deformation records its kind and the response's
validated error bound (the largest deviation from full solves at validation poses
between the training nodes, measured at training time).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem.evaluation.gradient import GradientFromDisplacement
from phantoms.errors import SceneError

ORDERS = {"linear": 2, "cubic": 4}
"""Interpolation orders along a parameter: name -> nodes of the stencil."""

_TOL_MM = 1e-9


def stencil(nodes, x: float, order: str) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange interpolation stencil of ``x`` on increasing ``nodes``.

    Parameters
    ----------
    nodes : (n,) ndarray of float
    x : float
        Within ``[nodes[0], nodes[-1]]`` (the caller checks).
    order : {"linear", "cubic"}
        2 or 4 nearest nodes (fewer when there are fewer nodes).

    Returns
    -------
    index : (m,) ndarray of int
    weight : (m,) ndarray of float
        Sum 1; exact at the nodes.
    """
    nodes = np.asarray(nodes, float)
    n = len(nodes)
    if n == 1:
        return np.zeros(1, np.int64), np.ones(1)
    m = min(ORDERS[order], n)
    cell = int(np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, n - 2))
    first = int(np.clip(cell - (m - 2) // 2, 0, n - m))
    idx = np.arange(first, first + m)
    t = nodes[idx]
    w = np.ones(m)
    for a in range(m):
        for b in range(m):
            if a != b:
                w[a] *= (x - t[b]) / (t[a] - t[b])
    hit = np.flatnonzero(np.abs(t - x) <= 1e-12)
    if hit.size:  # exactly on a node: that snapshot alone (no round-off mixing)
        w[:] = 0.0
        w[hit[0]] = 1.0
    return idx, w


@dataclass(frozen=True, eq=False)
class ReducedDeformation(GradientFromDisplacement):
    """One frame's deformation from the reduced response (the interface the frames use).

    Attributes
    ----------
    depth_mm : float
    centre_xz_mm : (2,) tuple of float
        Footprint centre, world mm.
    kind : str
        ``"neo-hookean, reduced"`` or ``"linear, reduced"`` (``auto`` below its switch).
    fem_model : str
        ``"neo-hookean"`` or ``"linear"``: the physics the frame stands for.
    reaction_force_n : float
        Interpolated push force, N.
    max_abs_displacement_mm : (3,) ndarray
        Bound on ``|u|`` per axis (the stencil snapshots' maxima, weighted by ``|a_k|``), mm.
    error_bound_mm : float
        Validated bound of the reduction's displacement error (max over the validation
        poses), mm; NaN when the response was built without validation.
    force_error_rel : float
        The same for the force (relative).
    """

    response: object = field(repr=False)
    depth_mm: float
    centre_xz_mm: tuple
    kind: str
    fem_model: str
    reaction_force_n: float
    max_abs_displacement_mm: np.ndarray
    error_bound_mm: float
    force_error_rel: float
    _snaps: np.ndarray = field(repr=False, default=None)
    _weights: np.ndarray = field(repr=False, default=None)
    _values: np.ndarray = field(repr=False, default=None)
    min_jacobian = float("nan")  # a class attribute: J is not reconstructed from snapshots

    def displacement_at(self, points_mm) -> np.ndarray:
        """(N, 3) displacement (mm) at reference points (world mm); NaN off the lattice."""
        p = np.array(points_mm, dtype=float).reshape(-1, 3)
        p[:, 0] -= self.centre_xz_mm[0]
        p[:, 2] -= self.centre_xz_mm[1]
        out = np.empty_like(p)
        if self.depth_mm == 0.0:
            out[:] = 0.0
            return out
        r = self.response
        _kernel().blend(self._values, r.origin_mm, 1.0 / r.step_mm, p, self._snaps,
                        self._weights, out)
        return out

    def landing(self, points_mm, lo_mm, hi_mm) -> tuple[np.ndarray, np.ndarray]:
        """The points that can land in a box, and their displacement (the frame's field).

        A point is left out only when it cannot reach the box: along some axis it lies
        beyond the box by more than the bound of ``u`` towards the box allows in its
        lattice block (:meth:`ReducedResponse.block_bounds`). The field of the others is
        :meth:`displacement_at`'s to round-off (the stencil is summed once per lattice node
        first); points off the lattice are left out
        (:meth:`displacement_at` gives them NaN).

        Parameters
        ----------
        points_mm : (N, 3) float64
            Reference points, world mm.
        lo_mm, hi_mm : (3,) float
            The box (e.g. the deformed zone's bounding box), world mm.

        Returns
        -------
        index : (M,) ndarray of int64
            Rows of ``points_mm`` that can land, increasing.
        u : (M, 3) ndarray of float64
            Their displacement, mm.
        """
        p = np.ascontiguousarray(points_mm, dtype=np.float64).reshape(-1, 3)
        shift = np.array([self.centre_xz_mm[0], 0.0, self.centre_xz_mm[1]])
        lo = np.asarray(lo_mm, float) - shift
        hi = np.asarray(hi_mm, float) - shift
        r = self.response
        upper, lower = r.block_bounds(self._values, self._snaps, self._weights)
        with r._work_lock:  # work arrays kept across frames (no page faults per frame)
            node_value, stamp, frame, index, out = r._work(self._values, len(p))
            n = _kernel().landing(self._values, r.origin_mm, 1.0 / r.step_mm, r.BLOCK, upper,
                                  lower, p, shift, lo, hi, self._snaps, self._weights,
                                  node_value, stamp, frame, index, out)
            return index[:n].copy(), out[:n].copy()

    @property
    def file_attrs(self) -> dict:
        """What ``frame.h5`` records of this deformation (:mod:`sonofem.io.frame`).

        The model, the response kind and its validated error bounds.
        """
        nan = float("nan")
        return {"fem_model": self.fem_model, "J_min": nan, "newton_iterations": 0,
                "load_steps": 0, "contact_model": "prescribed", "contact_width_mm": nan,
                "contact_area_mm2": nan, "max_penetration_mm": nan, "response_kind": self.kind,
                "response_error_bound_mm": float(self.error_bound_mm),
                "response_force_error_rel": float(self.force_error_rel)}

    def scaled(self, factor: float):
        """Only ``factor == 1`` (a reduced neo-Hookean frame does not scale)."""
        if float(factor) == 1.0:
            return self
        raise ValueError("a reduced deformation does not scale: ask the response for the depth")


def _kernel():
    import warnings

    with warnings.catch_warnings():  # numba 0.56's import: importlib.resources noise
        warnings.simplefilter("ignore", DeprecationWarning)
        from fem.reduced import kernel
    return kernel


@dataclass(eq=False)
class ReducedResponse:
    """Probe-frame snapshots of one scene over (slide, depth), and their interpolation.

    Attributes
    ----------
    slides_mm : (S,) ndarray
        Training slide offsets from the scene's zone position along its lateral axis, mm.
    depths_mm : (D,) ndarray
        Training depths, mm, from 0 (the zero field) to the maximum.
    centre_xz_mm : (2,) tuple
        Footprint centre (x, z) at slide 0, world mm.
    lateral_axis : int
        World axis of the slide (0 = x, 2 = z).
    origin_mm, step_mm : (3,) ndarray
        Lattice of probe-frame offsets ``(x - c_x, y, z - c_z)``: first node and spacing, mm.
    nonlinear : (n0, n1, n2, S * D, 3) float32
        ``u`` of the neo-Hookean snapshots, mm (snapshot ``i * D + j``; the snapshot axis
        inside, for :func:`fem.reduced.kernel.blend`).
    linear_unit : (n0, n1, n2, S, 3) float32
        Linear displacement per mm of depth at each slide (``auto``'s shallow frames).
    force_n : (S, D) ndarray
        Neo-Hookean push forces, N.
    stiffness_n_per_mm : (S,) ndarray
        Linear force per mm, N/mm.
    switch_depth_mm : (S,) ndarray
        Depth from which the frame is neo-Hookean at each slide (0: always; inf: never).
    max_abs_mm : (S * D, 3) ndarray
        Per-snapshot max ``|u|`` per axis over the lattice, mm (linear unit: ``max_abs_linear_mm``).
    max_abs_linear_mm : (S, 3) ndarray
    error_bound_mm, force_error_rel : float
        Validated error of the reduction (NaN: not validated).
    order : (str, str)
        Interpolation order along (slide, depth).
    key : str
        Cache key.
    """

    slides_mm: np.ndarray
    depths_mm: np.ndarray
    centre_xz_mm: tuple
    lateral_axis: int
    origin_mm: np.ndarray
    step_mm: np.ndarray
    nonlinear: np.ndarray
    linear_unit: np.ndarray
    force_n: np.ndarray
    stiffness_n_per_mm: np.ndarray
    switch_depth_mm: np.ndarray
    max_abs_mm: np.ndarray
    max_abs_linear_mm: np.ndarray
    error_bound_mm: float = float("nan")
    force_error_rel: float = float("nan")
    order: tuple = ("cubic", "cubic")
    key: str = ""
    timings: dict = field(default_factory=dict)

    is_reduced = True
    """Marks this response for :func:`sonofem.realtime.frame_at`."""

    BLOCK = 4
    """Lattice cells per block (per axis) of :meth:`block_bounds`: 1 mm at the 0.25 mm
    spacing. Thesis homogeneous scene at 4 mm: the frame's field at 6,139 scatterers for
    5,107 kept, against 24,415 with the global bound of ``|u|``; 2 or 1 cells per block
    changed the count by under 15 % (measured with ``|u|`` bounds: 9,907 / 9,090 / 8,464
    for 4 / 2 / 1) at more work per frame (docs/bench-realtime.md)."""

    ARRAYS = ("slides_mm", "depths_mm", "origin_mm", "step_mm", "nonlinear", "linear_unit",
              "force_n", "stiffness_n_per_mm", "switch_depth_mm", "max_abs_mm",
              "max_abs_linear_mm")

    @property
    def nbytes(self) -> int:
        """Bytes of the stored arrays."""
        return int(sum(np.asarray(getattr(self, a)).nbytes for a in self.ARRAYS))

    def offset_of(self, centre_xz_mm) -> float:
        """Slide offset (mm) of a footprint centre; refuses a centre off the slide line."""
        c = np.asarray(centre_xz_mm, float).reshape(2)
        c0 = np.asarray(self.centre_xz_mm, float)
        lat = 0 if self.lateral_axis == 0 else 1
        if abs(c[1 - lat] - c0[1 - lat]) > 1e-6:
            name = "xz"[1 - lat]
            raise SceneError(
                f"the reduced response covers slides along the probe's lateral axis only: the "
                f"footprint's {name} must stay {c0[1 - lat]:g} mm, got {c[1 - lat]:g} mm",
                "--path")
        return float(c[lat] - c0[lat])

    def centre_of(self, offset_mm: float) -> tuple:
        """Footprint centre (x, z), world mm, of a slide offset (mm)."""
        c = list(self.centre_xz_mm)
        c[0 if self.lateral_axis == 0 else 1] += float(offset_mm)
        return (float(c[0]), float(c[1]))

    def check_pose(self, offset_mm: float, depth_mm: float) -> None:
        """Refuse (one line naming the range) a pose outside the training grid."""
        s, d = self.slides_mm, self.depths_mm
        if not (s[0] - _TOL_MM <= offset_mm <= s[-1] + _TOL_MM):
            raise SceneError(
                f"slide {offset_mm:g} mm is outside the {s[0]:g} .. {s[-1]:g} mm the reduced "
                "response was precomputed for (never extrapolated); rebuild it with a wider "
                "slide range", "--path")
        if not (0.0 <= depth_mm <= d[-1] + _TOL_MM) or not np.isfinite(depth_mm):
            raise SceneError(
                f"depth {depth_mm:g} mm is outside the 0 .. {d[-1]:g} mm the reduced response "
                "was precomputed for (never extrapolated); rebuild it with a larger maximum "
                "depth", "Indentation")

    def deformation(self, centre_xz_mm, depth_mm: float) -> ReducedDeformation:
        """The frame's deformation with the footprint at ``centre_xz_mm`` pushed ``depth_mm``.

        Parameters
        ----------
        centre_xz_mm : (2,) float
            Footprint centre (x, z), world mm, on the slide line.
        depth_mm : float
            0 .. the maximum depth, mm.

        Raises
        ------
        phantoms.SceneError
            A pose outside the precomputed range (:meth:`check_pose`).
        """
        s = self.offset_of(centre_xz_mm)
        depth = float(depth_mm)
        self.check_pose(s, depth)
        s = float(np.clip(s, self.slides_mm[0], self.slides_mm[-1]))
        depth = min(depth, float(self.depths_mm[-1]))
        si, sw = stencil(self.slides_mm, s, self.order[0])
        switch = float(np.dot(sw, np.minimum(self.switch_depth_mm[si], 1e30)))
        centre = self.centre_of(s)
        if depth < switch:  # auto keeps the linear model here, as the full frame does
            snaps, weights = si, sw * depth
            umax = np.abs(weights) @ self.max_abs_linear_mm[si] if depth else np.zeros(3)
            return ReducedDeformation(
                self, depth, centre, "linear, reduced", "linear",
                float(np.dot(sw, self.stiffness_n_per_mm[si])) * depth, umax,
                self.error_bound_mm, self.force_error_rel, snaps.astype(np.int64),
                np.ascontiguousarray(weights), self.linear_unit)
        di, dw = stencil(self.depths_mm, depth, self.order[1])
        snaps = (si[:, None] * len(self.depths_mm) + di[None, :]).ravel()
        weights = (sw[:, None] * dw[None, :]).ravel()
        keep = weights != 0.0
        snaps, weights = snaps[keep], weights[keep]
        force = float(np.dot(weights, self.force_n.ravel()[snaps]))
        umax = np.abs(weights) @ self.max_abs_mm[snaps]
        return ReducedDeformation(
            self, depth, centre, "neo-hookean, reduced", "neo-hookean", force, umax,
            self.error_bound_mm, self.force_error_rel, snaps.astype(np.int64),
            np.ascontiguousarray(weights), self.nonlinear)

    def block_bounds(self, values, snaps, weights) -> tuple[np.ndarray, np.ndarray]:
        """(upper, lower): (b0, b1, b2, 3) bounds of ``u`` per axis in each lattice block, mm.

        ``sum_k w_k max_block values_k`` over the positive weights plus ``w_k min_block``
        over the negative ones (and the reverse for ``lower``): the per-snapshot block
        extrema (:func:`fem.reduced.kernel.block_extrema`, computed once per snapshot array
        and kept) weighted by the stencil. A trilinear value in a block lies between its
        nodes' extrema, so these bound the interpolated field there.
        """
        blocks = self.__dict__.setdefault("_block_extrema", {})
        which = ("nonlinear" if values is self.nonlinear else
                 "linear" if values is self.linear_unit else id(values))
        if which not in blocks:
            n = np.array(values.shape[:3])
            nb = np.maximum(-(-(n - 1) // self.BLOCK), 1)
            high = np.empty((*nb, values.shape[3], 3), np.float32)
            low = np.empty_like(high)
            _kernel().block_extrema(values, self.BLOCK, high, low)
            blocks[which] = (np.ascontiguousarray(np.moveaxis(high, 3, 0)),  # (S, b0, b1, b2, 3)
                             np.ascontiguousarray(np.moveaxis(low, 3, 0)))
        high, low = blocks[which]
        upper = np.empty(high.shape[1:])
        lower = np.empty(high.shape[1:])
        _kernel().stencil_bounds(high, low, np.asarray(snaps, np.int64),
                                 np.asarray(weights, np.float64), upper, lower)
        return upper, lower

    @property
    def _work_lock(self):
        import threading

        return self.__dict__.setdefault("_lock", threading.Lock())

    def _work(self, values, points: int):
        """Work arrays of :func:`fem.reduced.kernel.landing`, kept across frames.

        Node values and stamps for the lattice, a new stamp, and index and displacement
        buffers for at least ``points`` points.
        """
        work = self.__dict__.setdefault("_landing_work", {})
        shape = values.shape[:3]
        if work.get("shape") != shape:
            work.update(shape=shape, value=np.empty((*shape, 3)),
                        stamp=np.zeros(shape, np.int64), frame=0)
        if len(work.get("index", ())) < points:
            work.update(index=np.empty(points, np.int64), out=np.empty((points, 3)))
        work["frame"] += 1
        return work["value"], work["stamp"], work["frame"], work["index"], work["out"]

    # -- storage ---------------------------------------------------------------------------

    def to_arrays(self) -> tuple[dict, dict]:
        """(arrays, attrs) for :func:`fem.realtime.cache.save`."""
        arrays = {a: np.asarray(getattr(self, a)) for a in self.ARRAYS}
        attrs = {"centre_xz_mm": np.asarray(self.centre_xz_mm, float),
                 "lateral_axis": int(self.lateral_axis),
                 "error_bound_mm": float(self.error_bound_mm),
                 "force_error_rel": float(self.force_error_rel),
                 "order": ",".join(self.order)}
        return arrays, attrs

    @classmethod
    def from_arrays(cls, arrays: dict, attrs: dict, key: str) -> ReducedResponse:
        """Inverse of :meth:`to_arrays` (raises KeyError/ValueError on a malformed entry)."""
        kwargs = {a: arrays[a] for a in cls.ARRAYS}
        for a in ("nonlinear", "linear_unit"):
            kwargs[a] = np.ascontiguousarray(kwargs[a], dtype=np.float32)
        out = cls(centre_xz_mm=tuple(float(v) for v in attrs["centre_xz_mm"]),
                  lateral_axis=int(attrs["lateral_axis"]),
                  error_bound_mm=float(attrs["error_bound_mm"]),
                  force_error_rel=float(attrs["force_error_rel"]),
                  order=tuple(str(attrs["order"]).split(",")), key=key, **kwargs)
        out.validate_shapes()
        return out

    def validate_shapes(self) -> None:
        """Raise ValueError unless the arrays fit together (a foreign or damaged entry)."""
        S, D = len(self.slides_mm), len(self.depths_mm)
        lattice = self.nonlinear.shape[:3]
        ok = (self.nonlinear.ndim == 5 and self.nonlinear.shape[3:] == (S * D, 3)
              and self.linear_unit.shape == (*lattice, S, 3) and self.force_n.shape == (S, D)
              and self.max_abs_mm.shape == (S * D, 3) and self.switch_depth_mm.shape == (S,)
              and self.stiffness_n_per_mm.shape == (S,) and self.step_mm.shape == (3,)
              and self.origin_mm.shape == (3,) and all(o in ORDERS for o in self.order)
              and np.all(np.diff(self.slides_mm) > 0) and np.all(np.diff(self.depths_mm) > 0))
        if not ok:
            raise ValueError("reduced response arrays do not fit together")

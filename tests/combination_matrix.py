"""The combination matrix of issue 25: every cell a user reaches runs or is refused up front.

One table, :data:`FACTORS`, spans tissue source x model x patch x pose x preset x command;
:func:`scene_dict` writes a cell's scene (a small 10 x 6 x 10 mm block, so that every cell
that runs takes seconds) and :func:`argv` its command line. :func:`expected` is the rule
table of README and ``fem/plan.py`` written out independently: which cells are refused,
with which field, and which model the cells that run must record in ``frame.h5``.
:func:`covering_cells` picks the cells that are run: every pair of factor levels that some
accepted cell has is run at least once (a greedy all-pairs cover, deterministic).

A new option adds its level to :data:`FACTORS` and its rule to :func:`expected`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FACTORS = (
    ("source", ("primitives", "volume", "dicom")),
    ("model", ("linear", "neo-hookean", "auto")),
    ("patch", ("prescribed", "contact")),
    ("pose", ("aligned", "turned", "rocked", "rocked-turned")),
    ("preset", ("fast", "balanced", "accurate")),
    ("command", ("run", "sweep", "sweep-forces", "sweep-path", "elastography", "bench")),
)
NAMES = tuple(name for name, _ in FACTORS)

BASE = [{"Angle": -90, "Axis": {"x": 0, "y": 0, "z": 1}}]
TURN = {"Angle": 30, "Axis": {"x": 0, "y": 1, "z": 0}}  # about the surface normal
ROCK = {"Angle": 15, "Axis": {"x": 1, "y": 0, "z": 0}}  # about elevation: rocks in plane
POSES = {"aligned": BASE, "turned": BASE + [TURN], "rocked": BASE + [ROCK],
         "rocked-turned": BASE + [ROCK, TURN]}
DEPTH_MM = 1.0
"""The push of every cell (a sweep's deepest depth). On this block under the 4 x 1 mm face
the linear compression ``1 - min det(I + grad u)`` is 0.207 at 1 mm (tests/test_auto_model.py,
measured, ``fast`` preset): above the 0.07 at which ``auto`` switches to neo-Hookean."""


@dataclass(frozen=True)
class Cell:
    """One combination: a level of each factor of :data:`FACTORS`."""

    source: str
    model: str
    patch: str
    pose: str
    preset: str
    command: str

    @property
    def id(self) -> str:
        return "-".join(getattr(self, n) for n in NAMES)


def all_cells() -> list[Cell]:
    """Every cell of the table (the full product)."""
    return [Cell(*levels) for levels in itertools.product(*(lv for _, lv in FACTORS))]


def write_inputs(folder: Path) -> dict:
    """The volume files two sources need: a label map (.npy) and a DICOM series.

    Label map: 0.5 mm voxels over the block, label 1 (50 kPa) with a label-2 ball (150 kPa,
    radius 1.5 mm) under the probe. DICOM: three 10 x 10 slices of a gradient.
    """
    from tests.volume_files import sphere_labels, write_dicom_series

    folder.mkdir(parents=True, exist_ok=True)
    labels = sphere_labels((20, 12, 20), (5.0, 3.0, 5.0), 1.5, (0.5, 0.5, 0.5), label=2)
    labels[labels == 0] = 1
    np.save(folder / "labels.npy", labels)
    rows = np.arange(10)[:, None] * 10 + np.arange(10)[None, :]
    files = write_dicom_series(folder / "dicom", [rows, rows[::-1], rows.T], (1.0, 1.0), 2.0)
    return {"labels": folder / "labels.npy", "dicom": [str(f) for f in files]}


def scene_dict(cell: Cell, inputs: dict) -> dict:
    """The scene of ``cell``: a 10 x 6 x 10 mm block, 4 x 1 mm face at its top centre."""
    background = {"Value": 1, "E": 50, "nu": 0.45}
    if cell.source == "primitives":
        weighting = {"Type": "Phantom", "Background": background, "GeomObj": [
            {"Type": "Sphere", "Name": "ball", "Position": {"x": 5, "y": 3, "z": 5},
             "Size": 1.5, "Value": 5, "E": 150, "nu": 0.45}]}
    elif cell.source == "volume":
        weighting = {"Type": "Phantom", "Background": background, "GeomObj": [
            {"Type": "Volume", "Name": "vol", "File": str(inputs["labels"]),
             "Spacing": {"x": 0.5, "y": 0.5, "z": 0.5},
             "Labels": {"1": {"Name": "tissue", "Value": 1, "E": 50, "nu": 0.45},
                        "2": {"Name": "ball", "Value": 5, "E": 150, "nu": 0.45}}}]}
    else:  # SCUS's Dicom weighting: the image is the weight, the Background the mechanics
        weighting = {"Type": "Dicom", "Files": inputs["dicom"], "Background": background}
    return {
        "Grid": {"Dimension": {"x": 10, "y": 6, "z": 10}, "CellDim": 1, "SamplesPerCell": 4,
                 "Sampler": "dart", "FixedSeed": 5, "UseRot": True,
                 "WeightingObject": weighting},
        "AcquisitionZone": {"Dimension": {"Width": 4, "Height": 1, "Depth": 4},
                            "Position": {"x": 5, "y": 6, "z": 5},
                            "Rotation": POSES[cell.pose]},
        "FEM": {"Footprint": {"Width": 4, "Height": 1}, "Preset": cell.preset,
                "Model": cell.model, "Patch": cell.patch},
        "Imaging": {"Pixels": {"Lateral": 40, "Axial": 40}},
        "Indentation": DEPTH_MM,
        "OutFile": {"Mode": "SPACE", "Name": "scatterers.txt"},
    }


def argv(cell: Cell, scene: Path, out: Path) -> list[str]:
    """The command line of ``cell`` (model and preset are the scene's own keys)."""
    scene, out = str(scene), str(out)
    return {
        "run": ["run", scene, "-o", out, "--quiet"],
        "sweep": ["sweep", scene, "-o", out, "--depths", f"{DEPTH_MM / 2:g},{DEPTH_MM:g}",
                  "--quiet"],
        "sweep-forces": ["sweep", scene, "-o", out, "--forces", "0.1,0.2", "--quiet"],
        "sweep-path": ["sweep", scene, "-o", out, "--path=-0.5:0.5:0.5",
                       "--depths", f"{DEPTH_MM:g}", "--quiet"],
        "elastography": ["elastography", scene, "-o", out, "--depths",
                         f"{DEPTH_MM / 2:g},{DEPTH_MM:g}", "--no-track", "--quiet"],
        "bench": ["bench", scene, "-o", out, "--quick"],
    }[cell.command]


@dataclass(frozen=True)
class Outcome:
    """What a cell must do.

    Attributes
    ----------
    refused : tuple of str
        The fields the one-line refusal may name (any of them: a cell may break several
        rules); empty when the cell runs.
    fem_model : str or None
        The model the cell's output records (``frame.h5`` / ``sequence.h5`` ``fem_model``);
        None where the output records none (``bench`` compares the linear model's
        configurations).
    """

    refused: tuple[str, ...] = ()
    fem_model: str | None = None


def expected(cell: Cell) -> Outcome:
    """The rule table (README "Model", "Axes", ``sweep --path``, ``bench``; fem/plan.py).

    - ``neo-hookean`` presses level probes (aligned, or turned about the normal: issue 26)
      with the prescribed patch only (refused: ``FEM.Patch`` for the contact patch,
      ``FEM.Model`` for a tilted probe); its precomputed response for ``--path``
      (fem/reduced/) slides an aligned probe only (``AcquisitionZone.Rotation``);
    - a force sweep is for the prescribed patch and a level probe (``--forces``);
    - ``--path`` slides the prescribed face of a level probe (``FEM.Patch``,
      ``AcquisitionZone.Rotation``); ``bench`` times the linear model's configurations of
      a level probe (``AcquisitionZone.Rotation``);
    - the contact model (``FEM.Patch "contact"`` or a tilted face) of a turned or tilted
      probe at ``accurate`` is refused before its mesh (``FEM.Preset``): on this block its
      mesh has 1,930,149 (contact, turned) to 2,313,441 (prescribed, rocked) P2 dofs
      (measured with fem.solvers.limits.tensor_mesh_dofs), above the 1,000,000 of
      ``fem.solvers.limits.MAX_DIRECT_DOFS``; aligned it has 488,835 and runs;
    - ``sweep --path`` of the linear probe response at ``accurate`` is refused before its mesh
      (``FEM.Preset``): on this block the precompute has 578,421 dofs and 2,737 top dofs
      aligned (1,141,209 and 5,313 turned; fem.realtime.plan.ResponsePlan.estimate), predicted
      26.0 GB and 117 GB (fem/realtime/memory.py; the DICOM source's homogeneous mechanics
      mesh fewer: 425,565 dofs, 19.7 GB, and 84.5 GB turned), all above 0.7 x the 16 GB of
      :data:`MACHINE_BYTES` (it ran a 24 GB machine out of memory before the refusal), wherever
      ``--path`` takes the linear response (below); ``fast`` and ``balanced`` predict at most
      1.4 GB; the reduced neo-Hookean response has its own training budget
      (fem/reduced/train.py);
    - ``auto`` is linear where the neo-Hookean model cannot go (contact or tilted) and
      neo-Hookean at :data:`DEPTH_MM` elsewhere, turned probes included (compression 0.207
      aligned, 0.208 turned, > 0.07); ``--path`` keeps the linear probe response under
      ``linear`` (and ``auto`` where the precomputed neo-Hookean response cannot go: a
      turned probe too) and slides the precomputed neo-Hookean response (fem/reduced) under
      ``neo-hookean`` and ``auto`` (the same compression at the path's depth).
    """
    tilted = cell.pose in ("rocked", "rocked-turned")
    aligned = cell.pose == "aligned"
    contact = cell.patch == "contact"
    refused = []
    if cell.model == "neo-hookean" and cell.command != "bench":
        if contact:
            refused.append("FEM.Patch")
        if tilted:
            refused.append("FEM.Model")
        elif not aligned and cell.command == "sweep-path":  # fem/reduced: aligned only
            refused.append("AcquisitionZone.Rotation")
    if cell.command == "sweep-forces" and (contact or tilted):
        refused.append("--forces")
    if cell.command == "sweep-path" and (contact or tilted):
        refused += ["FEM.Patch", "AcquisitionZone.Rotation"]
    if cell.command == "bench" and tilted:
        refused.append("AcquisitionZone.Rotation")
    if (cell.preset == "accurate" and (contact or tilted) and not aligned
            and cell.command in ("run", "sweep", "elastography")):
        refused.append("FEM.Preset")  # the contact mesh is too large for a direct solve
    if cell.command == "sweep-path" and cell.preset == "accurate" and not refused and (
            cell.model == "linear" or (cell.model == "auto" and not aligned)):
        refused.append("FEM.Preset")  # the linear probe response's precompute (memory)
    if refused:
        return Outcome(tuple(dict.fromkeys(refused)))
    if cell.command == "bench":
        return Outcome(fem_model=None)
    if cell.command == "sweep-path" and (cell.model == "neo-hookean"
                                         or (cell.model == "auto" and aligned)):
        return Outcome(fem_model="neo-hookean")  # the precomputed neo-Hookean response
    if cell.command == "sweep-path" or cell.model == "linear":
        return Outcome(fem_model="linear")
    if cell.model == "neo-hookean":
        return Outcome(fem_model="neo-hookean")
    return Outcome(fem_model="neo-hookean" if not tilted and not contact else "linear")


MACHINE_BYTES = 16e9
"""The available memory the matrix tests give the memory checks (a 16 GB machine, a common CI
runner), so that a cell's outcome follows neither the machine nor its load: every
``accurate`` linear probe response of :func:`expected` is predicted above 0.7 x this and every
``fast`` or ``balanced`` one far below (19.7 GB, the smallest ``accurate`` one, is also above
0.7 x 24 GB, the machine the issue-25 failures were met on, but only by 17 %)."""


def fix_machine_memory(monkeypatch) -> None:
    """Make every available-memory reader return :data:`MACHINE_BYTES` (pytest monkeypatch)."""
    import importlib

    for name in ("fem.realtime.memory", "fem.solvers.memory"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        monkeypatch.setattr(module, "available_bytes", lambda: MACHINE_BYTES)


IGNORES = {"bench": ("model", "preset")}
"""Factors a command does not read: ``bench`` times the linear model's configurations of its
own presets (sonofem/bench_configs.py), whatever the scene's ``FEM.Model`` and ``Preset``."""


def error_prefix(scene: Path, field: str) -> str:
    """How the refusal's line starts: the scene file, then the field (README: a bad scene
    "prints one line naming the file, the field and the fix"); a command-line option
    (``--forces``) is named alone."""
    if field.startswith("--"):
        return f"sonofem: error: {field}: "
    return f"sonofem: error: {scene}: {field}: "


def _pairs(cell: Cell) -> set:
    values = [getattr(cell, n) for n in NAMES]
    skip = {NAMES.index(n) for n in IGNORES.get(cell.command, ())}
    return {(i, values[i], j, values[j]) for i, j in itertools.combinations(range(len(NAMES)), 2)
            if i not in skip and j not in skip}


DEFAULT_CELLS = (Cell("primitives", "auto", "prescribed", "aligned", "balanced", "run"),) + tuple(
    Cell("primitives", "auto", "prescribed", "aligned", "fast", command)
    for command in ("sweep", "sweep-forces", "elastography"))
"""Run whatever the cover picks: the scene defaults (``auto`` switching to neo-Hookean; the
default preset for ``run``, ``fast`` for the others to keep the suite short) under each
command that solves a model, as a new user meets them."""


def runnable(cell: Cell) -> bool:
    """Whether the suite runs an accepted cell for real.

    Not run: the ``accurate`` preset wherever the rounded face's contact band is meshed
    (the contact model, or the neo-Hookean model, which ``auto`` reaches at
    :data:`DEPTH_MM`): 488,835 P2 dofs on this block (fem.solvers.limits.tensor_mesh_dofs),
    measured at 11 GB and several minutes for one contact elastography cell on the 2-core
    machine: too long for ``make test``. Those cells still pass the first test (accepted,
    no refusal, they reach the mesh), and their models run in the other presets.

    ``sweep --path`` at ``accurate`` (linear response) is refused (:func:`expected`); the
    ``elastography`` of the linear model at ``accurate`` runs (the sharp face's rim, where
    the resolved linear gradient reaches 1, has no truth: sonofem.elastography.true_motion).
    """
    if expected(cell).refused:
        return False
    heavy = (expected(cell).fem_model == "neo-hookean" or cell.patch == "contact"
             or cell.pose in ("rocked", "rocked-turned"))
    return not (cell.preset == "accurate" and heavy and cell.command != "bench")


def covering_cells(cost=None) -> list[Cell]:
    """:func:`runnable` cells that together hold every pair of levels some runnable cell holds.

    :data:`DEFAULT_CELLS` first, then greedily the cell adding most uncovered pairs per
    unit ``cost`` (ties by table order): deterministic. ``cost(cell)`` defaults to 1.
    """
    accepted = [c for c in all_cells() if runnable(c)]
    cost = cost or (lambda c: 1.0)
    todo = set().union(*(_pairs(c) for c in accepted))
    chosen = list(DEFAULT_CELLS)
    for cell in chosen:
        todo -= _pairs(cell)
    while todo:
        best = max(accepted, key=lambda c: len(_pairs(c) & todo) / cost(c))
        chosen.append(best)
        todo -= _pairs(best)
    return chosen


def cell_cost(cell: Cell) -> float:
    """Rough relative run time of a cell (for :func:`covering_cells`): the accurate preset,
    the neo-Hookean model, contact and the multi-frame commands cost more."""
    cost = {"fast": 1.0, "balanced": 1.5, "accurate": 4.0}[cell.preset]
    cost *= 2.0 if expected(cell).fem_model == "neo-hookean" else 1.0
    cost *= 1.5 if cell.patch == "contact" or cell.pose != "aligned" else 1.0
    cost *= {"run": 1.0, "sweep": 1.3, "sweep-forces": 1.5, "sweep-path": 2.0,
             "elastography": 1.3, "bench": 4.0}[cell.command]
    return cost


SOLVERS = ("auto", "mumps", "cg-gamg", "cg-hypre")
"""``FEM.Solver`` (issue 28): a factor of the solving runs only, not of :data:`FACTORS` (the
refusal check of every cell would triple; no solver is refused on this block, and the plan's
refusals are tests/test_solvers_scalable.py's). :func:`solver_cells` crosses it with the
model routes; :func:`expected_solver` is what ``frame.h5`` records as ``fem_solver``."""


def solver_cells() -> list[tuple[Cell, str]]:
    """(cell, ``FEM.Solver``) runs: each solver under the linear and the neo-Hookean route of
    a ``run`` at ``fast``, and an iterative one under the contact route (which factorises
    whatever the solver): 9 runs of a few seconds."""
    routes = (Cell("primitives", "linear", "prescribed", "aligned", "fast", "run"),
              Cell("primitives", "neo-hookean", "prescribed", "aligned", "fast", "run"))
    contact = Cell("primitives", "linear", "contact", "aligned", "fast", "run")
    return [(cell, solver) for solver in SOLVERS for cell in routes] + [(contact, "cg-gamg")]


def expected_solver(cell: Cell, solver: str) -> tuple[str, ...]:
    """The ``fem_solver`` values ``frame.h5`` may record for ``cell`` run with ``solver``.

    The contact model's active set factorises its system (``mumps``, whatever the scene's
    ``FEM.Solver``); ``auto`` keeps the direct solvers on this small block (a few thousand
    dofs, a fraction of a GB against :data:`MACHINE_BYTES`); the neo-Hookean tangent is
    factorised by CHOLMOD where PETSc has it (serial), else MUMPS, or solved by GMRES with
    the scene's AMG (``gmres-gamg``, ``gmres-hypre``).
    """
    if cell.patch == "contact" or cell.pose in ("rocked", "rocked-turned"):
        return ("mumps",)
    nonlinear = expected(cell).fem_model == "neo-hookean"
    if solver in ("auto", "mumps"):
        return ("cholmod", "mumps") if nonlinear else ("mumps",)
    return ("gmres-" + solver.split("-", 1)[1],) if nonlinear else (solver,)

"""Issue 25: failure paths exercised on purpose.

Each test provokes one failure (a deep push, a Newton divergence, a factorisation failure,
a read-only or full target, Ctrl-C) and asserts what the user sees: one line on stderr
naming the cause, the exit status (2 for a refused input, 130 for an interrupt) and that
nothing is left under a final output name. Scenes are small (a 10 mm block, the fast
preset) so each solve takes seconds.
"""

from __future__ import annotations

import json

import pytest

from sonofem import cli

from .conftest import EXAMPLES


def small_scene(tmp_path, *, block_mm=10.0, depth_mm=1.0, model="linear", name="scene.json",
                preset="fast", **fem):
    """The thesis homogeneous scene shrunk to a ``block_mm`` cube (fast preset), as a file."""
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    half = block_mm / 2
    data["Grid"]["Dimension"] = {"x": block_mm, "y": block_mm, "z": block_mm}
    tissue = data["Grid"]["WeightingObject"]["GeomObj"][0]
    tissue.update(Position={"x": half, "y": half, "z": half}, Size=block_mm)
    data["Grid"]["WeightingObject"]["GeomObj"] = [tissue]
    data["AcquisitionZone"]["Position"] = {"x": half, "y": block_mm, "z": half}
    data["AcquisitionZone"]["Dimension"] = {"Width": 6, "Height": 1, "Depth": 5}
    data["FEM"] = {"Footprint": {"Width": 6, "Height": 1}, "Preset": preset, "Model": model,
                   **fem}
    data["Indentation"] = depth_mm
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("sonofem: error:")]


# -- depth sanity (finding 3) ---------------------------------------------------------------

@pytest.mark.parametrize("depth_mm", [9.0, 9.75])
def test_validate_refuses_a_push_to_90_percent_of_the_block(tmp_path, capsys, depth_mm):
    """A 10 mm block pushed >= 9 mm (90 %, fixed bottom) is refused before any mesh, saying
    why (issue 25: a 20 mm block pushed 19.5 mm ran 314 s, then a traceback)."""
    scene = small_scene(tmp_path, depth_mm=depth_mm)
    assert cli.main(["validate", str(scene)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and "Traceback" not in err
    assert f"{depth_mm:g} mm is {10 * depth_mm:.1f} % of the 10 mm block height" in err
    assert "squeezed to nothing" in err and "Indentation" in err


def test_run_refuses_the_deep_push_before_the_solve(tmp_path, capsys):
    out = tmp_path / "out"
    scene = small_scene(tmp_path, depth_mm=9.5)
    assert cli.main(["run", str(scene), "-o", str(out), "--quiet"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and "refuses depths >= 90 %" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [scene]


@pytest.mark.parametrize(("depth_mm", "warned"), [(4.0, False), (4.5, True), (8.5, True)])
def test_validate_warns_above_40_percent(tmp_path, capsys, depth_mm, warned):
    """40 % of the 10 mm block is 4 mm: 4 mm passes silently, 4.5 and 8.5 mm warn once."""
    scene = small_scene(tmp_path, depth_mm=depth_mm)
    assert cli.main(["validate", str(scene)]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "of the 10 mm block height" in line]
    assert len(warnings) == int(warned)
    if warned:
        assert warnings[0].startswith(f"sonofem: warning: depth {depth_mm:g} mm is "
                                      f"{10 * depth_mm:.0f} %")


# -- read-only and full targets (findings 6, 7) ---------------------------------------------

def _mount(*argv) -> str | None:
    """Run ``mount argv``; the reason it failed, or None."""
    import subprocess

    try:
        run = subprocess.run(["mount", *argv], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    return None if run.returncode == 0 else (run.stderr.strip() or f"exit {run.returncode}")


def _umount(path) -> None:
    import subprocess

    subprocess.run(["umount", str(path)], capture_output=True, timeout=30, check=False)


@pytest.fixture
def read_only_mount(tmp_path):
    """A read-only bind mount ``tmp_path/ro`` (skipped where mount is not permitted)."""
    source, target = tmp_path / "ro-source", tmp_path / "ro"
    source.mkdir()
    (source / "old.txt").write_text("kept")
    target.mkdir()
    why = _mount("--bind", str(source), str(target))
    if why is not None:
        pytest.skip(f"bind mount not permitted here (needs root or CAP_SYS_ADMIN): {why}")
    try:
        why = _mount("-o", "remount,ro,bind", str(target))
        if why is not None:
            pytest.skip(f"read-only remount not permitted here: {why}")
        yield target
    finally:
        _umount(target)


@pytest.fixture
def full_disk(tmp_path):
    """A 64 kB tmpfs ``tmp_path/full``: a frame's outputs do not fit (skipped without mount)."""
    target = tmp_path / "full"
    target.mkdir()
    why = _mount("-t", "tmpfs", "-o", "size=64k", "tmpfs", str(target))
    if why is not None:
        pytest.skip(f"tmpfs mount not permitted here (needs root or CAP_SYS_ADMIN): {why}")
    try:
        yield target
    finally:
        _umount(target)


def _left_over(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_scatterers_into_a_read_only_folder_is_one_line(read_only_mount, tmp_path, capsys):
    """Finding 6: a traceback (OSError EROFS from the temporary file), exit 1."""
    scene = small_scene(tmp_path)
    code = cli.main(["scatterers", str(scene), "-o", str(read_only_mount / "s.txt")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert f"{read_only_mount} is on a read-only file system" in err
    assert _left_over(read_only_mount) == ["old.txt"]


def test_run_overwrite_onto_a_read_only_mount_point_refused_before_the_solve(
        read_only_mount, tmp_path, capsys):
    """Finding 7: solved, then OSError EBUSY renaming the mount point away, exit 1, and an
    empty ``.ro.old-*`` folder left beside it."""
    scene = small_scene(tmp_path)
    code = cli.main(["run", str(scene), "-o", str(read_only_mount), "--overwrite"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert "is a mount point" in err and "solving" not in err
    assert _left_over(tmp_path) == ["ro", "ro-source", "scene.json"]
    assert _left_over(read_only_mount) == ["old.txt"]


def test_run_into_a_full_disk_is_one_line_and_leaves_nothing(full_disk, tmp_path, capsys):
    """The outputs (PNG, HDF5, XDMF: ~0.3 MB) do not fit in 64 kB: ENOSPC while writing the
    staging folder, reported in one line; no staging folder, no final folder."""
    scene = small_scene(tmp_path)
    out = full_disk / "out"
    code = cli.main(["run", str(scene), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert f"writing {out} failed" in err and "disk or quota is full" in err
    assert _left_over(full_disk) == []


def test_scatterers_into_a_full_disk_is_one_line_and_leaves_nothing(full_disk, tmp_path,
                                                                   capsys):
    """~2,100 scatterers as SPACE text (~60 kB with the header) plus HDF5 metadata: the
    20 mm-wide zone's rows overflow 64 kB (counted: the text written to a normal disk)."""
    scene = small_scene(tmp_path, block_mm=20.0)
    data = json.loads(scene.read_text())
    data["AcquisitionZone"]["Dimension"] = {"Width": 12, "Height": 4, "Depth": 10}
    scene.write_text(json.dumps(data))
    ok = tmp_path / "s.txt"
    assert cli.main(["scatterers", str(scene), "-o", str(ok)]) == 0
    assert ok.stat().st_size > 64 * 1024  # so it cannot fit
    capsys.readouterr()
    code = cli.main(["scatterers", str(scene), "-o", str(full_disk / "s.txt")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert "disk or quota is full" in err
    assert _left_over(full_disk) == []


# -- factorisation failures inside Newton (finding 4) ----------------------------------------

def _cubic_problem(n=4):
    """-lap u + u^3 = 1 on the unit cube, u = 0 on its boundary (P1): a small Newton solve."""
    import dolfinx.fem
    import dolfinx.mesh
    import numpy as np
    import ufl
    from mpi4py import MPI

    from fem import compat

    msh = dolfinx.mesh.create_unit_cube(MPI.COMM_SELF, n, n, n, dolfinx.mesh.CellType.tetrahedron)
    space = compat.scalar_space(msh, 1)
    facets = dolfinx.mesh.locate_entities_boundary(msh, 2, lambda x: np.full(x.shape[1], True))
    bc = dolfinx.fem.dirichletbc(0.0, dolfinx.fem.locate_dofs_topological(space, 2, facets),
                                 space)
    u = dolfinx.fem.Function(space)
    v, du = ufl.TestFunction(space), ufl.TrialFunction(space)
    residual = (ufl.inner(ufl.grad(u), ufl.grad(v)) + u**3 * v - v) * ufl.dx
    return u, residual, ufl.derivative(residual, u, du), bc


def test_newton_mumps_out_of_memory_is_one_message_not_a_step_cut():
    """ICNTL(23) = 1 MB of working memory: MUMPS returns INFOG(1) = -19 (user's guide,
    "Error diagnostics"), which no smaller load step cures; the solve stops with the
    out-of-memory message (was: NewtonFailure "SNES reason -6 after 0 iterations", cut in
    half down to the minimum step)."""
    from fem import FemSolverError
    from fem.solvers.newton import NewtonSolver

    u, residual, tangent, bc = _cubic_problem(8)
    newton = NewtonSolver(residual, tangent, u, factor_solver="mumps",
                          petsc_options={"mat_mumps_icntl_23": 1})
    newton.set_bcs([bc])
    try:
        with pytest.raises(FemSolverError) as info:
            newton.solve()
    finally:
        newton.destroy()
    message = str(info.value)
    assert "MUMPS ran out of memory factorising the 729-dof neo-Hookean tangent" in message
    assert "INFOG(1) = -19" in message and newton.workspace_grown == 0


def test_any_cholmod_failure_hands_over_to_mumps():
    """A CHOLMOD solve that stops before its first Newton step (0 iterations: CHOLMOD error
    -3 "problem too large" on the accurate preset's 1.9M-dof tangent ended so, with SNES
    reason -6) is redone with MUMPS, as an indefinite tangent was. Injected: the first SNES
    solve returns at once (as a set-up failure does); the rest is the real solve. Reference:
    the same problem solved by MUMPS alone, to 1e-10 relative."""
    from fem.solvers.newton import NewtonSolver, compat

    if not compat.has_cholmod():
        pytest.skip("this PETSc build has no CHOLMOD")
    solutions = {}
    for name in ("cholmod", "mumps"):
        u, residual, tangent, bc = _cubic_problem()
        solver = NewtonSolver(residual, tangent, u, factor_solver=name)
        solver.set_bcs([bc])
        if name == "cholmod":
            solver.snes = _FirstSolveStops(solver.snes)
        try:
            its, rel = solver.solve()
            solutions[name] = (u.x.array.copy(), solver.factor_solver, rel)
        finally:
            solver.snes = getattr(solver.snes, "snes", solver.snes)
            solver.destroy()
    (cholmod, used, rel), (mumps, _, _) = solutions["cholmod"], solutions["mumps"]
    assert used == "mumps" and rel <= 1e-8
    assert abs(cholmod - mumps).max() <= 1e-10 * abs(mumps).max()


class _FirstSolveStops:
    """A PETSc SNES whose first ``solve`` returns without an iteration (reason 0)."""

    def __init__(self, snes):
        self.snes, self.calls = snes, 0

    def solve(self, b, x):
        self.calls += 1
        if self.calls > 1:
            self.snes.solve(b, x)

    def getConvergedReason(self):  # noqa: N802 (petsc4py's name)
        return self.snes.getConvergedReason() if self.calls > 1 else 0

    def getIterationNumber(self):  # noqa: N802
        return self.snes.getIterationNumber() if self.calls > 1 else 0

    def __getattr__(self, name):
        return getattr(self.snes, name)


# -- Ctrl-C (finding 5) ----------------------------------------------------------------------

def _interrupted_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("sonofem: interrupted")]


def _default_sigint() -> None:
    """In the child before exec: SIGINT's default disposition (a job started in the
    background without job control inherits SIGINT ignored, and Python then keeps it so)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_sigint_during_the_newton_solve_exits_within_2_s(tmp_path):
    """SIGINT after the first accepted neo-Hookean load step: exit 130 within 2 s, one line,
    no output folder and no staging folder (was: SIGINT at 9.6 s, exit at 84.9 s).

    A behaviour test, not a benchmark: the bound is the issue's "within 2 s", while the
    interrupt is honoured at the next Newton or GMRES callback (measured 0.1-0.9 s on a
    loaded 2-core machine) and the process then ends without PETSc's teardown. The signal
    is sent once a step is accepted, so it lands inside the Newton solve."""
    import signal
    import subprocess
    import sys
    import time

    scene = small_scene(tmp_path, depth_mm=3.0, model="neo-hookean")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "sonofem.cli", "run", str(scene), "-o",
                             str(out)], stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            preexec_fn=_default_sigint)
    lines = []
    try:
        for line in proc.stderr:
            lines.append(line)
            if "neo-Hookean step to" in line:
                break
        else:
            pytest.fail("the run ended before a load step: " + "".join(lines))
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[1]
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, "".join(lines) + rest
    assert elapsed < 2.0, f"exit {elapsed:.2f} s after SIGINT: {rest}"
    assert len(_interrupted_lines(rest)) == 1 and "Traceback" not in rest
    assert "warning" not in rest  # e.g. Popen's "subprocess ... is still running"
    assert not out.exists() and _left_over(tmp_path) == ["scene.json"]


_BLOCKED_CALL = r"""
import time
import numpy as np
from phantoms import interrupt
assert interrupt.start()
a = np.random.default_rng(0).random((4000, 4000))
try:
    with interrupt.uninterruptible("the test's long call", 3.0):
        print("ready", flush=True)  # announced: the signal comes after this
        a @ a  # one BLAS product, 128 GFLOP (no signal check, unlike numpy's sorts)
    print("not interrupted", flush=True)
except KeyboardInterrupt:
    print(f"KeyboardInterrupt after the call, which returned at {time.monotonic()!r}",
          flush=True)
finally:
    interrupt.stop()
"""


def test_sigint_inside_an_uninterruptible_call_is_said_at_once(tmp_path):
    """During one long C call in the main thread (a 4000 x 4000 BLAS product: seconds,
    standing for a factorisation) Python's handler cannot run: the watchdog prints the one
    line at once (within 1 s of the signal, and before the call returned: both times on the
    system's monotonic clock) and the interrupt is raised when the call returns."""
    import re
    import signal
    import subprocess
    import sys
    import time

    from .conftest import ROOT

    proc = subprocess.Popen([sys.executable, "-c", _BLOCKED_CALL], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            preexec_fn=_default_sigint)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.2)  # inside the product
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        said = proc.stderr.readline()
        said_at = time.monotonic()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert said == ("sonofem: interrupt: stops after the test's long call (expected about "
                    "3 s); no output is written\n")
    returned = re.fullmatch(r"KeyboardInterrupt after the call, which returned at (\S+)\n",
                            out)
    assert returned is not None and err == "", (out, err)
    assert said_at - sent < 1.0 and said_at < float(returned.group(1))


def _raise_sigint_after(module, name, monkeypatch):
    """Wrap ``module.name`` so that SIGINT arrives right after it returned (Python's own
    handler then raises KeyboardInterrupt where the command is)."""
    import signal

    real = getattr(module, name)

    def wrapped(*args, **kwargs):
        result = real(*args, **kwargs)
        signal.raise_signal(signal.SIGINT)
        return result

    monkeypatch.setattr(module, name, wrapped)


@pytest.mark.parametrize("stage", ["mesh", "write"])
def test_sigint_at_a_stage_leaves_nothing(tmp_path, capsys, monkeypatch, stage):
    """Ctrl-C once the mesh is built (before the solve) or once the first output file is
    written into the staging folder: exit 130, one line, no final or staging folder."""
    import signal

    from fem.mesh import volume
    from sonofem.io import frame as frame_io

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is not Python's default handler in this process")
    if stage == "mesh":
        _raise_sigint_after(volume, "build_axes", monkeypatch)
    else:
        _raise_sigint_after(frame_io, "write_frame_png", monkeypatch)
    scene = small_scene(tmp_path)
    out = tmp_path / "out"
    code = cli.main(["run", str(scene), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INTERRUPTED and len(_interrupted_lines(err)) == 1
    assert "Traceback" not in err and not out.exists()
    assert _left_over(tmp_path) == ["scene.json"]


def test_accurate_neo_hookean_with_a_rounded_face_refused_before_the_mesh(tmp_path, capsys,
                                                                         monkeypatch):
    """Finding 4: the thesis homogeneous scene under FEM.Preset accurate, neo-Hookean, the
    default 5 mm rounded face, meshes a contact band of 0.0625 mm elements: 1,940,715 P2
    dofs (fem.solvers.limits.tensor_mesh_dofs of the band axes, 51 x 18 x 92 nodes:
    3 * 101 * 35 * 183). Its factorisation failed after minutes (CHOLMOD error -3, then
    SNES reason -6); with ``FEM.Solver "mumps"`` it is refused in one line naming the
    figures, before any mesh (under the default ``auto`` it is solved by Newton-Krylov:
    issue 28, the next test)."""
    from fem.mesh import volume

    def no_mesh(*args, **kwargs):
        raise AssertionError("a mesh was built")

    monkeypatch.setattr(volume.Volume, "__init__", no_mesh)
    data = json.loads((EXAMPLES / "thesis_homogeneous.json").read_text())
    data.setdefault("FEM", {})["Solver"] = "mumps"
    scene = tmp_path / "direct.json"
    scene.write_text(json.dumps(data))
    out = tmp_path / "out"
    code = cli.main(["run", str(scene), "-o", str(out), "--preset", "accurate", "--model",
                     "neo-hookean", "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert "1,940,715 P2 dofs, more than the 1,000,000" in err and "rounded face" in err
    assert not out.exists()


def test_accurate_neo_hookean_under_auto_goes_newton_krylov(tmp_path, capsys, monkeypatch):
    """Issue 28: the same 1,940,715-dof tangent under ``FEM.Solver "auto"`` (the default) is
    beyond the direct limit: GMRES + AMG, said in one line before the mesh (trapped here)."""
    from fem.mesh import volume
    from fem.solvers import memory

    class Meshed(Exception):
        pass

    def no_mesh(*args, **kwargs):
        raise Meshed

    monkeypatch.setattr(volume.Volume, "__init__", no_mesh)
    monkeypatch.setattr(memory, "available_bytes", lambda: 24e9)  # not the load
    with pytest.raises(Meshed):
        cli.main(["run", str(EXAMPLES / "thesis_homogeneous.json"), "-o", str(tmp_path / "out"),
                  "--preset", "accurate", "--model", "neo-hookean", "--quiet"])
    said = [line for line in capsys.readouterr().err.splitlines() if "FEM.Solver" in line]
    assert len(said) == 1 and "1,940,715 P2 dofs, too large for a direct factorisation" in \
        said[0] and "Newton-Krylov (gmres-hypre)" in said[0], said


# -- smaller items (finding 8) ---------------------------------------------------------------

def test_version_option(capsys):
    """``sonofem --version``: the package's version (pyproject.toml's), and Python's."""
    import platform
    import tomllib

    from .conftest import ROOT

    expected = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == (f"sonofem {expected} (Python "
                                       f"{platform.python_version()})\n")


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d["AcquisitionZone"].__setitem__(
        "Rotation", {"Angle": 50, "Axis": {"x": 1, "y": 0, "z": 0}}),
     "AcquisitionZone.Rotation"),
    (lambda d: d["AcquisitionZone"]["Position"].__setitem__("z", 9.5),
     "AcquisitionZone.Position"),
])
def test_pose_errors_name_the_scene_file(tmp_path, capsys, edit, field):
    """A 50-degree tilt (beyond the 30 the FEM presses) and a footprint off the top face
    (6 mm wide at z = 9.5 of a 10 mm block) are found after loading; the error names the
    file as the parser's errors do (README)."""
    scene = small_scene(tmp_path)
    data = json.loads(scene.read_text())
    edit(data)
    scene.write_text(json.dumps(data))
    assert cli.main(["validate", str(scene)]) == cli.EXIT_USAGE
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and lines[0].startswith(f"sonofem: error: {scene}: {field}: ")


def test_sequence_versions_record_h5py():
    """Debian's python3-h5py has no distribution metadata: the module's __version__."""
    import h5py

    from sonofem.io import elastography as elastography_io

    assert elastography_io.versions()["h5py"] == h5py.__version__ != "none"


def test_probe_response_cache_follows_xdg(monkeypatch, tmp_path):
    """$SONOFEM_CACHE_DIR, else $XDG_CACHE_HOME/sonofem (absolute only, XDG base directory
    specification), else ~/.cache/sonofem."""
    from pathlib import Path

    from fem.realtime import cache

    monkeypatch.delenv(cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "sonofem"
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "own"))
    assert cache.cache_dir() == tmp_path / "own"
    monkeypatch.delenv(cache.ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    assert cache.cache_dir() == Path.home() / ".cache" / "sonofem"


def test_neo_hookean_timings_include_newton(tmp_path):
    """The frame's stage times list the Newton load path (was: 2 s listed of 50 s): at
    least the sum of the accepted steps' seconds the progress lines report."""
    import re

    from phantoms import load_scene
    from sonofem import pipeline

    scene = load_scene(small_scene(tmp_path, depth_mm=1.0, model="neo-hookean"))
    said = []
    deformation = pipeline.solve_deformation(scene, progress=said.append)
    frame = pipeline.simulate(scene, deformation=deformation)
    steps = [float(m.group(1)) for line in said
             if (m := re.search(r"neo-Hookean step to .*, ([0-9.]+) s$", line))]
    assert deformation.fem_model == "neo-hookean" and steps
    assert frame.timings_s["fem_newton"] >= sum(steps) - 0.01 * len(steps)


# -- forced Newton divergence, Ctrl-C in the precompute ---------------------------------------

def test_forced_newton_divergence_is_the_documented_one_line_stop(tmp_path, capsys,
                                                                   monkeypatch):
    """Every Newton solve stops on its iteration limit (1 iteration, unreachable tolerance):
    the load stepping halves the step down to the minimum, then the run stops with the one
    line "Newton failed ... the model reached 0 mm" and exit 2, nothing written (on Debian
    12 this path raised AttributeError, finding 3). Under FEM.Model auto the same failure
    keeps the linear solution and says why (exit 0)."""
    from fem.solvers import newton

    real_init = newton.NewtonSolver.__init__

    def diverging(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        self.max_iterations, self.rtol = 1, 1e-300

    monkeypatch.setattr(newton.NewtonSolver, "__init__", diverging)
    monkeypatch.setattr(newton, "REUSE_MAX_ITERATIONS", 1)
    scene = small_scene(tmp_path, depth_mm=1.0, model="neo-hookean")
    out = tmp_path / "out"
    code = cli.main(["run", str(scene), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and len(error_lines(err)) == 1 and "Traceback" not in err
    assert "Newton failed from 0 mm" in err and "the model reached 0 mm" in err
    assert not out.exists() and _left_over(tmp_path) == ["scene.json"]
    # auto: the linear solution at 1 mm into 10 mm is out of its range (compression > 0.07)
    code = cli.main(["run", str(scene), "-o", str(out), "--quiet", "--model", "auto"])
    err = capsys.readouterr().err
    assert code == 0 and error_lines(err) == [] and "Traceback" not in err
    assert "the neo-Hookean model failed" in err and "keeping the linear solution" in err


def test_sigint_during_the_precompute_leaves_no_cache_entry(tmp_path, capsys, monkeypatch):
    """Ctrl-C right after the probe response's factorisation (``sweep --path``): exit 130,
    one line, no output folder, nothing under a final name in the cache folder."""
    import signal

    from fem.realtime import precompute

    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip("SIGINT is not Python's default handler in this process")
    cache = tmp_path / "cache"
    monkeypatch.setenv("SONOFEM_CACHE_DIR", str(cache))
    _raise_sigint_after(precompute, "_factorise", monkeypatch)
    scene = small_scene(tmp_path, depth_mm=0.5)
    out = tmp_path / "out"
    code = cli.main(["sweep", str(scene), "-o", str(out), "--path=-1:1:1", "--quiet"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INTERRUPTED and len(_interrupted_lines(err)) == 1
    assert "Traceback" not in err and not out.exists()
    assert not cache.exists() or [p for p in cache.rglob("*") if not p.name.startswith(".")] == []


def test_mumps_out_of_memory_in_a_run_is_one_line_and_leaves_nothing(tmp_path):
    """The neo-Hookean (mixed u-p, nu = 0.4995: MUMPS) run given 1 MB of MUMPS working
    memory through PETSc's own PETSC_OPTIONS (ICNTL(23) of the run's one Newton solver,
    prefix sonofem_newton0_): one line naming INFOG(1) = -19, exit 2, nothing written."""
    import os
    import subprocess
    import sys

    scene = small_scene(tmp_path, model="neo-hookean")
    data = json.loads(scene.read_text())
    data["Grid"]["WeightingObject"]["GeomObj"][0]["nu"] = 0.4995
    scene.write_text(json.dumps(data))
    out = tmp_path / "out"
    env = dict(os.environ, PETSC_OPTIONS="-sonofem_newton0_mat_mumps_icntl_23 1")
    run = subprocess.run([sys.executable, "-m", "sonofem.cli", "run", str(scene), "-o",
                          str(out), "--quiet"], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=600)
    assert run.returncode == cli.EXIT_USAGE and "Traceback" not in run.stderr
    lines = error_lines(run.stderr)
    assert len(lines) == 1 and "MUMPS ran out of memory factorising the" in lines[0]
    assert "INFOG(1) = -19" in lines[0] and 'FEM.Model "linear"' in lines[0]
    assert not out.exists() and _left_over(tmp_path) == ["scene.json"]


def test_python_dash_m_sonofem_is_the_command():
    """``python -m sonofem --version`` (as under ``mpirun -n N python -m sonofem``) prints
    what the console script prints (:func:`sonofem.cli.version_text`) and exits 0."""
    import subprocess
    import sys

    from .conftest import ROOT

    proc = subprocess.run([sys.executable, "-m", "sonofem", "--version"], cwd=ROOT,
                          capture_output=True, text=True, check=False, timeout=120)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, cli.version_text() + "\n", "")


def test_sonofem_scatterers_runs_one_blas_thread():
    """``sonofem scatterers`` sets ``OPENBLAS_NUM_THREADS=1`` before NumPy loads (its idle
    threads cost 0.12 s of CPU a process, sonofem/__init__.py); other commands do not, and
    a user's own value is kept."""
    import os
    import subprocess
    import sys

    from .conftest import ROOT

    code = ("import sys; sys.argv = {argv!r}; import sonofem, os; "
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}

    def child(argv, **extra):
        return subprocess.run([sys.executable, "-c", code.format(argv=argv)], cwd=ROOT,
                              env={**env, **extra}, capture_output=True, text=True,
                              check=True).stdout.split()

    assert child(["/x/.venv/bin/sonofem", "scatterers", "s.json"]) == ["1", "False"]
    assert child(["/x/.venv/bin/sonofem", "run", "s.json"]) == ["None", "False"]
    assert child(["sonofem", "scatterers"], OPENBLAS_NUM_THREADS="2") == ["2", "False"]

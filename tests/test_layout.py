"""The design card's import rule: phantoms, scatterers and imaging never import dolfinx."""

import ast
import json
import subprocess
import sys

import pytest

from .conftest import ROOT


@pytest.mark.parametrize("package", ["phantoms", "scatterers", "imaging"])
def test_imports_without_dolfinx(package):
    # sys.modules[name] = None makes any `import dolfinx` raise ImportError
    code = (
        "import sys\n"
        "for m in ('dolfinx', 'petsc4py', 'ufl', 'basix', 'ffcx'): sys.modules[m] = None\n"
        f"import {package}\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


# fem/'s parts, lowest first: a module imports only from its own part and the parts before
# it (issue 13, "Layout"; README "Code layout of fem/"). A path ending in "/" is a subpackage.
FEM_PARTS = (
    "fem/compat.py",
    "fem/presets.py",
    "fem/evaluation/",
    "fem/mesh/",
    "fem/solvers/",
    "fem/plan.py",
    "fem/linear/",
    "fem/realtime/",
    "fem/hyperelastic/",
    "fem/models.py",
    "fem/reduced/",
    "fem/api.py",
    "fem/__init__.py",
)


def _fem_part(path):
    """Index in FEM_PARTS of a fem file (relative, '/'-separated path), or None."""
    for i, part in enumerate(FEM_PARTS):
        if path == part or (part.endswith("/") and path.startswith(part)):
            return i
    return None


def _module_file(module, root):
    """The file of a dotted module name (fem/a/b.py or fem/a/b/__init__.py), or None."""
    base = module.replace(".", "/")
    for name in (base + ".py", base + "/__init__.py"):
        if (root / name).is_file():
            return name
    return None


def fem_imports(path, source, root):
    """(line, imported file or module) of every fem import of a module, nested ones too."""
    package = path.removesuffix(".py").replace("/", ".").removesuffix(".__init__")
    if not path.endswith("__init__.py"):
        package = package.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                module = f"{base}.{module}" if module else base
            # `from fem.x import y` imports the module fem.x.y when there is one
            targets = [f"{module}.{a.name}" if _module_file(f"{module}.{a.name}", root)
                       else module for a in node.names]
        else:
            continue
        out += [(node.lineno, _module_file(t, root) or t) for t in targets
                if t == "fem" or t.startswith("fem.")]
    return out


def back_imports(root):
    """Every fem import that goes up the parts (or to no part), and every file in no part."""
    bad = []
    for file in sorted((root / "fem").rglob("*.py")):
        path = file.relative_to(root).as_posix()
        own = _fem_part(path)
        if own is None:
            bad.append(f"{path}: in no part of FEM_PARTS")
            continue
        for line, target in fem_imports(path, file.read_text(), root):
            part = _fem_part(target)
            if part is None or part > own:
                where = "no part" if part is None else FEM_PARTS[part]
                bad.append(f"{path}:{line} imports {target} ({where})")
    return bad


def test_fem_imports_go_down_the_parts():
    # expected: none (issue 13: the parts without back imports)
    assert back_imports(ROOT) == []


def test_back_import_check_sees_function_level_imports(tmp_path):
    # a made-up fem/mesh/ module importing fem/api.py inside a function: one back import
    # (line 2); its import of fem/compat.py (line 3, a lower part) is allowed
    (tmp_path / "fem" / "mesh").mkdir(parents=True)
    (tmp_path / "fem" / "api.py").write_text("")
    (tmp_path / "fem" / "compat.py").write_text("")
    (tmp_path / "fem" / "mesh" / "x.py").write_text(
        "def f():\n    from fem.api import solve\n    from fem import compat\n")
    assert back_imports(tmp_path) == ["fem/mesh/x.py:2 imports fem/api.py (fem/api.py)"]


def _import_with_dolfinx_blocked(module):
    """Import ``module`` in a new interpreter whose meta-path finder refuses dolfinx & co."""
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('dolfinx', 'petsc4py', 'ufl', 'basix', 'ffcx'):\n"
        "            raise ImportError(f'{name} is blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"import {module}\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


@pytest.mark.parametrize("module", ["fem", "fem.plan", "fem.evaluation",
                                    "fem.evaluation.deformation", "fem.presets"])
def test_fem_parts_without_dolfinx(module):
    # issue 24: the decision and the results need no dolfinx; a meta-path finder raises on
    # any import of dolfinx (or PETSc, UFL, basix, FFCx), so a hidden import fails here
    _import_with_dolfinx_blocked(module)


IO_MODULES = ("sonofem.io", "sonofem.io.frame", "sonofem.io.elastography", "sonofem.io.output",
              "sonofem.io.view")


@pytest.mark.parametrize("module", IO_MODULES)
def test_writers_without_dolfinx(module):
    # issue 24: the writers (sonofem/io/) need no dolfinx: frame.h5 records its version
    # ("none" without it), imported inside the function
    _import_with_dolfinx_blocked(module)


LIBRARY = ("phantoms", "fem", "scatterers", "imaging", "sonofem")


def _library_files(root):
    return sorted(f for p in LIBRARY for f in (root / p).rglob("*.py"))


def _module_name(path, root):
    return path.relative_to(root).with_suffix("").as_posix().replace("/", ".").removesuffix(
        ".__init__")


def import_graph(root):
    """{module: set of library modules it imports}, function-level imports included."""
    files = {_module_name(f, root): f for f in _library_files(root)}
    graph = {}
    for name, file in files.items():
        package = name if file.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                module = node.module or ""
                if node.level:
                    parts = package.split(".")
                    base = ".".join(parts[: len(parts) - node.level + 1])
                    module = f"{base}.{module}" if module else base
                targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in files else module
                           for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in files and t != name}
        graph[name] = deps
    return graph


def import_cycles(graph):
    """Every cycle of imports, as a sorted list of module names (Tarjan's SCCs > 1)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                out.append(sorted(scc))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


IMPORT_CYCLES_LEFT: list[list[str]] = []
"""Issue 24's remainder of import cycles: none left (2026-12-22); none may be added."""


def test_no_import_cycle():
    # imports among the library's modules (function-level ones too) form no cycle
    cycles = import_cycles(import_graph(ROOT))
    assert [c for c in cycles if c not in IMPORT_CYCLES_LEFT] == []
    assert [c for c in IMPORT_CYCLES_LEFT if c not in cycles] == []  # a broken one leaves the list


def test_cycle_check_sees_a_cycle():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def private_imports(root):
    """``module: name`` of every ``from x import _name`` across library modules."""
    out = []
    for file in _library_files(root):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                out += [f"{file.relative_to(root).as_posix()}: {node.module}.{a.name}"
                        for a in node.names if a.name.startswith("_")
                        and not a.name.startswith("__")]
    return sorted(out)


PRIVATE_IMPORTS_LEFT: set[str] = set()
"""Issue 24's remainder of private imports: none left (2026-12-22); none may be added."""


def test_no_private_name_imported_from_another_module():
    found = set(private_imports(ROOT))
    assert found <= PRIVATE_IMPORTS_LEFT, sorted(found - PRIVATE_IMPORTS_LEFT)
    assert PRIVATE_IMPORTS_LEFT <= found, sorted(PRIVATE_IMPORTS_LEFT - found)  # fixed: unlist


MAX_LINES = 600
LONG_MODULES_LEFT: set[str] = set()
"""Library modules over :data:`MAX_LINES`: none left (2026-12-22, issue 24); none may be added."""


def test_no_library_module_over_600_lines():
    long = {f.relative_to(ROOT).as_posix() for f in _library_files(ROOT)
            if len(f.read_text().splitlines()) > MAX_LINES}
    assert long <= LONG_MODULES_LEFT, sorted(long - LONG_MODULES_LEFT)
    assert LONG_MODULES_LEFT <= long, sorted(LONG_MODULES_LEFT - long)  # split: unlist it


def backend_switches(root):
    """``path:line`` of every ``matplotlib.use(...)`` or ``pyplot`` import in the library."""
    out = []
    for file in _library_files(root):
        for node in ast.walk(ast.parse(file.read_text())):
            func = node.func if isinstance(node, ast.Call) else None
            if (isinstance(func, ast.Attribute) and func.attr == "use"
                    and getattr(func.value, "id", "") == "matplotlib"):
                out.append(f"{file.relative_to(root).as_posix()}:{node.lineno}")
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [f"{node.module}.{a.name}" for a in node.names]
                if isinstance(node, ast.ImportFrom) else [])
            if "matplotlib.pyplot" in names:
                out.append(f"{file.relative_to(root).as_posix()}:{node.lineno}")
    return out


def test_writers_leave_the_matplotlib_backend_alone():
    # issue 24: writers draw on matplotlib.figure.Figure with the Agg canvas; a notebook
    # user's backend is never switched (no matplotlib.use, no pyplot in the library)
    assert backend_switches(ROOT) == []
    code = ("import matplotlib, tempfile, pathlib, types\n"
            "matplotlib.use('pdf')\n"
            "from sonofem.io.frame import write_force_depth\n"
            "d = pathlib.Path(tempfile.mkdtemp())\n"
            "frames = [types.SimpleNamespace(depth_mm=x, force_n=0.1 * x) for x in (0, 1, 2)]\n"
            "write_force_depth(frames, d / 'f.csv', d / 'f.png')\n"
            "assert (d / 'f.png').read_bytes()[:4] == b'\\x89PNG'\n"
            "print(matplotlib.get_backend())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "pdf"


def _is_call(node, name):
    """``node`` is a call of ``name`` (``f(...)``) or of an attribute ``name`` (``x.f(...)``)."""
    func = node.func if isinstance(node, ast.Call) else None
    return (isinstance(func, ast.Name) and func.id == name) or (
        isinstance(func, ast.Attribute) and func.attr == name)


def file_writes_outside_io(root):
    """``path:line`` of every file write of sonofem/ outside sonofem/io/ (issue 24).

    A write is an HDF5 file opened for writing (``h5py.File(path, mode)`` with a mode other
    than ``"r"``) or a file written under a temporary name and renamed (``atomic_path``:
    every writer of a result file does so).
    """
    out = []
    for file in sorted((root / "sonofem").rglob("*.py")):
        path = file.relative_to(root).as_posix()
        if path.startswith("sonofem/io/"):
            continue
        for node in ast.walk(ast.parse(file.read_text())):
            if not isinstance(node, ast.Call):
                continue
            mode = next((k.value for k in node.keywords if k.arg == "mode"),
                        node.args[1] if len(node.args) > 1 else None)
            writes_h5 = (_is_call(node, "File") and getattr(node.func, "value", None) is not None
                         and getattr(node.func.value, "id", "") == "h5py"
                         and not (isinstance(mode, ast.Constant) and mode.value == "r"))
            if writes_h5 or _is_call(node, "atomic_path"):
                out.append(f"{path}:{node.lineno}")
    return out


def test_the_writers_live_in_sonofem_io():
    # issue 24: frame.h5, bmode.png, sequence.h5, ... are written by sonofem/io/ only
    assert file_writes_outside_io(ROOT) == []


def test_write_check_sees_writes_outside_io(tmp_path):
    # a made-up sonofem/x.py writing HDF5 twice (lines 2, 4) and atomically (line 5); its
    # read (line 3) is allowed, and so is the same write in sonofem/io/
    (tmp_path / "sonofem" / "io").mkdir(parents=True)
    source = ("import h5py\nh5py.File(p, 'w')\nh5py.File(p, 'r')\nh5py.File(p, mode='a')\n"
              "with atomic_path(p) as tmp:\n    pass\n")
    (tmp_path / "sonofem" / "x.py").write_text(source)
    (tmp_path / "sonofem" / "io" / "y.py").write_text(source)
    assert file_writes_outside_io(tmp_path) == ["sonofem/x.py:2", "sonofem/x.py:4",
                                                "sonofem/x.py:5"]


DEPRECATED_ALIASES = {"sonofem.frame_io": "sonofem.io.frame",
                      "sonofem.elastography_io": "sonofem.io.elastography"}
"""Old names of moved modules, kept for users' notebooks (issue 24): removed in sonofem 0.2.0."""


def alias_extra_statements(path, new):
    """``line: statement`` of an alias module's statements beyond re-exporting ``new``.

    Allowed: the docstring, ``import warnings``, ``from <new> import ...``, ``__all__ = [...]``
    (strings) and one ``warnings.warn(..., DeprecationWarning, ...)``.
    """
    out = []
    body = ast.parse(path.read_text()).body
    for i, node in enumerate(body):
        call = node.value if isinstance(node, ast.Expr) else None
        allowed = (
            (i == 0 and isinstance(call, ast.Constant) and isinstance(call.value, str))
            or (isinstance(node, ast.Import) and [a.name for a in node.names] == ["warnings"])
            or (isinstance(node, ast.ImportFrom) and node.module == new and not node.level)
            or (isinstance(node, ast.Assign) and [getattr(x, "id", "") for x in node.targets]
                == ["__all__"] and isinstance(node.value, ast.List | ast.Tuple)
                and all(isinstance(e, ast.Constant) for e in node.value.elts))
            or (_is_call(call, "warn") and getattr(call.func.value, "id", "") == "warnings"
                and any(getattr(a, "id", "") == "DeprecationWarning" for a in call.args)))
        if not allowed:
            out.append(f"{node.lineno}: {ast.unparse(node).splitlines()[0]}")
    return out


@pytest.mark.parametrize("old", sorted(DEPRECATED_ALIASES))
def test_old_writer_names_only_re_export(old):
    # issue 24: sonofem.frame_io and sonofem.elastography_io stay importable for users'
    # notebooks: the new module's public names, the same objects, one DeprecationWarning
    # (pointing at the user's import) naming the new module and the release removing it
    new = DEPRECATED_ALIASES[old]
    path = ROOT / (old.replace(".", "/") + ".py")
    assert alias_extra_statements(path, new) == []
    code = ("import importlib, json, warnings\n"
            "with warnings.catch_warnings(record=True) as caught:\n"
            "    warnings.simplefilter('always')\n"
            f"    import {old}\n"
            f"    import {old}\n"  # a second import warns no more
            f"old, new = importlib.import_module({old!r}), importlib.import_module({new!r})\n"
            "print(json.dumps({'warnings': [[w.category.__name__, str(w.message), w.filename]\n"
            "                               for w in caught],\n"
            "                  'all': old.__all__ == new.__all__,\n"
            "                  'same': all(getattr(old, n) is getattr(new, n)\n"
            "                              for n in new.__all__),\n"
            "                  'doc': old.__doc__}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert [w[0] for w in got["warnings"]] == ["DeprecationWarning"], got["warnings"]
    _, message, filename = got["warnings"][0]
    assert new in message and "0.2.0" in message and filename == "<string>"
    assert got["all"] and got["same"]
    assert new in got["doc"] and "removed in sonofem 0.2.0" in got["doc"]


def test_library_does_not_import_the_old_writer_names():
    # an import of an alias from the library would warn every user
    assert sorted(m for m, deps in import_graph(ROOT).items()
                  if deps & set(DEPRECATED_ALIASES) and m not in DEPRECATED_ALIASES) == []


def test_alias_check_sees_more_than_re_exports(tmp_path):
    # a made-up alias that keeps a function (line 3) and imports another module (line 5)
    (tmp_path / "old.py").write_text(
        '"""Old name."""\nfrom sonofem.io.frame import write_gif\ndef f():\n    pass\n'
        "from sonofem.io.view import render_scene\n__all__ = ['write_gif']\n")
    assert alias_extra_statements(tmp_path / "old.py", "sonofem.io.frame") == [
        "3: def f():", "5: from sonofem.io.view import render_scene"]


def test_benchmarks_do_not_import_the_tests():
    # issue 24: a benchmark's helper lives in benchmarks/ (tests may import it, not back)
    bad = []
    for file in sorted((ROOT / "benchmarks").glob("*.py")):
        for node in ast.walk(ast.parse(file.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad += [f"{file.name}:{node.lineno}" for n in names
                    if n == "tests" or n.startswith("tests.")]
    assert bad == []


def test_the_ksp_is_created_in_one_place():
    # issue 24: the linear solvers' KSP set-up is written once (fem/solvers/ksp.py)
    makers = sorted(f.relative_to(ROOT).as_posix() for f in (ROOT / "fem").rglob("*.py")
                    if "PETSc.KSP().create" in f.read_text())
    assert makers == ["fem/solvers/ksp.py"]


def upward_imports(graph, order=LIBRARY):
    """``module -> imported`` of every import from a later package of ``order``."""
    rank = {p: i for i, p in enumerate(order)}
    return sorted(f"{m} -> {d}" for m, deps in graph.items() for d in deps
                  if rank[d.split(".")[0]] > rank[m.split(".")[0]])


def test_packages_import_down_the_pipeline():
    # phantoms -> fem -> scatterers -> imaging -> sonofem (function-level imports too)
    assert upward_imports(import_graph(ROOT)) == []
    assert upward_imports({"fem.api": {"sonofem.cli"}, "sonofem.cli": {"fem.api"}}) == [
        "fem.api -> sonofem.cli"]

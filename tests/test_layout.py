"""The design card's import rule: phantoms, scatterers and imaging never import dolfinx."""

import ast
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
    "fem/plan.py",
    "fem/solvers/",
    "fem/linear/",
    "fem/realtime/",
    "fem/hyperelastic/",
    "fem/models.py",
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

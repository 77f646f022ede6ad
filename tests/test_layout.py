"""The design card's import rule: phantoms, scatterers and imaging never import dolfinx."""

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

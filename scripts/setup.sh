#!/usr/bin/env bash
# Install everything sonofem needs on a fresh Debian 12 or 13 machine (root or sudo).
# Idempotent: apt runs only for missing packages, pip only when pyproject.toml or
# this script changed since the last successful run.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  python3-dolfinx        # dolfinx + petsc4py, mpi4py, ufl, basix, ffcx, MUMPS
  libopenblas0-pthread   # required: reference BLAS makes MUMPS ~13x slower
  python3-h5py python3-scipy python3-matplotlib
  python3-numba          # compiled scatterer kernels; dolfinx 0.9.0 also registers its types
  python3-nibabel python3-pydicom   # image-volume phantoms (NIfTI, DICOM series)
  python3-venv python3-pip
  openmpi-bin make git
  debootstrap            # `make test-other-release`: the suite on the other Debian release
  python3-sphinx python3-myst-parser python3-numpydoc python3-sphinx-rtd-theme   # `make docs`
  libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libx11-6   # pyvista/VTK off-screen (EGL)
  python3-aiohttp chromium   # `sonofem live` (server) and its headless-browser test
)

SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: apt-get install ${missing[*]}"
  aptlog=$(mktemp /tmp/sonofem-apt.XXXXXX)
  { $SUDO apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  } > "$aptlog" 2>&1 || { tail -30 "$aptlog" >&2; echo "setup: apt-get failed (log: $aptlog)" >&2; exit 1; }
  rm -f "$aptlog"
fi

PY=/usr/bin/python3
VENV=.venv
STAMP=$VENV/.setup-stamp
want=$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -c1-16)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && [ -x $VENV/bin/python ]; then
  exit 0
fi

[ -x $VENV/bin/python ] || $PY -m venv --system-site-packages $VENV
# Pin Debian's binary packages so pip never installs a second numpy (or petsc4py,
# mpi4py, h5py, scipy, matplotlib) over the ones dolfinx was built against.
$PY - > $VENV/constraints.txt <<'PYEOF'
import importlib.metadata as md
for name in ("numpy", "petsc4py", "mpi4py", "h5py", "scipy", "matplotlib", "numba",
             "llvmlite", "nibabel", "pydicom"):
    try:
        print(f"{name}=={md.version(name)}")
    except md.PackageNotFoundError:
        pass
# pymust 0.1.9 calls np.concat (numpy >= 2 only) inside simus; 0.1.8 runs on numpy 1.24.
if int(md.version("numpy").split(".")[0]) < 2:
    print("pymust==0.1.8")
PYEOF
PIP_DISABLE_PIP_VERSION_CHECK=1 $VENV/bin/python -m pip install -q -c $VENV/constraints.txt -e '.[dev,simus]'
# A PyPI h5py (pulled in by some other package) would shadow Debian's and break dolfinx.
if $VENV/bin/python -m pip show -q h5py >/dev/null 2>&1; then
  $VENV/bin/python -m pip uninstall -y -q h5py
fi
$VENV/bin/python -c "import dolfinx, h5py, petsc4py, pyvista, numba, pymust, nibabel, pydicom, nbclient" || {
  echo "setup: dolfinx, h5py, petsc4py, pyvista, numba, pymust, nibabel, pydicom and nbclient do not import together in .venv" >&2; exit 1; }
echo "$want" > "$STAMP"
$VENV/bin/python -c "import dolfinx, numpy; print(f'setup: dolfinx {dolfinx.__version__}, numpy {numpy.__version__}')"

# sonofem: `make demo` runs the main job, `make test` runs the suite.
PY      := .venv/bin/python
MPIRUN  := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 mpirun -n 2
export OMPI_ALLOW_RUN_AS_ROOT=1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# one machine: MPI over loopback (OpenMPI 5 on Debian 13 warns about unpaired interfaces)
export OMPI_MCA_btl_tcp_if_include=lo
export MPLBACKEND=Agg
export PYVISTA_OFF_SCREEN=true

.PHONY: setup test test-here test-mpi test-other-release lint demo bench notebooks docs clean

# `make test` (what CI runs): the suite here on an empty form-compiler cache, then the
# same suite on the other Debian release in a debootstrap chroot (scripts/test-other-release.sh).
test: test-here test-other-release

setup:
	@bash scripts/setup.sh

lint: setup
	$(PY) -m ruff check phantoms fem scatterers imaging sonofem tests benchmarks examples notebooks docs/_ext docs/conf.py

# The suite on this machine: ruff, the serial tests, the MPI tests (mpirun -n 2), all with a
# fresh XDG_CACHE_HOME so that dolfinx compiles every form (a warm cache hides failures).
test-here: setup
	@$(PY) tests/platform_info.py
	$(MAKE) --no-print-directory lint
	@cache=$$(mktemp -d /tmp/sonofem-cache.XXXXXX); trap 'rm -rf "$$cache"' EXIT; \
	  echo "XDG_CACHE_HOME=$$cache (empty)"; \
	  XDG_CACHE_HOME=$$cache $(PY) -m pytest -q -m "not mpi" && \
	  XDG_CACHE_HOME=$$cache $(MPIRUN) $(PY) tests/mpi_pytest.py tests
	$(MAKE) --no-print-directory docs

# The documentation site, offline (Sphinx + MyST from Debian): docs/_build/html/index.html.
# -W -n: a broken page link, label or toctree entry fails it. The tutorials show the
# notebooks the suite executed (build/notebooks/, tests/test_notebooks.py), else no outputs.
docs: setup
	$(PY) -m sphinx -E -W --keep-going -n -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

test-mpi: setup
	$(MPIRUN) $(PY) tests/mpi_pytest.py tests

test-other-release: setup
	@bash scripts/test-other-release.sh

demo: setup
	@bash scripts/demo.sh

# Jupyter on the notebooks: jupytext converts notebooks/*.py to NOTEBOOK_DIR/*.ipynb (only when
# the .py is newer: edits made in Jupyter are kept), then JupyterLab starts there on
# 127.0.0.1:PORT, the URL printed first (inline matplotlib: MPLBACKEND is unset for it).
JUPYTER      ?= .venv/bin/jupyter
NOTEBOOK_DIR ?= notebooks/ipynb
PORT         ?= 8888
notebooks: setup
	@mkdir -p $(NOTEBOOK_DIR)
	@for f in notebooks/[0-9]*.py; do \
	  nb=$(NOTEBOOK_DIR)/$$(basename $${f%.py}).ipynb; \
	  [ "$$nb" -nt "$$f" ] || $(PY) -m jupytext --quiet --to ipynb --output "$$nb" "$$f" || exit 1; \
	done
	@token=$$($(PY) -c "import secrets; print(secrets.token_hex(16))"); \
	  echo "notebooks in $(NOTEBOOK_DIR); open http://127.0.0.1:$(PORT)/lab?token=$$token"; \
	  env -u MPLBACKEND $(JUPYTER) lab --no-browser --ip=127.0.0.1 --port=$(PORT) \
	    --ServerApp.token=$$token --ServerApp.root_dir=$(NOTEBOOK_DIR) \
	    $$([ "$$(id -u)" = 0 ] && echo --allow-root)

bench: setup
	$(PY) benchmarks/run_all.py

clean:
	rm -rf .venv out .pytest_cache .ruff_cache *.egg-info

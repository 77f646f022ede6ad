# sonofem: `make demo` runs the main job, `make test` runs the suite.
PY      := .venv/bin/python
MPIRUN  := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 mpirun -n 2
export OMPI_ALLOW_RUN_AS_ROOT=1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export MPLBACKEND=Agg
export PYVISTA_OFF_SCREEN=true

.PHONY: setup test test-serial test-mpi lint demo bench clean

setup:
	@bash scripts/setup.sh

lint: setup
	$(PY) -m ruff check phantoms fem scatterers imaging sonofem tests benchmarks examples notebooks

test: setup
	@$(PY) -c "import dolfinx, numpy, sys; print(f'dolfinx {dolfinx.__version__}, numpy {numpy.__version__}, python {sys.version.split()[0]}')"
	$(MAKE) --no-print-directory lint
	$(PY) -m pytest -q -m "not mpi"
	$(MAKE) --no-print-directory test-mpi

test-mpi: setup
	$(MPIRUN) $(PY) tests/mpi_pytest.py tests

demo: setup
	@bash scripts/demo.sh

bench: setup
	$(PY) benchmarks/run_all.py

clean:
	rm -rf .venv out .pytest_cache .ruff_cache *.egg-info

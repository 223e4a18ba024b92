# treewind — every target sets up what it needs on a fresh machine
# (Python 3.11 with venv and pip is all that is assumed).

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

VALIDATOR := tools/node_modules/gltf-validator/package.json

.PHONY: install demo test lint bench validate validate-slow clean

install: $(STAMP) $(VALIDATOR)

# The installed modules' bytecode is compiled once here, on every core (compileall -j 0:
# 26 s on 2 cores against pip's 39 s on one): where PYTHONDONTWRITEBYTECODE is set (as
# on this machine kind) Python never caches it, and each process that imported treewind
# compiled numpy's, scipy's and numba's source again (9.2 s against 3.4 s). compileall
# fails on the few files of old syntax some packages ship as test data, so its status is
# not the set-up's.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -e '.[test]'
	-$(BIN)/python -m compileall -q -j 0 \
	    "$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" \
	    > /dev/null 2>&1
	touch $(STAMP)

# The Khronos glTF validator (npm), used by the tests; they skip it without Node.
$(VALIDATOR): tools/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
	    npm ci --prefix tools --no-audit --no-fund --loglevel=error; \
	else echo "npm not found: the glTF validator tests will be skipped"; fi

# The main job on a bundled sample: one aspen in a 3 m/s wind with noise, simulated
# into out/demo/ (cache per frame), a video of it, plus a glTF of the tree and the noise
# texture with its spectrum plot to look at.
demo: install
	$(BIN)/treewind simulate configs/demo.yaml -o out/demo --overwrite
	$(BIN)/treewind tree quaking_aspen --seed 1 -o out/demo/quaking_aspen.glb
	$(BIN)/treewind noise --size 512 --fps 24 --min-freq 1.6 --max-freq 7 \
	    --mean-wind 1 --kappa 1 --seed 0 \
	    -o out/demo/noise.exr -o out/demo/noise.png --spectrum-plot out/demo/spectrum.png
	$(BIN)/treewind slices out/demo
	$(BIN)/treewind preview out/demo
	$(BIN)/treewind analyze out/demo
	@echo "demo outputs in out/demo: cache/ (npz per frame), gltf/stand.glb (animated),"
	@echo "  usd/stand.usdc, exr/ (wind slices) and exr_png/ (their previews),"
	@echo "  preview.mp4 and preview.png (the branches over time, side and top),"
	@echo "  analysis/ (stats.json, stats.csv, plots), quaking_aspen.glb (the tree at rest),"
	@echo "  noise.exr/.png and spectrum.png"

# The whole suite, numba compilation included, in one process per core (pytest-xdist;
# a test file's tests stay in one process, the files handed out in the order of
# tests/conftest.py's FILE_ORDER); the 15 slowest tests are listed at the end.
# The reference-scale tests (marker `reference`: whole species trees for seconds of
# simulated time) run in `make validate`. Its processes (the two workers, the sweeps'
# Dask workers, the commands run as subprocesses) share treewind's and the tests'
# bytecode instead of compiling it each.
test: install
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n auto --dist loadfile \
	    --no-loadscope-reorder --durations=15 -m "not reference"

lint: install
	$(BIN)/ruff check treewind tests benchmarks

bench: install
	$(BIN)/python benchmarks/run.py $(ONLY)

validate: install
	$(BIN)/python -m pytest -n auto --dist loadfile -m reference
	$(BIN)/python validation/run.py

validate-slow: install
	$(BIN)/python -m pytest -n auto --dist loadfile -m reference
	$(BIN)/python validation/run.py --slow

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache tools/node_modules
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

# One venv at .venv; every target installs what it needs first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.docs-installed
OUT    ?= results/demo
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: demo test docs bench bench-scale lint imports experiments wheel-check osmesa clean

$(STAMP): pyproject.toml Makefile  # Makefile: a changed install line (e.g. the extras) reinstalls
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,ray,dask,video,shimmy]'  # ray, dask: their backends' tests run on local clusters; video: RecordVideo; shimmy: the dm_control interop tests (sb3 is not installed: torch pulls CUDA)
	touch $(STAMP)

# The docs extra (Sphinx, MyST, the theme) on top of the venv, only for `make docs`.
$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[docs]'
	touch $(DOCS_STAMP)

# OSMesa for headless MuJoCo rendering: installed with apt-get when missing and possible.
osmesa:
	@if ldconfig -p 2>/dev/null | grep -q libOSMesa; then :; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "installing libosmesa6 ..."; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 >/dev/null) \
	    || echo "warning: could not install libosmesa6; rendering tests will be skipped"; \
	else echo "warning: libOSMesa not found and apt-get unavailable; rendering tests will be skipped"; fi

demo: $(STAMP) osmesa
	$(PY) -m hlmdp demo point_mass_four_rooms --out $(OUT)

# The Ray and Dask tests share one local 2-CPU cluster per test session (tests/conftest.py; the cluster tests run first, in one pytest-xdist worker).
test: $(STAMP) osmesa
	$(PY) -m pytest -q -n 2 --dist worksteal

# The documentation site (docs/, Sphinx): warnings are errors; the API pages are generated from the package.
docs: $(DOCS_STAMP) osmesa
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

bench: $(STAMP) osmesa
	$(PY) -m benchmarks

# The solver scaling table alone (10^3 ... 10^6 states, one subprocess per row for peak memory).
bench-scale: $(STAMP)
	$(PY) -m benchmarks --only scale

experiments: $(STAMP) osmesa
	$(PY) -m hlmdp experiment all --out results/experiments

# The wheel outside the checkout: build it, install it with its dependencies in a fresh venv, and run the
# experiment list, a quick experiment and a MuJoCo demo from a temporary folder (package data included).
wheel-check: $(STAMP) osmesa
	@set -e; tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	rm -rf build; $(PY) -m pip wheel --quiet --no-deps -w "$$tmp/wheel" .; rm -rf build; \
	$(PYTHON) -m venv "$$tmp/venv"; \
	"$$tmp/venv/bin/pip" install --quiet "$$tmp"/wheel/hlmdp-*.whl; \
	cd "$$tmp"; export HLMDP_CACHE="$$tmp/cache" CI=true; \
	"$$tmp/venv/bin/hlmdp" experiment --list; \
	"$$tmp/venv/bin/hlmdp" experiment fig3_1 --quick --out "$$tmp/exp"; \
	"$$tmp/venv/bin/hlmdp" demo point_mass_open --out "$$tmp/demo"; \
	test -s "$$tmp/exp/fig3_1.json" && test -s "$$tmp/exp/fig3_1.png" && test -s "$$tmp/demo/summary.json"; \
	echo "wheel-check: ok"

lint: imports
	$(VENV)/bin/ruff check hlmdp tests benchmarks examples docs/conf.py
	$(VENV)/bin/ruff format --check hlmdp tests benchmarks examples docs/conf.py

# The import contracts of .importlinter: layers point one way, no cycles, private modules stay private.
imports: $(STAMP)
	$(VENV)/bin/lint-imports --no-cache

clean:
	rm -rf $(VENV) results .cache docs/_build docs/api

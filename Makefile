# The two commands: `make demo` and `make test`. Each creates .venv from PyPI when needed.
VENV    ?= .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.kinectnet-installed
OUT     ?= out/demo
# First Python >= 3.11 on PATH.
PYTHON  ?= $(shell for p in python3.13 python3.12 python3.11 python3; do \
             command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null \
             && { echo $$p; break; }; done)

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "make setup: no Python >= 3.11 found on PATH" >&2; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	$(PY) -m kinectnet doctor
	touch $(STAMP)

# The demo's folder is its own: each run replaces the last one.
demo: setup
	$(PY) -m kinectnet demo --out $(OUT) --overwrite

# Two workers, a test module each (the CI machine's two cores; a module's fixtures render once),
# the longest modules first (tests/conftest.py SLOW_FIRST; xdist would otherwise order them by
# their number of tests, and a long one started last leaves the other worker idle). Then the
# real-time streaming checks alone: they measure a host that streams, and beside the other
# worker's renders a slower machine's host starved (93–95 % of frames whole, three times).
STREAMING_TESTS := tests/hardware/test_streaming.py
test: setup
	$(PY) -m ruff check .
	$(PY) -m pytest -n 2 --dist loadfile --no-loadscope-reorder --ignore=$(STREAMING_TESTS); a=$$?; \
	$(PY) -m pytest $(STREAMING_TESTS); b=$$?; test $$a -eq 0 && test $$b -eq 0

bench: setup
	$(PY) bench/bench_render.py
	$(PY) bench/bench_internal.py
	$(PY) bench/bench_network.py
	$(PY) bench/bench_demo.py
	$(PY) bench/bench_hardware.py
	$(PY) bench/bench_technician.py
	$(PY) bench/bench_plan.py

clean:
	rm -rf $(VENV) out build *.egg-info

# Two entry points for a fresh machine (see README): `make demo` and `make test`.
# Both create the virtual environment in .venv on first use (or when pyproject.toml changes):
# the demo installs what the demo needs (the toolkit and its dashboard), the tests add the
# test tools and the Rerun SDK. Either compiles and caches the numba kernels during set-up,
# so that no run waits for them later.
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
DEMO   := $(VENV)/.installed-demo
DEV    := $(VENV)/.installed-dev

# uv (from PyPI) installs and byte-compiles in parallel, about 3x faster than pip here;
# pip is the fallback when uv cannot be had.
define install
	if [ -x $(VENV)/bin/uv ]; then \
	  $(VENV)/bin/uv pip install --python $(PY) --quiet --compile-bytecode $(1); \
	else $(PY) -m pip install --quiet --disable-pip-version-check $(1); fi
endef

.PHONY: demo test bench setup browser

setup: $(DEV)

$(VENV)/bin/python:
	@echo "== setting up $(VENV) (first run only) =="
	$(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install --quiet --disable-pip-version-check uv \
	  || echo "note: uv not available: installing with pip (slower)"

$(DEMO): pyproject.toml | $(VENV)/bin/python
	@echo "== installing the toolkit and its dashboard (first run: about 25 s, 750 MB) =="
	@$(call install,-e ".[dashboard]")
	$(VENV)/bin/lco warmup
	touch $@

$(DEV): pyproject.toml | $(VENV)/bin/python
	@echo "== installing the toolkit, its test tools and Rerun (first run: about 1 min, 1.5 GB) =="
	@$(call install,-e ".[dev]")
	$(VENV)/bin/lco warmup
	touch $@ $(DEMO)

demo: $(DEMO)
	$(VENV)/bin/lco demo

test: $(DEV) browser
	$(PY) -m pytest -q

# The dashboard's browser test uses Debian's chromium and chromedriver (never a browser a
# tool downloads). Installed here when missing and apt-get can run; otherwise that test skips.
browser:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; \
	  else echo "note: chromium/chromedriver not installed and apt-get not usable: the browser test will skip"; fi; \
	fi

bench: $(DEV)
	@$(call install,-e ".[bench]")
	$(PY) benchmarks/bench_mcap.py
	$(PY) benchmarks/bench_udp.py
	$(PY) benchmarks/bench_simulator.py
	$(PY) benchmarks/bench_throughput.py
	$(PY) benchmarks/bench_detection.py
	$(PY) benchmarks/bench_monitor.py
	$(PY) benchmarks/bench_realdata.py

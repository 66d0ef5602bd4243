# Two entry points for a fresh machine (see README): `make demo` and `make test`.
# Both create the virtual environment in .venv on first use (or when pyproject.toml changes).
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench setup browser

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/lco demo

test: $(STAMP) browser
	$(PY) -m pytest -q

# The dashboard's browser test uses Debian's chromium and chromedriver (never a browser a
# tool downloads). Installed here when missing and apt-get can run; otherwise that test skips.
browser:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; \
	  else echo "note: chromium/chromedriver not installed and apt-get not usable: the browser test will skip"; fi; \
	fi

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/bench_mcap.py
	$(PY) benchmarks/bench_udp.py
	$(PY) benchmarks/bench_simulator.py
	$(PY) benchmarks/bench_throughput.py
	$(PY) benchmarks/bench_detection.py
	$(PY) benchmarks/bench_monitor.py

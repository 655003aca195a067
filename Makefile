# Two entry points, each doing all set-up on a fresh machine:
#   make demo   install everything, then run the pipeline on built-in data
#   make test   install everything, then run the tests
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.gcdts-installed
DEMO_OUT ?= demo_out
BENCH_OUT ?= bench_out
# Every release pinned (a pip freeze of a working install): the same versions on a fresh
# machine next month, so the byte-identical outputs the tests check hold there too.
CONSTRAINTS := constraints.txt

.PHONY: demo test install bench clean

install: $(STAMP)

$(STAMP): pyproject.toml $(CONSTRAINTS)
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "Python 3.11 is required (bpy 5.0.1)")'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) --upgrade pip
	# torch first and pinned: the CPU wheel (any other torch spec pulls a multi-GB CUDA build).
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) torch==2.13.0
	$(PY) -m pip install --quiet -c $(CONSTRAINTS) -e '.[all]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/gcdts demo --out $(DEMO_OUT)

test: $(STAMP)
	$(PY) -m pytest -q --durations=20

# Every benchmark with the arguments docs/benchmarks.md quotes (hours on 2 cores: the drape
# fidelity and the Cycles renders dominate). bench_qa_real renders the 5 GCD samples once per
# lighting template into $(BENCH_OUT)/qa_real (resumable); bench_train trains on one of those.
# tests/test_tooling.py checks that every tools/bench_*.py is here and its arguments parse.
bench: $(STAMP)
	$(PY) tools/bench_patterns.py --repeat 3
	$(PY) tools/bench_bodies.py
	$(PY) tools/bench_annotate.py
	$(PY) tools/bench_qa.py --n 1000 --small 250
	$(PY) tools/bench_qa_real.py --out $(BENCH_OUT)/qa_real
	$(PY) tools/bench_render.py --resolution 518 --views 4 --memory 50 --memory-resolution 128
	$(PY) tools/bench_drape.py fidelity --solver newton
	$(PY) tools/bench_train.py --data $(BENCH_OUT)/qa_real/studio
	$(PY) tools/bench_seam_cue.py --out $(BENCH_OUT)/seam_cue --n-builtin 20 --decompose
	$(PY) tools/bench_reliability.py --out $(BENCH_OUT)/reliability --kills 2

clean:
	rm -rf $(VENV) $(DEMO_OUT) $(BENCH_OUT) .pytest_cache

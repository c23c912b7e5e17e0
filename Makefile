# The two commands: `make demo` and `make test`. Both set up .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.demograsp-installed
PYTEST_ARGS ?=
# the default suite runs in this many pytest-xdist workers (0: in this process, one test at a time)
PYTEST_WORKERS ?= 2

.PHONY: demo lint test test-slow bench segmenter clean-venv

$(STAMP): pyproject.toml scripts/bootstrap.sh
	bash scripts/bootstrap.sh $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/demograsp demo

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

test: lint
	$(PY) -m pytest -m "not slow" -n $(PYTEST_WORKERS) $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(PY) -m pytest -m "slow" $(PYTEST_ARGS)

bench: $(STAMP)
	$(PY) benchmarks/sim_bench.py
	$(PY) benchmarks/library_bench.py

# the shipped segmenter (teacher/weights/segmenter.*): a first training on the seed-0 data, a
# second from its weights on the seed-1 data (both with one look), a third from those on the seed-2
# data that also learns the close look at the object (docs/segmentation.md); about 3 h on 2 CPU cores
segmenter: $(STAMP)
	$(VENV)/bin/demograsp teacher train-segmenter --seed 0 --no-close-look --out build/segmenter-seed0
	$(VENV)/bin/demograsp teacher train-segmenter --seed 1 --init build/segmenter-seed0/segmenter.pt --learning-rate 0.002 --out build/segmenter-seed1
	$(VENV)/bin/demograsp teacher train-segmenter --seed 2 --init build/segmenter-seed1/segmenter.pt --learning-rate 0.002 --close-look

clean-venv:
	rm -rf $(VENV)

# Thin wrappers: every target says exactly what it runs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEBIAN_PACKAGES := postgresql chromium fonts-dejavu-core texlive-latex-base texlive-latex-recommended

.PHONY: run test test-fast bench reproduce lint format system-deps venv study-day-shots

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

## Debian packages the tests need (PostgreSQL server, Chromium); installed only as root and only when missing.
system-deps:
	@if [ "$$(id -u)" = 0 ]; then \
	  missing=""; for p in $(DEBIAN_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	  if [ -n "$$missing" ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  fi; \
	else echo "not root: assuming Debian packages $(DEBIAN_PACKAGES) are installed"; fi

run: $(STAMP)
	$(BIN)/hcsf db upgrade
	$(BIN)/hcsf serve --demo

test: $(STAMP) system-deps
	$(BIN)/python -m pytest; rc=$$?; if [ $$rc = 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

## The fast lane: every test not marked slow (a few minutes); `make test` runs them all.
test-fast: $(STAMP) system-deps
	$(BIN)/python -m pytest -m "not slow"; rc=$$?; if [ $$rc = 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

## Every benchmark script in tests/bench (or one: make bench BENCH=sim runs tests/bench/bench_sim.py).
BENCH ?= *
bench: $(STAMP)
	for f in tests/bench/bench_$(BENCH).py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

## docs/study-day.md's images from the browser tests' screenshots (run those tests first).
study-day-shots: $(STAMP)
	$(BIN)/python -m tests.web.study_day_shots

## Rerun every deterministic closed-loop figure quoted in docs/ (docs/reproduce.toml) and compare
## with its block: make reproduce ONLY=filters-seed0 runs one, WRITE=1 regenerates the blocks.
reproduce: $(STAMP)
	$(BIN)/python tests/bench/reproduce.py $(if $(ONLY),--only $(ONLY)) $(if $(WRITE),--write)

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

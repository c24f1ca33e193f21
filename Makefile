# Set-up is `make demo` or `make test`: each creates .venv and installs the project into it.
# `make docs` adds the docs extra on top (its own stamp, so `make test` stays lean).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: demo test test-all lint docs bench bench-ci clean system-libs

$(STAMP): pyproject.toml | system-libs
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

# Ecos (ecospy, a dev extra) loads the system's libtbb.so.12: Debian's libtbb12, installed
# here when it is missing and we are root with apt-get; otherwise one line says why the Ecos
# tests will skip. Order-only above, so it is checked on every run without reinstalling.
system-libs:
	@if ldconfig -p 2>/dev/null | grep -q 'libtbb\.so\.12 '; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		{ apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libtbb12 \
		  >/dev/null; } || echo "could not install libtbb12: the Ecos tests will skip"; \
	else echo "libtbb.so.12 missing and not root (or no apt-get): the Ecos tests will skip"; fi

$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e ".[dev,docs]"
	touch $(DOCS_STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/hemofmu demo --out out

test: $(STAMP)
	$(BIN)/ruff check .
	MPLBACKEND=Agg $(BIN)/pytest -q -n auto -m "not slow"

test-all: $(STAMP)
	$(BIN)/ruff check .
	MPLBACKEND=Agg $(BIN)/pytest -q -n auto

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir build/site

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_speed.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_equal_accuracy.py --out benchmarks/results

bench-ci: $(STAMP)
	$(BIN)/python benchmarks/bench_counters.py --baseline benchmarks/baseline.json --out benchmarks/results

clean:
	rm -rf $(VENV) out build

# EXT_scml: the two entry points are `make demo` and `make test`.
# Both bootstrap .venv (Python, pinned by constraints.txt) and node_modules
# (the Khronos glTF-Validator, pinned by package-lock.json) when missing or stale.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PY_STAMP := $(VENV)/.installed
NODE_STAMP := node_modules/.installed
VIEWER_STAMP := viewer/node_modules/.installed
# The headless browser of the browser tests: Debian's chromium package (nothing is downloaded from elsewhere).
BROWSER := /usr/bin/chromium
PYTEST_ARGS ?=
# Every evidence and benchmark target leaves its JSON where the docs cite it (bench/results/ is for ad hoc runs);
# the benchmark targets then redraw their charts and the pages.
EVIDENCE := docs/evidence
BENCH_PAGES := $(BIN)/python tools/evidence_pages.py --bench-charts

.PHONY: setup demo test docs examples generated evidence evidence-quick evidence-encode bench-viewer bench-pyramid bench-batch clean

$(PY_STAMP): constraints.txt requirements-dev.txt reference/pyproject.toml validator/pyproject.toml conformance/pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt \
		-e ./reference -e ./validator -e ./conformance -r requirements-dev.txt
	@touch $@

$(NODE_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	@touch $@

$(VIEWER_STAMP): viewer/package.json viewer/package-lock.json
	cd viewer && npm ci --no-audit --no-fund --loglevel=error
	@touch $@

# apt-get needs root (CI and these machines run as root); elsewhere install Debian's chromium by hand.
$(BROWSER):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium

setup: $(PY_STAMP) $(NODE_STAMP) $(VIEWER_STAMP) $(BROWSER)

demo: $(PY_STAMP) $(NODE_STAMP) $(VIEWER_STAMP)
	$(BIN)/scml demo

# pytest exits 5 when it collects no test: that is a failure here, never hidden.
test: setup
	$(BIN)/python -m pytest -n 2 $(PYTEST_ARGS)

docs: $(PY_STAMP) $(VIEWER_STAMP)
	$(BIN)/mkdocs build --strict --site-dir build/site

# Regenerate every committed generated file (the tests fail when one is stale).
generated: $(PY_STAMP)
	$(BIN)/python tools/schema_docs.py
	$(BIN)/python tools/requirements_index.py
	$(BIN)/python tools/requirements_page.py
	$(BIN)/python tools/make_examples.py
	$(BIN)/python tools/examples_page.py
	$(BIN)/python -m scml_validator.docs
	$(BIN)/python conformance/tools/build_cases.py

# Re-measure the evidence pages of the docs (the full run; results depend on the machine).
evidence: $(PY_STAMP)
	$(BIN)/scml bench -o $(EVIDENCE)
	$(BIN)/python bench/realrti.py --out $(EVIDENCE)
	$(BIN)/python tools/evidence_pages.py

# The same in about a minute, with fewer settings and scenes.
evidence-quick: $(PY_STAMP)
	$(BIN)/scml bench --quick -o $(EVIDENCE)
	$(BIN)/python bench/realrti.py --quick --out $(EVIDENCE)
	$(BIN)/python tools/evidence_pages.py

# Open the benchmark files in headless Chromium: first frame, exact frame, relight speed (viewer_load.json).
bench-viewer: setup
	$(BIN)/python bench/viewer_load.py --output $(EVIDENCE)/viewer_load.json
	$(BENCH_PAGES)

# The 16 000 x 16 000 x 16-light pyramid encode against its decode floor (tens of minutes; the capture and the
# 3.8 GB output stay in build/pyramid_bench), then the viewer's first frames of that file and of a generated
# 8192 x 6144 pyramid (pyramid_speed.json, viewer_pyramid_16k.json, viewer_pyramid.json).
bench-pyramid: setup
	$(BIN)/python bench/pyramid_speed.py --output $(EVIDENCE)/pyramid_speed.json
	$(BIN)/python bench/viewer_pyramid.py --file build/pyramid_bench/out/bench.gltf --output $(EVIDENCE)/viewer_pyramid_16k.json
	$(BIN)/python bench/viewer_pyramid.py --output $(EVIDENCE)/viewer_pyramid.json
	$(BENCH_PAGES)

# scml batch on 100 small PTM files against a loop of scml import (a few minutes), then the pages.
bench-batch: $(PY_STAMP)
	$(BIN)/python bench/batch_speed.py --output $(EVIDENCE)/batch_speed.json
	$(BENCH_PAGES)

# Time the whole scml encode against the decode floor on the 8 MP x 60 stack (several minutes), then the pages.
evidence-encode: $(PY_STAMP)
	$(BIN)/python bench/encode_speed.py --output $(EVIDENCE)/encode_speed.json
	$(BIN)/python bench/encode_speed.py --relight --output $(EVIDENCE)/encode_vs_relight.json
	$(BENCH_PAGES)

clean:
	rm -rf build .pytest_cache

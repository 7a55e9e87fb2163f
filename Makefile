# graspplan: `make demo` runs the main job, `make test` runs the tests. Each creates .venv itself.
# Another interpreter in its own venv: make test PYTHON=python3.10 VENV=.venv310
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)

.PHONY: demo test pytest lint bench models clean venv browser docs

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,bench,docs]"
	rm -f $(VENV)/.installed-*
	touch $@

demo: $(STAMP)
	$(VENV)/bin/graspplan demo

# ruff (with pydocstyle, numpy convention) and mypy (its configuration is in pyproject.toml)
lint: $(STAMP)
	$(PY) -m ruff check graspplan tests benchmarks $(wildcard examples)
	$(PY) -m mypy

# The reference (docs/, Sphinx): warnings are errors, cross-references checked (nitpicky), read
# afresh each time (-E: the module tables are generated, a new module must reach them);
# the HTML is in docs/_build/html.
docs: $(STAMP)
	$(PY) -m sphinx -E -W --keep-going -n -q -b html docs docs/_build/html

# The browser test drives Debian's chromium through playwright (no browser download). `make test`
# installs nothing: without chromium that test is skipped, saying how to install it (CI, with
# GRASPPLAN_REQUIRE_DATA=1, fails instead; .ci/run runs `make browser` first when it is root).
browser:
	@if command -v chromium >/dev/null 2>&1; then echo "chromium: $$(command -v chromium)"; \
	elif [ "$$(id -u)" = 0 ]; then \
	  echo "installing Debian chromium for the browser test"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	else echo "chromium is missing: sudo apt-get install chromium (then make test)"; exit 1; fi

test: $(STAMP) lint docs
	$(PY) -m pytest -q

# the tests alone (.ci/run's second interpreter)
pytest: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/learn.py
	$(PY) benchmarks/kappa_approx.py
	$(PY) benchmarks/ik.py
	$(PY) benchmarks/controller.py
	$(PY) benchmarks/collision.py
	$(PY) benchmarks/selector.py
	$(PY) benchmarks/reachability.py
	$(PY) benchmarks/planning.py
	$(PY) benchmarks/serve.py
	$(PY) benchmarks/acronym.py
	$(PY) benchmarks/sizes.py

models: $(STAMP)
	$(PY) -m graspplan.tools.make_models

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

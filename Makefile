# Two commands do all the set-up: `make demo` (environment, quick matrix, report) and `make test`.

PYTHON ?= python3.11
VENV := .venv
# Reinstall only when the dependencies change; the stamp makes `make venv` idempotent.
STAMP := $(VENV)/.installed

.PHONY: venv demo test

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -e '.[dev,dask]'
	touch $(STAMP)

# The report is built even when some jobs failed (it shows missing cells); the run's exit code is kept.
demo: venv
	$(VENV)/bin/trustmarl run experiments/quick.yaml --jobs 2; status=$$?; \
	$(VENV)/bin/trustmarl report results/quick && exit $$status

test: venv
	$(VENV)/bin/pytest -q

# demcal: everything a fresh machine needs, then the job.
#   make demo   run a paper example study end to end in quick mode (mussel-shell bending, YADE) and its report
#   make test   run the whole test suite (real solvers, tiny specimens)
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
DEMCAL := $(BIN)/demcal
WORKERS ?= auto

.PHONY: setup solvers venv demo test clean

setup: solvers venv

solvers:
	@PYTHON=$(PYTHON) bash scripts/install-solvers.sh

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,dask]'
	@touch $@

DEMO ?= studies/mussel-shell/quick

demo: setup
	$(DEMCAL) validate $(DEMO)
	$(DEMCAL) calibrate $(DEMO)
	$(DEMCAL) report $(DEMO)

test: setup
	$(BIN)/pytest -n $(WORKERS) --durations=15

clean:
	rm -rf $(VENV) studies/*/runs studies/*/rendered studies/*/*/runs studies/*/*/report

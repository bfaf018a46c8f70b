# Two entry points for a fresh clone: `make reproduce` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test test-all bench docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[musculo]'
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,musculo]'
	touch $@ $(VENV)/.installed

reproduce: $(VENV)/.installed
	$(BIN)/aan reproduce --out $(OUT)

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

test-all: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -m ''

docs: reproduce
	$(BIN)/python -m aan.report.publish $(OUT) docs

bench: $(VENV)/.installed
	$(BIN)/aan bench

clean:
	rm -rf $(VENV) $(OUT)

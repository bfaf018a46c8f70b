# Two entry points for a fresh clone: `make reproduce` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test test-all bench docs clean mutants mutants-report

$(BIN)/python:
	@echo ">> creating the virtual environment $(VENV) with $(PYTHON)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	@echo ">> installing aan and its dependencies (numpy, scipy, numba, mujoco, myo-sim, ...) into $(VENV);"
	@echo "   the first time this downloads and takes a few minutes"
	$(BIN)/python -m pip install --quiet -e '.[musculo]'
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,musculo]'
	touch $@ $(VENV)/.installed

reproduce: $(VENV)/.installed
	@echo ">> running every scenario of Cao 2021, Han 2023 and Xu 2023 into $(OUT)/ (about 3-5 minutes;"
	@echo "   numba compiles the simulation kernels on first use)"
	$(BIN)/aan reproduce --out $(OUT)
	@echo ">> report: $(OUT)/report.md (metrics.json, timing.json, figures and Parquet tables beside it)"

# the suite on two workers (numba compiles single-threaded), then the real-time tests alone (wall-clock deadlines)
test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m 'not slow and not realtime' --durations=25
	$(BIN)/python -m pytest -q -m 'realtime and not slow' --durations=5

test-all: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -m ''

docs: reproduce
	$(BIN)/python -m aan.report.publish $(OUT) docs

# Mutation testing (issue 15; not part of `make test`): resumable cosmic-ray sessions in
# mutation/sessions/, report in docs/mutation.md. `make mutants MODULE=src/aan/controllers/pehlivan2016.py`
# runs one module; MUTANTS_ARGS passes more options (e.g. --jobs 2 --budget-minutes 60, --rerun-survivors).
mutants: $(VENV)/.installed-test
	$(BIN)/python mutation/run.py run $(if $(MODULE),--module $(MODULE)) $(MUTANTS_ARGS)

mutants-report: $(VENV)/.installed-test
	$(BIN)/python mutation/run.py report

bench: $(VENV)/.installed
	$(BIN)/aan bench

clean:
	rm -rf $(VENV) $(OUT)

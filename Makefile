# adrl — every target runs inside the project's own virtual environment (.venv).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
export OMP_NUM_THREADS ?= 1

.PHONY: install demo test test-slow lint bench report dashboard sweep sync-data clean atlas atlas-page

$(BIN)/adrl: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch is pinned to the CPU wheel (2.13.0); never let a resolver pull a CUDA build.
	$(BIN)/pip install -q -e '.[dev,dashboard]'
	@touch $@

install: $(BIN)/adrl ## create .venv and install adrl with its dev tools

demo: install ## train one tiny delayed agent (tabular AD-QL on the trade-off toy, Δ=5, Δτ=3; seconds)
	$(BIN)/adrl train --algo ad-ql --env toy-tradeoff --delay 5 --aux-delay 3 --steps 20000 \
	    --eval-interval 5000 --eval-episodes 5 --seed 0 --out runs/demo

test: install ## the default test suite (unit + smoke; CI runs this)
	$(BIN)/python -m pytest -q

test-fast: install ## the inner loop: unit tests only (pytest -m unit; under a minute)
	$(BIN)/python -m pytest -q -m unit

test-slow: install ## learning checks (minutes)
	$(BIN)/python -m pytest -q -m slow

lint: install ## ruff + mypy on adrl/
	$(BIN)/ruff check adrl tests
	$(BIN)/mypy adrl

bench: install ## speed and memory benchmarks (figures printed, targets checked)
	$(BIN)/python benchmarks/run.py

report: install sync-data ## write SWEEP/report (tables, plots, index.html): make report SWEEP=runs/sweeps/NAME
	@test -n "$(SWEEP)" || { echo "usage: make report SWEEP=<sweep dir>"; exit 2; }
	$(BIN)/adrl report $(SWEEP)

# The package ships copies of sweeps/*.yaml and dashboards/* as package data (a wheel install
# needs them). The top-level files are the ones to edit; this copies them into adrl/data/, and
# tests/test_package_data.py fails until it has been run. `sweep` and `report` sync first, so
# an edited spec or template is what they use.
DATA_SOURCES := $(wildcard sweeps/*.yaml dashboards/*.html dashboards/*.css)
DATA_COPIES := $(addprefix adrl/data/,$(DATA_SOURCES))

adrl/data/%: %
	@mkdir -p $(@D)
	cp $< $@

sync-data: $(DATA_COPIES) ## copy sweeps/*.yaml and dashboards/* into the package (adrl/data/)

PORT ?= 8080
dashboard: install ## optuna-dashboard on SWEEP's Optuna journal (localhost:$(PORT))
	@test -n "$(SWEEP)" || { echo "usage: make dashboard SWEEP=<sweep dir> [PORT=8080]"; exit 2; }
	@# The journal's location comes from adrl.report.dashboard, the one place that knows it.
	journal=$$($(BIN)/python -m adrl.report.dashboard $(SWEEP)) && \
	    $(BIN)/optuna-dashboard --host 127.0.0.1 --port $(PORT) \
	    --storage-class JournalFileStorage "$$journal"

PROFILE ?= quick
# With neither ENV nor SPEC, `make sweep` runs the small default: sweeps/toy.yaml (AD-QL on
# toy-tradeoff, Δ=5, Δτ ∈ 0..4), whose exact answer (Δτ ≥ 3) the tabular solver knows.
sweep: install sync-data ## find Δτ_best: make sweep [ENV=Ant-v4 DELAY=50] [NOISE= ALGO= AUX_DELAYS= SEEDS= PROFILE=quick WORKERS= SPEC=]
	$(BIN)/adrl sweep --profile $(PROFILE) $(if $(ENV)$(SPEC),,--spec toy) \
	    $(if $(SPEC),--spec $(SPEC)) $(if $(ENV),--env $(ENV)) $(if $(DELAY),--delay $(DELAY)) \
	    $(if $(NOISE),--noise $(NOISE)) $(if $(ALGO),--algo $(ALGO)) \
	    $(if $(AUX_DELAYS),--aux-delays $(AUX_DELAYS)) $(if $(SEEDS),--seeds $(SEEDS)) \
	    $(if $(WORKERS),--workers $(WORKERS))

clean:
	rm -rf $(VENV) runs .mypy_cache .ruff_cache

readme-figure: install sync-data ## redraw README's figure (docs/img/toy-curves.png) from a toy quick sweep: make readme-figure [SWEEP=dir]
	$(BIN)/python benchmarks/readme_figure.py $(SWEEP)

# The atlas (docs/atlas.md): the sweeps of atlas/cells.yaml, one at a time, each into
# atlas/sweeps/<cell>/; a finished cell trains nothing. Never part of `make test`.
atlas: install sync-data ## run or resume every atlas cell, then write docs/atlas.md: make atlas [WORKERS=1]
	$(BIN)/python benchmarks/atlas.py run --workers $(or $(WORKERS),1)
	$(BIN)/python benchmarks/atlas.py page

atlas-page: install ## write docs/atlas.md and docs/img/atlas-*.png from the stored atlas results
	$(BIN)/python benchmarks/atlas.py page

# stochveh — the two Quick-start commands: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
STUDY  ?= examples/quarter_car_rough_road.toml
OUT    ?= studies

.PHONY: run test install bytecode bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

# Reinstall when pyproject.toml changes; editable so the tree under src/ is what runs.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The package's bytecode, written even where PYTHONDONTWRITEBYTECODE is set (an editable install
# is not compiled by pip): without it every command compiles its modules again (about 0.1 s).
bytecode: $(STAMP)
	$(PY) -m compileall -q src > /dev/null

run: bytecode
	$(VENV)/bin/stochveh run $(STUDY)

test: bytecode
	$(PY) -m pytest -q -p no:cacheprovider

bench: bytecode
	for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(OUT) .pytest_cache build src/*.egg-info

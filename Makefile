# Two commands do everything on a fresh machine (Python >= 3.11, nothing installed):
#   make demo   - set up .venv and dry-run the demo mission (report in out/demo/)
#   make test   - set up .venv, check imports (import-linter), style (ruff), types (mypy), run the tests
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
PLUGINS := plugins/nkauto_builtin plugins/nkauto_sim plugins/nkauto_standins plugins/nkauto_planning plugins/nkauto_vision plugins/nkauto_terrain
STAMP  := $(VENV)/.installed

.PHONY: demo test ring bench clean

$(STAMP): pyproject.toml $(addsuffix /pyproject.toml,$(PLUGINS))
	$(PYTHON) -c 'import sys; sys.exit("nkauto needs Python >= 3.11") if sys.version_info < (3, 11) else None'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]' $(addprefix -e ,$(PLUGINS))
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/nkauto validate missions/demo.yaml
	$(BIN)/nkauto render missions/demo.yaml -o out/demo/tree.txt
	$(BIN)/nkauto dry-run missions/demo.yaml --seed 7 --report out/demo

test: $(STAMP)
	$(BIN)/lint-imports --no-logo
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest

ring: $(STAMP)
	$(BIN)/nkauto dry-run missions/ring_survey.yaml --seed 3 --report out/ring

bench: $(STAMP)
	$(BIN)/nkauto bench sim --seed 0

clean:
	rm -rf $(VENV) out .pytest_cache

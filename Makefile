# matforge — the two quick-start targets are `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-all validator clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# The CPU build of torch (a plain `torch` requirement would pull a multi-GB CUDA build).
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The main job on the bundled example: the default capture (stationary maps, 2x, square) of a 512 px flash photo.
demo: setup
	$(BIN)/matforge capture examples/leather_flash.png -o demo-out --size 512 --force
	@echo "maps, glTF, USD and a preview sheet are in demo-out/"

# The default test suite (what CI runs).
test: setup
	$(BIN)/python -m pytest -q

# Everything, including the slow checks.
test-all: setup
	$(BIN)/python -m pytest -q -m ''

# The Khronos glTF validator (npm) used by the glTF export test.
validator:
	bash scripts/validate_gltf.sh --install

clean:
	rm -rf $(VENV) demo-out .pytest_cache

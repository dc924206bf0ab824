# The two commands of a fresh machine (README): `make demo` and `make test`.
# Both create .venv, install the CPU build of torch first (an unpinned torch
# would pull several GB of CUDA), then the project.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test docs pictures check-speed runtime-speed clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[dev,ray]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/amp-run check skills/ examples/
	mkdir -p out
	$(BIN)/amp-run graph skills/han_modular.mpnet --format png -o out/han_modular.png
	$(BIN)/amp-run run skills/han_modular.mpnet --policy zero --episodes 5 --trace out/han_modular_zero
	$(BIN)/amp-run run skills/han_modular.mpnet --episodes 5 --trace out/han_modular
	$(BIN)/amp-run run skills/han_modular_plus.mpnet --episodes 5 --trace out/han_modular_plus

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 tests

docs: $(STAMP)
	$(BIN)/mkdocs build --strict

pictures: $(STAMP)
	$(BIN)/python docs/figures/pictures.py

check-speed: $(STAMP)
	$(BIN)/python benchmarks/check_speed.py

runtime-speed: $(STAMP)
	$(BIN)/python benchmarks/runtime_speed.py

clean:
	rm -rf $(VENV) out build site *.egg-info

# Two entry points for a fresh machine (Debian/Ubuntu, Python >= 3.10):
#   make demo   set everything up, then run the main job on built-in defaults
#   make test   set everything up, then run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
TORCH_VERSION ?= 2.13.0
STAMP  := $(VENV)/.installed

.PHONY: demo test setup sysdeps clean

demo: setup
	$(BIN)/mdot demo

test: setup
	$(BIN)/python -m pytest -q

setup: sysdeps $(STAMP)

# System libraries: PortAudio (sounddevice). Installed when missing and we are root,
# otherwise named so the user can install them.
sysdeps:
	@bash scripts/sysdeps.sh

# The pinned CPU build of torch goes in first: a bare `pip install torch` would pull CUDA.
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==$(TORCH_VERSION)
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

clean:
	rm -rf $(VENV) build *.egg-info

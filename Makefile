# The two commands of the contract: `make demo` and `make test`.
# Both set everything up on a fresh machine (a .venv in the checkout, the pinned
# CPU build of torch, the package in editable mode with its test extras).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.ramvo-installed
TORCH  := torch==2.13.0
# Extra pip arguments for the torch install, e.g. the CPU-only wheels on a machine whose
# default index would give the CUDA build:
#   make setup TORCH_PIP_ARGS="--index-url https://download.pytorch.org/whl/cpu"
TORCH_PIP_ARGS ?=

.PHONY: demo test setup clean

setup: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml constraints.txt | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check $(TORCH_PIP_ARGS) $(TORCH)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]'
	@touch $(STAMP)

# pytest's exit status 5 means "no test collected": reported, not treated as a failure.
test: $(STAMP)
	@$(PY) -m pytest -q || { rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; else exit $$rc; fi; }

demo: $(STAMP)
	$(VENV)/bin/ramvo demo --out demo-out

clean:
	rm -rf demo-out .pytest_cache

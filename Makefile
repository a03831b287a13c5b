# The two commands of the contract: `make demo` and `make test`.
# Both set everything up on a fresh machine (a .venv in the checkout, the pinned
# CPU build of torch, the package in editable mode; `make test` adds the test extras).

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.ramvo-installed
TEST_STAMP := $(VENV)/.ramvo-test-installed
TORCH  := torch==2.13.0
# --no-compile: pip byte-compiles every installed module on one core (torch alone costs
# about half a minute); Python compiles the few hundred a run imports when it needs them
PIP    := $(PY) -m pip install --quiet --disable-pip-version-check --no-compile
# Extra pip arguments for the torch install, e.g. the CPU-only wheels on a machine whose
# default index would give the CUDA build:
#   make setup TORCH_PIP_ARGS="--index-url https://download.pytorch.org/whl/cpu"
TORCH_PIP_ARGS ?=
# Test processes (pytest-xdist; each test module runs whole in one of them, on one thread):
# "auto" is one a CPU core
TEST_WORKERS ?= auto

.PHONY: demo test setup clean

setup: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml constraints.txt | $(PY)
	$(PIP) $(TORCH_PIP_ARGS) $(TORCH)
	$(PIP) -c constraints.txt -e .
	@touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(PIP) -c constraints.txt -e '.[test]'
	@touch $(TEST_STAMP)

# pytest's exit status 5 means "no test collected": reported, not treated as a failure.
test: $(TEST_STAMP)
	@$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 || { rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; else exit $$rc; fi; }

demo: $(STAMP)
	$(VENV)/bin/ramvo demo --out demo-out

clean:
	rm -rf demo-out .pytest_cache

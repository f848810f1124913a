# The two commands of the README. Both bootstrap .venv from pyproject.toml when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: test demo lint chromium

# The compiled kernels are built in place by the editable install, so their sources count too.
KERNELS := setup.py $(wildcard blind_engine/*/*.cpp blind_engine/*/*.hpp)

$(BIN)/blind: pyproject.toml $(KERNELS)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(BIN)/blind

lint: $(BIN)/blind
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The browser tests (marked browser) drive Debian's chromium through Playwright; CI and developers
# are root, so it is installed here when it is missing.
chromium:
	command -v chromium >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }

# pytest exits 5 when it collects no test; that must fail, so the exit code is passed through.
test: lint chromium
	$(BIN)/python -m pytest

demo: $(BIN)/blind
	$(BIN)/blind demo

# The whole set-up on a fresh machine is `make demo` or `make test`.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

export MUJOCO_GL ?= egl
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: demo test lint format bench golden clean system-deps

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Reinstall when the dependency set changes.
$(STAMP): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev,cluster,viewer]"
	touch $(STAMP)

# Offscreen rendering needs an EGL/Mesa library from Debian; the browser tests drive
# Debian's Chromium (playwright's own browser download needs the internet).
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL.so.1'; then \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1 libgles2 libegl-mesa0 >/dev/null) \
	  || echo "warning: could not install EGL libraries; rendering will be skipped"; \
	fi
	@if [ ! -x /usr/bin/chromium ]; then \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "warning: could not install chromium; the browser tests will fail"; \
	fi

install: $(STAMP) system-deps

demo: install
	$(BIN)/vfix demo

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: install
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# Two workers (the CI machine's cores), one test file each at a time: a file's
# module-scoped fixtures are built once. With the numba cache warm, 7.5 min against 13 in
# one process; from a fresh clone both compile the kernels first: 12.7 min, as one.
PYTEST_WORKERS ?= 2
test: lint
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile

bench: install
	$(BIN)/vfix bench distance --json comparisons/results/bench/distance.json
	$(BIN)/vfix bench controller --profile --json comparisons/results/bench/controller.json
	$(BIN)/vfix bench episode --json comparisons/results/bench/episode.json

clean:
	rm -rf $(VENV) .pytest_cache build src/*.egg-info

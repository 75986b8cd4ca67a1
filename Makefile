# Two commands for users: `make demo` and `make test`. Both install .venv exactly from uv.lock (uv sync --locked),
# so every machine runs what CI tested. uv itself is installed first, pinned, into .uv/ from the package registry.
PYTHON      ?= $(shell command -v python3.11 || command -v python3)
UV_VERSION  := 0.13.15
UV_HOME     := .uv
UV          := $(UV_HOME)/bin/uv
VENV        := .venv
LATEST_VENV := .venv-latest
# The MediaPipe tracker's own environment (numpy < 2, protobuf < 5: it cannot share .venv; docs/skeleton.md),
# installed exactly from its hash-checked lock, with a bound on the time the download may take.
TRACKER_VENV := .venv-tracker
TRACKER_ENV  := drivers/mediapipe/env
TRACKER_INSTALL_TIMEOUT_S ?= 900
DEMO_ARGS   ?=
export UV_PYTHON := $(PYTHON)
export UV_PYTHON_DOWNLOADS := never
export UV_PROJECT_ENVIRONMENT := $(VENV)

.PHONY: demo test check lint typecheck imports pytest faults reliability test-latest lock bench sync clean tracker-env tracker-lock

$(UV):
	@test -x $(UV_HOME)/bin/python || $(PYTHON) -m venv $(UV_HOME)
	@$(UV_HOME)/bin/python -m pip install -q --disable-pip-version-check "uv==$(UV_VERSION)"

# Every extra and the dev tools, exactly as locked; a lock that no longer matches pyproject.toml is an error.
sync: $(UV)
	@$(UV) sync -q --locked --all-extras

demo: sync
	$(VENV)/bin/teleimpedance demo $(DEMO_ARGS)

test: check pytest

# Static checks (what CI runs before the tests): lint, format, types, layer contracts.
check: lint typecheck imports

lint: sync
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# mypy cannot follow setuptools' editable import hook (teleimpedance.<folder> -> <folder>): it reads the sources
# through links that give them their installed names (mypy_path in pyproject.toml; build/ is git-ignored).
# PACKAGE_ROOTS are setup.py's ROOTS.
TYPECHECK_PATH := build/typecheck/teleimpedance
PACKAGE_ROOTS  := runtime drivers hal_sim tasks

typecheck: sync
	@mkdir -p $(TYPECHECK_PATH)
	@for root in $(PACKAGE_ROOTS); do ln -sfn ../../../$$root $(TYPECHECK_PATH)/$$root; done
	$(VENV)/bin/mypy

imports: sync
	$(VENV)/bin/lint-imports

# TELEIMPEDANCE_TRACKER_REQUIRED: the tracker tests fail (instead of skipping) if .venv-tracker is missing.
pytest: sync tracker-env
	TELEIMPEDANCE_TRACKER_REQUIRED=1 $(VENV)/bin/python -m pytest -q

# The tracker environment: made on demand from its lock (hashes required), remade when the lock changes.
tracker-env: $(TRACKER_VENV)/.installed

$(TRACKER_VENV)/.installed: $(TRACKER_ENV)/requirements.lock | $(UV)
	@$(UV) venv -q --allow-existing --python $(PYTHON) $(TRACKER_VENV)
	@timeout $(TRACKER_INSTALL_TIMEOUT_S) $(UV) pip sync -q --require-hashes --python $(TRACKER_VENV)/bin/python \
		$(TRACKER_ENV)/requirements.lock || { echo "make tracker-env: installing $(TRACKER_ENV)/requirements.lock \
		into $(TRACKER_VENV) failed or took longer than $(TRACKER_INSTALL_TIMEOUT_S) s"; exit 1; }
	@touch $@

# Re-resolve the tracker's lock from requirements.in and overrides.txt (Linux x86-64, the interpreter's Python).
tracker-lock: $(UV)
	$(UV) pip compile -q $(TRACKER_ENV)/requirements.in --override $(TRACKER_ENV)/overrides.txt --generate-hashes \
		--python-version 3.11 --python-platform x86_64-manylinux_2_28 -o $(TRACKER_ENV)/requirements.lock

# The fault-injection suite alone (issue #11; `make test` runs it too, it lives in tests/faults).
faults: sync
	$(VENV)/bin/python -m pytest -q tests/faults

# The same suite and the unit tests of its fixes, each recording what it measured; then the table of
# docs/reliability.md from those figures.
reliability: sync
	@mkdir -p runs && rm -f runs/reliability.jsonl
	TELEIMPEDANCE_RELIABILITY_OUT=runs/reliability.jsonl $(VENV)/bin/python -m pytest -q tests/faults tests/runtime
	$(VENV)/bin/python benchmarks/reliability_table.py runs/reliability.jsonl

# The suite against the newest versions pyproject.toml allows (not the lock): drift found on purpose.
test-latest: $(UV)
	@$(UV) venv -q --allow-existing $(LATEST_VENV)
	$(UV) pip install -q --python $(LATEST_VENV)/bin/python --refresh --upgrade -e '.[test]'
	@$(LATEST_VENV)/bin/python -c "import importlib.metadata as m; print('resolved:', ', '.join(f'{p} {m.version(p)}' for p in ('numpy', 'scipy', 'mujoco', 'eclipse-zenoh', 'pydantic')))"
	$(LATEST_VENV)/bin/python -m pytest -q

# Re-resolve uv.lock to the newest versions pyproject.toml allows; commit the result after `make test` passes.
lock: $(UV)
	$(UV) lock --upgrade

bench: sync
	$(VENV)/bin/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(LATEST_VENV) $(TRACKER_VENV) $(UV_HOME) build *.egg-info

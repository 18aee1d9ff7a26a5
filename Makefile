# keyclone: every install step lives here, so a fresh clone needs only `make demo` / `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench camera test-camera clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/keyclone demo --out demo-out/

# Lint (ruff: the rules in pyproject.toml, and the formatter's check) and the import contracts.
lint: $(STAMP)
	$(BIN)/ruff check src tests scripts
	$(BIN)/ruff format --check src tests scripts

# The full suite, lint first; the camera tests also run in .venv-camera when `make camera` made it.
test: lint
	$(BIN)/python -m pytest -q
	@if [ -f $(CAMERA_STAMP) ]; then $(MAKE) --no-print-directory test-camera; \
	 else echo "camera tests ran in .venv only (skipped there); run 'make camera' to run them with MediaPipe"; fi

bench: $(STAMP)
	$(BIN)/keyclone bench keyposes
	$(BIN)/keyclone bench library --actions 450000
	$(BIN)/keyclone bench link

# Live camera extra (issue 7): mediapipe 0.10.21 ships its pose model but pins numpy<2,
# so it lives in its own venv. keyclone goes in with --no-deps; its other dependencies
# come from pyproject.toml with numpy>=2 replaced by numpy<2. pyrealsense2 comes too; it
# imports only where libusb-1.0-0 is installed (apt), else its tests skip.
CAMERA_VENV  ?= .venv-camera
CAMERA_BIN   := $(CAMERA_VENV)/bin
CAMERA_STAMP := $(CAMERA_VENV)/.installed

$(CAMERA_STAMP): pyproject.toml
	$(PYTHON) -m venv $(CAMERA_VENV)
	$(CAMERA_BIN)/pip install --quiet --upgrade pip
	$(CAMERA_BIN)/python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
	  deps = [d for d in p['dependencies'] if not d.replace(' ', '').startswith('numpy')]; \
	  extra = p['optional-dependencies']; \
	  print('\n'.join(['numpy<2'] + deps + extra['dev'] + extra['camera'] + extra['realsense']))" > $(CAMERA_VENV)/requirements.txt
	$(CAMERA_BIN)/pip install --quiet -r $(CAMERA_VENV)/requirements.txt
	$(CAMERA_BIN)/pip install --quiet --no-deps -e .
	touch $(CAMERA_STAMP)

camera: $(CAMERA_STAMP)

# The camera tests in the camera venv (they skip in .venv, where mediapipe is absent).
test-camera: $(CAMERA_STAMP)
	$(CAMERA_BIN)/python -m pytest -q tests/test_camera*.py tests/test_lifting.py tests/test_live*.py

clean:
	rm -rf $(VENV) $(CAMERA_VENV) demo-out .pytest_cache

# Headless Chromium for tests/test_report_browser.py: installs Debian's `chromium` when
# it is missing and we are root (else says how; the test then skips with a reason).
.PHONY: chromium system-deps
chromium:
	scripts/ensure-chromium.sh

# Debian packages optional tests need (chromium, libusb-1.0-0, xvfb); CI calls it.
system-deps:
	scripts/ensure-system-packages.sh

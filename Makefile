# `make run` and `make test` set everything up on a fresh Debian/Ubuntu machine with Python 3.11.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
APT_PKGS := libusb-1.0-0 libgl1 libgomp1 libglib2.0-0 libegl1 libegl-mesa0 libgl1-mesa-dri  # libglib2.0-0: opencv-python (rapidocr needs the non-headless one); the last three: headless OpenGL (EGL + llvmpipe) for the raster renderer
TEST_APT_PKGS := chromium  # only for `make test`: tests/test_web_browser.py drives it with Playwright (no browser download)
WORKERS ?= $(shell nproc 2>/dev/null || echo 1)  # episode processes of `make run` (results do not depend on it)
PYTEST_ARGS ?= -n auto --dist loadfile  # one test process per core (pytest-xdist); a file's tests share one process and its fixtures
export LITELLM_LOCAL_MODEL_COST_MAP := True

.PHONY: run test bench setup system-deps test-deps clean

run: $(STAMP)
	$(BIN)/avos runner.workers=$(WORKERS) $(ARGS)

test: $(STAMP) test-deps
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

setup: $(STAMP)

system-deps test-deps:
	@missing=""; for p in $(if $(filter test-deps,$@),$(TEST_APT_PKGS),$(APT_PKGS)); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml | system-deps
	@command -v $(PY) >/dev/null || { echo "error: $(PY) not found (Python 3.11 is required)"; exit 1; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	# Hydra finds its plugins by listing the hydra_plugins/ folders on sys.path, which an editable
	# install's import hook cannot list: the checkout goes on sys.path for hydra_plugins/avos_searchpath
	$(BIN)/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])" | xargs -I{} sh -c 'echo "$(CURDIR)" > {}/avos-checkout.pth'
	touch $(STAMP)

clean:
	rm -rf $(VENV) outputs

# `make demo` and `make test` each do all set-up on a fresh machine, from requirements.lock.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LOCK := requirements.lock
# The lock also constrains pip's isolated build environment (setuptools), which `-c` does not.
PIP_LOCKED := PIP_CONSTRAINT=$(abspath $(LOCK)) $(PY) -m pip install -c $(LOCK)

.PHONY: demo warmup test test-slow test-latest test-interop lock venv clean bench keys browser

# The last step compiles the demo's kernels into the on-disk caches (numba's __pycache__ beside
# the sources, Dr.Jit's ~/.drjit), so the first `make demo` does not spend a minute compiling;
# a failed warm-up is reported and the install goes on (the demo then compiles as it runs).
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PIP_LOCKED) pip setuptools
	$(PIP_LOCKED) -e '.[test]'
	$(PY) -m pip check
	$(VENV)/bin/foldgen warmup || echo "foldgen warmup failed; continuing without it"
	touch $(STAMP)

venv: $(STAMP)

# Again, e.g. after a pull changed kernels (the demo would compile the changed ones itself).
warmup: $(STAMP)
	$(VENV)/bin/foldgen warmup

demo: $(STAMP)
	$(VENV)/bin/foldgen demo

# The review-page test drives Debian's headless Chromium; install it when we can (root with
# apt), and let that test skip with its reason where we cannot.
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "chromium not installed: the review-page browser test will be skipped"; }

test: $(STAMP) browser
	$(PY) -m pytest -n 2 -q

test-slow: $(STAMP)
	$(PY) -m pytest -n 2 -q -m slow --timeout=3600

# The suite against the newest versions pyproject.toml allows (no lock), in its own venv, so a
# release of numpy, scipy, numba or trimesh that breaks foldgen is seen before the lock moves.
test-latest: browser
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install -q --upgrade pip setuptools
	.venv-latest/bin/python -m pip install -q --upgrade --upgrade-strategy eager -e '.[test]'
	.venv-latest/bin/python -m pip freeze --exclude-editable | grep -iE '^(numpy|scipy|numba|trimesh|mitsuba|drjit|pydantic|pillow)=='
	.venv-latest/bin/python -m pytest -n 2 -q

# The bake's files in the tools they are made for (tests/interop, issue #13), in its own venv:
# Blender as a Python module (bpy 4.5 LTS: needs Python 3.11 and numpy 1.26), usd-core, and the
# Khronos glTF validator from npm (needs node). Its own lock (requirements-interop.lock): bpy
# pins its own numpy.
INTEROP := .venv-interop
PYTHON_INTEROP ?= python3.11
INTEROP_LOCK ?= requirements-interop.lock
test-interop:
	test -x $(INTEROP)/bin/python || $(PYTHON_INTEROP) -m venv $(INTEROP)
	$(INTEROP)/bin/python -m pip install -q $(if $(INTEROP_LOCK),-c $(INTEROP_LOCK)) pip
	$(INTEROP)/bin/python -m pip install -q $(if $(INTEROP_LOCK),-c $(INTEROP_LOCK)) -e '.[usd]' 'bpy>=4.5,<4.6' 'numpy==1.26.4' pytest pytest-timeout
	npm install -s --no-save --prefix $(INTEROP)/node gltf-validator@2.0.0-dev.3.10
	$(INTEROP)/bin/python -m pytest -p no:cacheprovider -q -m interop --timeout=1800 tests/interop

# Re-resolve requirements.lock to the newest allowed versions (then run `make test`, commit).
lock:
	PYTHON=$(PYTHON) scripts/lock.sh

bench: $(STAMP)
	$(PY) benchmarks/solve.py

keys: $(STAMP)
	$(VENV)/bin/foldgen keys --markdown > docs/recipe-keys.md

clean:
	rm -rf $(VENV) .venv-latest out

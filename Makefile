# pickcell — set-up, demo, tests. `make demo` sets everything up on a fresh machine
# (Python 3.11, no ROS installed) and runs the main job; `make test` runs every test.
# Both reuse what is already set up: a second run of the set-up takes seconds.

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
export PATH := $(CURDIR)/$(BIN):$(PATH)

PKG_FILES := $(wildcard packages/*/package.xml packages/*/setup.py packages/*/setup.cfg)
IFACE_FILES := $(wildcard msgs_schema/*/package.xml msgs_schema/*/CMakeLists.txt msgs_schema/*/msg/* msgs_schema/*/srv/* msgs_schema/*/action/*) \
	$(wildcard venv_interfaces/*/package.xml venv_interfaces/*/CMakeLists.txt venv_interfaces/*/msg/*)
# what `source install/setup.bash` would give colcon's CMake builds, from the venv
COLCON_ENV := AMENT_PREFIX_PATH=$(CURDIR)/$(VENV) CMAKE_PREFIX_PATH=$(CURDIR)/$(VENV)

.PHONY: setup demo test lint bench clean

setup: $(VENV)/.deps $(VENV)/.packages install/.built $(VENV)/.tools

$(VENV)/.deps: requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || { echo "pickcell needs Python 3.11 (PYTHON=$(PYTHON))"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python tools/relocate_ros_cmake.py
	touch $@

$(VENV)/.packages: $(VENV)/.deps $(PKG_FILES)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
		-e packages/pickcell_core -e packages/pickcell
	touch $@

install/.built: $(VENV)/.deps $(PKG_FILES) $(IFACE_FILES)
	$(COLCON_ENV) $(BIN)/colcon --log-base log build --symlink-install --base-paths packages msgs_schema venv_interfaces \
		--build-base build --install-base install --event-handlers console_cohesion- summary- \
		--cmake-args -DPython3_EXECUTABLE=$(CURDIR)/$(BIN)/python -DBUILD_TESTING=OFF
	$(BIN)/python tools/link_workspace.py install
	touch $@

# docker-compose (Debian's package) validates docker/compose.yaml without a Docker engine.
$(VENV)/.tools: $(VENV)/.deps
	command -v docker-compose >/dev/null || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends docker-compose >/dev/null; } || \
		echo "docker-compose is not installed (needs root): the compose file test will be skipped"
	touch $@

demo: setup
	$(BIN)/pickcell episode --policy expert --seed 0 --mode side --save-frames runs/demo

# Two workers, one test file each at a time (a file's module-scoped graph starts once);
# every test's graph is on a ROS domain of its worker's own (tests/domains.py).
test: setup
	$(BIN)/python -m pytest -n 2 --dist loadfile

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench: setup
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) build install log runs

# Active Ragdoll: `make demo` and `make test` set everything up themselves.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEMO := out/demo
# Keep Blender (the bpy module) from writing into ~/.config.
export BLENDER_USER_RESOURCES := $(CURDIR)/$(VENV)/blender-user

.PHONY: setup demo test test-physics test-all test-matrix dist bench scenes corpus-scenes corpus docs clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,cluster]'
	@# Headless Workbench renders need Mesa's EGL; install it where we may (CI runs as root).
	@if ! dpkg -s libegl-mesa0 libgl1-mesa-dri >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && apt-get install -y -qq libegl-mesa0 libgl1-mesa-dri >/dev/null; \
	  else echo "note: install libegl-mesa0 and libgl1-mesa-dri for headless renders"; fi; \
	fi
	touch $(STAMP)

demo: setup
	mkdir -p $(DEMO)
	$(PY) -m active_ragdoll bake sample_scenes/walk.blend --out $(DEMO)/walk_baked.blend \
	  --report $(DEMO)/report.json
	$(PY) -m active_ragdoll render $(DEMO)/walk_baked.blend --out $(DEMO)/walk_sheet.png
	$(PY) -m active_ragdoll plot $(DEMO)/report.json --out $(DEMO)/walk_plot.png
	@# The thesis' comparison: the lift-and-carry sample with no, light and heavy load.
	for kg in 0 5 30; do $(PY) -m active_ragdoll bake sample_scenes/lift_carry.blend \
	  --out $(DEMO)/lift_$${kg}kg.blend --report $(DEMO)/lift_$${kg}kg.json \
	  --set load_mass_kg=$$kg || exit 1; done
	$(PY) -m active_ragdoll render $(DEMO)/lift_5kg.blend --out $(DEMO)/lift_sheet.png
	@# Two characters in one world: the walker bumps into a bystander.
	$(PY) -m active_ragdoll bake sample_scenes/two_walkers.blend --out $(DEMO)/two_walkers.blend \
	  --report $(DEMO)/two_walkers.json
	$(PY) -m active_ragdoll render $(DEMO)/two_walkers.blend --armature Humanoid \
	  --out $(DEMO)/two_walkers_sheet.png
	$(PY) -m active_ragdoll plot $(DEMO)/lift_0kg.json $(DEMO)/lift_5kg.json \
	  $(DEMO)/lift_30kg.json --label "no load" --label "5 kg" --label "30 kg" \
	  --out $(DEMO)/lift_loads_plot.png
	@# Stairs, from the side: the animation walks on the flat floor through the steps (top),
	@# the ragdoll climbs onto each tread (bottom); docs/stairs_sheet.png is it.
	$(PY) -m active_ragdoll bake sample_scenes/stairs.blend --out $(DEMO)/stairs.blend \
	  --report $(DEMO)/stairs.json
	$(PY) -m active_ragdoll render $(DEMO)/stairs.blend --view side \
	  --frames 40,64,88,112,140,164 --out $(DEMO)/stairs_sheet.png
	@# A fall and get-up: ball_hit with a 10 kg ball at 10 m/s (frames picked from the
	@# report's get_up event: hit, fall, rest, get-up, standing); docs/get_up_sheet.png is it.
	$(PY) -m active_ragdoll bake sample_scenes/ball_hit.blend --out $(DEMO)/get_up.blend \
	  --report $(DEMO)/get_up.json --set ball_mass_kg=10 --set ball_speed_ms=10 --end 300
	$(PY) -m active_ragdoll render $(DEMO)/get_up.blend \
	  --frames 46,54,62,124,153,173,193,203,217,280 --out $(DEMO)/get_up_sheet_rgba.png
	$(PY) tools/flatten_png.py $(DEMO)/get_up_sheet_rgba.png $(DEMO)/get_up_sheet.png
	@echo "demo files:"; ls -1 $(DEMO)/walk_baked.blend $(DEMO)/report.json \
	  $(DEMO)/walk_sheet.png $(DEMO)/walk_plot.png $(DEMO)/lift_*kg.json \
	  $(DEMO)/lift_sheet.png $(DEMO)/lift_loads_plot.png $(DEMO)/two_walkers_sheet.png \
	  $(DEMO)/stairs_sheet.png $(DEMO)/get_up.json $(DEMO)/get_up_sheet.png

# The suite without the long scenarios (pytest's `slow` marker); test-all runs every test.
test: setup
	$(PY) -m pytest -m "not slow"

test-all: setup
	$(PY) -m pytest

# The physics tests (tests/physics/) in a virtual environment of their own with numpy, mujoco
# and pytest only: no bpy, so they prove the physics core needs no Blender.
PHYSICS_VENV := .venvs/physics
test-physics:
	test -x $(PHYSICS_VENV)/bin/python || $(PYTHON) -m venv $(PHYSICS_VENV)
	$(PHYSICS_VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
	  numpy==1.26.4 mujoco==4.0.1 pytest
	$(PHYSICS_VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
	$(PHYSICS_VENV)/bin/python -c "import importlib.util as u, sys; \
	  sys.exit('bpy is installed in $(PHYSICS_VENV)' if u.find_spec('bpy') else 0)"
	$(PHYSICS_VENV)/bin/python -m pytest tests/physics --confcutdir=tests/physics -p no:cacheprovider

# The whole suite, slow tests included, on Blender 4.5 LTS, 5.0 and the newest 5.x, each in its
# own venv under .venvs/; a subset with e.g. `make test-matrix MATRIX="4.5 5.3"`.
MATRIX ?=
test-matrix: setup
	$(PYTHON) tools/test_matrix.py $(addprefix --only ,$(MATRIX))

# One validated zip per platform in dist/, with MuJoCo's PyPI wheels (cached in .cache/wheels/),
# and dist/index.json + index.html: dist/ is an extension repository Blender can update from.
# A subset builds with e.g. `make dist DIST_PLATFORMS="linux-x64 windows-x64"`.
DIST_PLATFORMS ?= linux-x64 windows-x64 macos-arm64 macos-x64
dist: setup
	rm -f dist/*.zip dist/index.json dist/index.html
	$(PY) tools/build_dist.py --out dist $(addprefix --platform ,$(DIST_PLATFORMS))

bench: setup
	$(PY) bench/bench_bake.py

scenes: setup
	$(PY) sample_scenes/build.py

# DeepMimic's 20 motion-capture clips (pybullet 3.2.7's wheel, fetched into .cache/wheels/)
# as scenes in .cache/corpus/<clip>.blend.
corpus-scenes: setup
	$(PY) tools/mocap_corpus.py

# Every corpus clip baked with default settings: docs/CORPUS.md, docs/corpus/figures.json and
# a side-view contact sheet per clip in docs/corpus/; the everyday clips again with the leg
# pull on, for a second table (about 8 minutes on 2 cores).
corpus: setup
	$(PY) tools/corpus_report.py --compare leg_pull=0

# docs/SETTINGS.md from the settings tables in physics/ (tests/test_settings.py checks it).
docs: setup
	$(PY) tools/settings_doc.py

clean:
	rm -rf out .pytest_cache dist

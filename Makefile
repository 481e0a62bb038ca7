# The two commands of the README. PYTHON may point at a virtualenv's interpreter.
PYTHON ?= python3

.PHONY: demo test test-slow lint install sysdeps bench results sim2sim

install:
	$(PYTHON) -m pip install -q -e ".[test]"

# What the test extra cannot bring: Debian's Chromium (the viewer's browser test) and an
# offscreen OpenGL, Mesa's EGL (MuJoCo's video). Installed once, as root, when missing.
SYSDEPS = chromium libegl-mesa0 libegl1
sysdeps:
	@if command -v chromium >/dev/null 2>&1 && [ -n "$$(ls /usr/lib/*/libEGL_mesa.so* 2>/dev/null)" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing $(SYSDEPS) (apt-get)"; apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SYSDEPS) >/dev/null; \
	else echo "missing system packages: install $(SYSDEPS) (Debian/Ubuntu: sudo apt-get install $(SYSDEPS))"; exit 1; fi

demo: install
	$(PYTHON) -m sims walk --robot talos --steps 10 --step-length 0.2 --out runs/walk

# the suite (every test not marked slow), then the README's full-length runs (tests marked slow)
test: install sysdeps lint
	$(PYTHON) -m pytest -q tests
	$(PYTHON) -m pytest -q -m slow tests

# ruff: pyflakes, pycodestyle, import order (pyproject.toml's [tool.ruff])
lint: install
	$(PYTHON) -m ruff check .

# the README's full-length runs alone (minutes each; the second half of `make test`, see docs/testing.md)
test-slow: install sysdeps
	$(PYTHON) -m pytest -q -m slow tests

bench: install
	$(PYTHON) -m sims.bench --json runs/bench.json

# The README's results table: every demo run of the table into runs/final/, then the table.
FINAL = runs/final
results: install
	$(PYTHON) -m sims stand --robot talos --duration 7 --push torso_2_link:150,0,0:0.1:1.0 --push torso_2_link:0,150,0:0.1:4.0 --out $(FINAL)/stand --quiet
	$(PYTHON) -m sims stand --robot g1 --duration 3 --out $(FINAL)/stand_g1 --quiet
	$(PYTHON) -m sims walk --robot talos --steps 10 --step-length 0.2 --out $(FINAL)/walk --quiet
	$(PYTHON) -m sims walk --robot talos --steps 10 --step-length 0.2 --push torso_2_link:0,60,0:0.2:4.4 --out $(FINAL)/walk_push --quiet
	$(PYTHON) -m sims walk --robot talos --steps 8 --step-length 0.1 --turn 90 --out $(FINAL)/walk_turn --quiet
	$(PYTHON) -m sims walk --robot g1 --steps 10 --out $(FINAL)/walk_g1 --quiet
	$(PYTHON) -m sims jump --robot talos --height 0.05 --out $(FINAL)/jump --quiet
	$(PYTHON) -m sims jump --robot talos --height 0.05 --joint-limits --out $(FINAL)/jump_joint_limits --quiet
	$(PYTHON) -m sims window --robot talos --force 20 --out $(FINAL)/window --quiet
	$(PYTHON) -m sims.report $(FINAL)/stand $(FINAL)/stand_g1 $(FINAL)/walk $(FINAL)/walk_push $(FINAL)/walk_turn $(FINAL)/walk_g1 $(FINAL)/jump $(FINAL)/jump_joint_limits $(FINAL)/window

# Sim-to-sim: every demo above (and the ladder) in PyBullet and in MuJoCo, then the side-by-side
# table (docs/mujoco.md); runs/sim2sim/<demo>_<plant>/ hold each run's outputs.
sim2sim: install
	$(PYTHON) -m sims.sim2sim --out runs/sim2sim

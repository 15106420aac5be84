# Set-up and entry points. Both targets make .venv and install the package first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
RUN_DIR ?= runs/make-run

.PHONY: venv run test bench clean

$(BIN)/rapolicy: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU wheel of torch first, so nothing pulls a CUDA build of several GB.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(BIN)/rapolicy

venv: $(BIN)/rapolicy

# Until the training job exists: render every task and record 10 demos per task.
run: venv
	$(BIN)/rapolicy render --task all --out $(RUN_DIR)/render
	for t in plug-charger pick-banana stack-blocks wipe-whiteboard five-task; do \
	  rm -rf $(RUN_DIR)/demos/$$t; \
	  $(BIN)/rapolicy demos --task $$t --n 10 --seed 0 --out $(RUN_DIR)/demos/$$t || exit 1; \
	done

test: venv
	$(BIN)/python -m pytest -q

bench: venv
	$(BIN)/python benchmarks/env_speed.py
	$(BIN)/python benchmarks/expert_success.py

clean:
	rm -rf $(VENV) runs .pytest_cache

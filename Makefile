# Set-up and entry points. Both targets make .venv and install the package first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
RUN_DIR ?= runs/make-run

.PHONY: venv run test test-fast bench diagnostics results results-render clean

$(BIN)/rapolicy: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU wheel of torch first, so nothing pulls a CUDA build of several GB.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(BIN)/rapolicy

venv: $(BIN)/rapolicy

# The main job on a laptop: pictures, then the vision policy's SFT start + online RAPolicy on plug-charger for
# ROBOT_MIN robot minutes on the paced clock (SPEC §8; the default sigma 0.02), ending with the before/after
# table. The wall clock is only a ceiling (BUDGET minutes): a slower laptop takes longer and learns the same.
run: venv
	$(BIN)/rapolicy render --task all --out $(RUN_DIR)/render --no-gif
	$(BIN)/rapolicy train --task plug-charger --preset vision --robot-minutes $(or $(ROBOT_MIN),15) \
	  --budget-minutes $(or $(BUDGET),60) --learner-workers 1 \
	  --run-dir $(RUN_DIR)/plug-charger

test: venv
	$(BIN)/python -m pytest -q --durations=15

# The fast tier: no Ray cluster, S3 server or training run (tests/conftest.py marks the rest `cluster`).
test-fast: venv
	$(BIN)/python -m pytest -q -m "not cluster" --durations=10

bench: venv
	$(BIN)/python benchmarks/env_speed.py
	$(BIN)/python benchmarks/expert_success.py

# The maintained diagnostics (docs/BENCHMARKS.md "Diagnostics"): the frozen encoder's read-outs and keypoints in
# millimetres and pixels on unseen frames, where the expert and a policy fail stage by stage, the read-out's error on
# the policy's own frames. POLICY (a vision checkpoint of plug-charger; made by `rapolicy sft` when absent) and RUN (a
# finished run with offline demos: its demo buffer's drift) choose what they read. Minutes, not hours.
DIAG_DIR ?= runs/diagnostics
POLICY ?= $(DIAG_DIR)/sft/plug-charger/policy
diagnostics: venv
	$(BIN)/python benchmarks/encoder_error.py rapolicy_ray/policy/encoders/default --kept-readouts
	$(BIN)/python benchmarks/keypoint_pixels.py rapolicy_ray/policy/encoders/default
	$(BIN)/python benchmarks/operator_rates.py --episodes 20
	$(BIN)/python benchmarks/learning/stage_funnel.py pick-banana expert --trials 20
	test -e $(POLICY) || $(BIN)/rapolicy sft --task plug-charger --preset default --trials 20 --quiet \
	  --run-dir $(DIAG_DIR)/sft/plug-charger
	$(BIN)/python benchmarks/learning/stage_funnel.py plug-charger $(POLICY) --trials 20
	$(BIN)/python benchmarks/learning/readout_on_policy.py $(POLICY) --trials 10
	$(if $(RUN),$(BIN)/python benchmarks/learning/demo_drift.py $(RUN))

# The notebook's (docs/notebook/results-sessions-1-25.md) section 5 (the free-running comparison sweeps), sections 6
# and 8 (the paced runs of the job files, the published baselines' rows included: those not finished run, hours from
# nothing), section 12 (concurrent against sequential), its tables and figures; then docs/RESULTS.md and README's
# table from the committed records (current.py, headline.py: seconds, no runs needed).
results: venv
	$(BIN)/python benchmarks/learning/results.py
	$(BIN)/python benchmarks/learning/paced.py
	$(BIN)/python benchmarks/learning/async_table.py
	$(BIN)/python benchmarks/learning/operator_quality.py
	$(BIN)/python benchmarks/learning/table_one.py
	$(BIN)/python benchmarks/learning/table_two.py
	$(BIN)/python benchmarks/learning/current.py
	$(BIN)/python benchmarks/learning/headline.py

# docs/RESULTS.md and README's table from the committed records alone (seconds; no run is started).
results-render: venv
	$(BIN)/python benchmarks/learning/current.py
	$(BIN)/python benchmarks/learning/headline.py

clean:
	rm -rf $(VENV) runs .pytest_cache

#!/usr/bin/env bash
# The evaluation behind docs/results.md: the shipped lift checkpoints (baseline, no-rewind, full SPR),
# with and without the monitor, and the baseline with the model-free reverse replay, under our
# perturbation and fault suites; 50 episodes per cell = the 50 initial states.
# Episode-major order: an interrupted run (Ctrl-C) leaves every cell with the same episodes;
# rerun the same command to resume, or add --report-only to write the report from what is there.
set -euo pipefail
export MUJOCO_GL=egl
"${PYTHON:-python}" -m spr_reference.cli eval --tasks lift \
    --suite nominal,camera,robot-init,light,layout,language,drop,faults \
    --policies baseline,baseline+reverse-replay,no-rewind,spr,spr+no-monitor \
    --episodes "${EPISODES:-50}" --workers "${WORKERS:-2}" --out "${OUT:-results/lift}" "$@"

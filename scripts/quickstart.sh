#!/usr/bin/env bash
# Set up the environment if needed, then run the main job: one full grasping trial of the paper's
# strategy (trees/viso_grasp.yaml) on a paper scene in simulation. Extra arguments go to `visograsp run`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/visograsp run --scene "${SCENE:-paper-2-jello-box}" "$@"

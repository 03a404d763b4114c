#!/usr/bin/env bash
# Sets everything up on a fresh machine, builds the four FMUs and runs the
# paper's transport experiment (2-DOF, feed-forward, Case 1), writing results
# and figures under results/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
.venv/bin/crane-cosim build
for variant in paper_2dof_case2 paper_feedforward paper_2dof_case1; do
  .venv/bin/crane-cosim run "scenarios/${variant}.ssp" --out "results/${variant}"
done
.venv/bin/crane-cosim compare results/paper_feedforward results/paper_2dof_case1 results/paper_2dof_case2
echo "Results and figures: $(pwd)/results/<variant>/ (results.csv, summary.json, *.png)"

#!/usr/bin/env bash
# Sets everything up on a fresh machine, builds the four FMUs and runs the
# paper's transport experiment (2-DOF, feed-forward, Case 1), writing results
# and figures under results/ (plus the beyond-the-paper scenario).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
.venv/bin/crane-cosim build
# exit code 3 = completed without success (the paper runs' load leaves the
# workspace by a few mm, docs/results.md "Honest outcome"): a result, not a failure
run() { .venv/bin/crane-cosim run "$@" || { rc=$?; [ "$rc" -eq 3 ] || exit "$rc"; }; }
for variant in paper_2dof_case2 paper_feedforward paper_2dof_case1; do
  run "scenarios/${variant}" --out "results/${variant}"
done
.venv/bin/crane-cosim compare results/paper_feedforward results/paper_2dof_case1 results/paper_2dof_case2
# beyond the paper (docs/results.md): the best combination of the new modes; it
# must succeed (arrive at rest, no collision, inside the workspace): exit 3 here fails
.venv/bin/crane-cosim run scenarios/beyond_paper --out results/beyond_paper
echo "Results and figures: $(pwd)/results/<variant>/ (results.csv, summary.json, *.png)"

#!/usr/bin/env bash
# Installs ganpso_rs and runs the main job: the quick reproduction of the paper's experiment
# on paper-arm (trains GAN and GAN-PSO, prints the results table, writes figures to out/).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
if [ "$#" -eq 0 ]; then set -- reproduce --quick --out out; fi
python -m ganpso_rs "$@"

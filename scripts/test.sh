#!/usr/bin/env bash
# Installs what the tests need and runs every test: Rust (cargo test) and Python (pytest).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
# The Ray tests start a throw-away Ray cluster on loopback; Ray (with Tune) is an optional
# extra of the package but required here, so that those tests run rather than skip.
python -m pip install -q --disable-pip-version-check "ray[tune]==2.60.1"
python -c "import ray.tune" || { echo "ray[tune] did not install" >&2; exit 1; }
cargo test --release --features cli
python -m pytest -q tests/python

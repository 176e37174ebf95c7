#!/usr/bin/env bash
# Installs what the tests need and runs every test: Rust (cargo test) and Python (pytest).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
cargo test --release --features cli
python -m pytest -q tests/python

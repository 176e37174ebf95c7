#!/usr/bin/env bash
# Creates .venv (if missing), installs the Python tools and builds the extension into it.
# Usage: source scripts/setup.sh   (or bash scripts/setup.sh)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --disable-pip-version-check "maturin>=1.5,<2" "numpy>=1.21" "pytest>=7" "hypothesis>=6" "matplotlib>=3.5" "tqdm>=4"
maturin develop --release --quiet 2>&1 | grep -vE "^(🔗|📦|🐍|✏️|🛠)" || true
python -c "import ganpso_rs; print('ganpso_rs', ganpso_rs.__version__, 'installed in .venv')"

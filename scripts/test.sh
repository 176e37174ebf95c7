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
# Real robot descriptions for the URDF tests: PyPI example-robot-data (BSD-3; Panda and UR URDFs
# with their STL collision meshes). Installed once into .venv (no dependencies needed); the
# Rust tests find it through ERD_ROOT, and REQUIRE_ERD makes a missing copy a failure.
python -m pip install -q --disable-pip-version-check --no-deps "example-robot-data==6.0.0"
ERD_ROOT="$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix/share/example-robot-data"
[ -f "$ERD_ROOT/robots/panda_description/urdf/panda.urdf" ] || { echo "example-robot-data not found at $ERD_ROOT" >&2; exit 1; }
export ERD_ROOT REQUIRE_ERD=1
cargo test --release --features cli
python -m pytest -q tests/python

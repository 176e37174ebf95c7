#!/usr/bin/env bash
# Long fuzz campaign (issue 14 §7): every Python target of tests/python/fuzz_targets.py for
# FUZZ_MINUTES minutes each (default 10), each in worker subprocesses restarted after a crash,
# then the Rust property tests of tests/fuzz.rs with FUZZ_SCALE times their CI case counts.
# Prints per target: cases run, ok, typed errors, known (issue-14 work owned elsewhere),
# untyped errors, panics, aborts, hangs, silently wrong; exits non-zero if any of the last
# five is not 0. Usage: FUZZ_MINUTES=2 bash scripts/fuzz.sh [TARGET ...]
#   FUZZ_SEED   hypothesis seed of the first round (default: from the clock; printed)
#   FUZZ_SCALE  multiplier of the Rust proptest cases (default: about FUZZ_MINUTES * 20)
#   FUZZ_RUST=0 skips the Rust part
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
MIN="${FUZZ_MINUTES:-10}"
[ -x .venv/bin/python ] || bash scripts/setup.sh
. .venv/bin/activate
status=0
args=(--minutes "$MIN")
[ -n "${FUZZ_SEED:-}" ] && args+=(--seed "$FUZZ_SEED")
echo "== Python targets (hypothesis, ${MIN} min each)"
python tests/python/fuzz_targets.py campaign "${args[@]}" "$@" || status=1
if [ "${FUZZ_RUST:-1}" != 0 ] && [ $# -eq 0 ]; then
  SCALE="${FUZZ_SCALE:-$(python -c "print(max(1, round(float('$MIN') * 20)))")}"
  echo "== Rust targets (proptest, tests/fuzz.rs, ${SCALE}x the CI cases)"
  start=$(date +%s)
  if FUZZ_SCALE="$SCALE" cargo test --release --quiet --features cli --test fuzz -- --test-threads 2 --nocapture 2>&1 | tee /tmp/ganpso_fuzz_rust.$$ | grep -E "^fuzz-count|FAILED|test result|panicked|minimal failing"; then :; fi
  grep -q "test result: ok" /tmp/ganpso_fuzz_rust.$$ || status=1
  echo "   rust: $(grep -c '^test .* ok$' /tmp/ganpso_fuzz_rust.$$) targets passed, $(grep -c '^test .* FAILED$' /tmp/ganpso_fuzz_rust.$$) failed, $(( $(date +%s) - start )) s"
  rm -f /tmp/ganpso_fuzz_rust.$$
fi
exit $status

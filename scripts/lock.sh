#!/usr/bin/env bash
# Refresh requirements.lock: resolve the newest versions that pyproject.toml allows in a
# throw-away virtual environment, then pin every installed distribution (pip and setuptools
# included, since they build foldgen). `make lock` runs this; commit the result after
# `make test` passes with it. `make test-latest` runs the suite without the lock.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
"$PYTHON" -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install -q --upgrade pip setuptools
"$TMP/venv/bin/python" -m pip install -q '.[test]'
{
  echo "# foldgen's lock: the exact versions \`make demo\` and \`make test\` install (pip -c)."
  echo "# Resolved by \`make lock\` (scripts/lock.sh) on $(date -u +%Y-%m-%d) with $("$TMP/venv/bin/python" -V)."
  echo "# Do not edit by hand; \`make test-latest\` runs the suite against the newest versions."
  "$TMP/venv/bin/python" -m pip freeze --all | grep -v -i '^foldgen[= @]' | LC_ALL=C sort -f
} > requirements.lock.new
mv requirements.lock.new requirements.lock
echo "requirements.lock: $(grep -vc '^#' requirements.lock) pinned distributions"

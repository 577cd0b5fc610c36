#!/usr/bin/env bash
# Install the live view's test client: @foxglove/ws-protocol and ws (exact versions from
# tests/foxglove/package-lock.json) into tests/foxglove/node_modules with `npm ci`.
#
#   usage: tools/install_test_client.sh
#
# Idempotent and quiet: exits 0 at once when node_modules matches the lock file. Where node
# or npm is missing it prints one line saying so and exits 0: the live view's client tests
# (tests/foxglove, those that start a run) then skip with that reason; the rest of the
# suite does not need node. Concurrent runs are serialised with flock.
set -euo pipefail

dir="$(cd "$(dirname "$0")/.." && pwd)/tests/foxglove"
stamp="$dir/node_modules/.package-lock.json"

if [[ -f "$stamp" && "$stamp" -nt "$dir/package-lock.json" ]]; then
    exit 0
fi
for tool in node npm; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "install_test_client.sh: $tool not found; install Node.js (18 or later) and npm," \
             "then run make setup again (the Foxglove live-view client tests will be skipped)"
        exit 0
    fi
done

lock=/tmp/psmeid-test-client.lock
exec 9>"$lock"
flock 9
if [[ -f "$stamp" && "$stamp" -nt "$dir/package-lock.json" ]]; then
    exit 0  # installed by a concurrent run
fi
echo "installing the live view's test client (npm ci in tests/foxglove)"
(cd "$dir" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
touch "$stamp"

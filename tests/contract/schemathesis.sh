#!/usr/bin/env bash
# Schemathesis against the real server on a loopback port: every operation of
# openapi.yaml, 50 examples each, a fixed seed, every phase (examples,
# coverage, fuzzing, stateful via the spec's links), every check but two
# that do not apply:
# - positive_data_acceptance: a request valid for the schema may still be
#   refused with 422 for what no schema can say (an inline track whose points
#   do not form a track, a vehicle name that is no preset, initial +
#   iterations above the server's --max-evaluations);
# - use_after_free: `DELETE /v1/jobs/{id}` cancels a job, it does not remove
#   it; the cancelled job stays readable, as the contract says.
#
# usage: tests/contract/schemathesis.sh [RACELINE_BINARY]   (run from anywhere)
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=${1:-target/release/raceline}
venv=${RACELINE_CONTRACT_VENV:-target/contract-venv}
work=$(mktemp -d)
"$bin" serve --addr 127.0.0.1:0 --db "$work/raceline.db" --workers 1 --queue 16 \
  --max-evaluations 20 --max-job-seconds 5 >"$work/stdout" 2>"$work/server.log" &
server=$!
cleanup() {
  kill "$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
for _ in $(seq 1 100); do
  grep -q "listening on" "$work/stdout" 2>/dev/null && break
  sleep 0.1
done
url=$(sed -n 's/^raceline listening on //p' "$work/stdout")
if [ -z "$url" ]; then
  echo "the server did not start:" >&2
  cat "$work/server.log" >&2
  exit 1
fi
# From the temporary folder: schemathesis keeps a cache in its working folder,
# which would make the next run replay earlier cases.
root=$(pwd)
venv=$(cd "$venv" && pwd)
cd "$work"
"$venv/bin/schemathesis" run "$root/openapi.yaml" --url "$url" \
  --max-examples 50 --seed 1 --workers 1 --request-timeout 30 \
  --exclude-checks positive_data_acceptance,use_after_free --report-dir "$work/report" \
  --exclude-operation-id jobEvents
# jobEvents is left out: its text/event-stream is declared as a string so
# that generated clients (openapi-python-client) read the stream, and
# schemathesis checks each event against that schema as an object (ST108).
# Every event is checked against ProgressEvent / FinalEvent by the Rust
# tests (tests/api.rs) instead.

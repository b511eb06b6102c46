#!/usr/bin/env bash
# What the tests need besides Rust, installed where missing; a second run
# changes nothing and reaches no network. The tests run it themselves, once
# per test binary (tests/api_support/prerequisites.rs), so that `cargo test
# --release` in a fresh clone is the whole set-up; .ci/run runs it too.
#
# - Debian packages (apt-get, as root or through `sudo -n`): chromium (the
#   dashboard's browser test), nodejs and npm if `node` is missing, python3
#   and python3-venv if `python3 -m venv` is missing, postgresql if its
#   server binaries are missing (tests/api_support/postgres.rs looks in
#   RACELINE_PG_BIN, /usr/lib/postgresql/15/bin, `pg_config --bindir`).
# - PyPI: tests/contract/requirements.txt into target/contract-venv (the
#   OpenAPI validator of every HTTP test, the Python client generator,
#   schemathesis and openapi-spec-validator for .ci/run).
# - npm: `npm ci` in tests/clients/ts and tests/browser from their lock files
#   (playwright-core drives Debian's chromium: no browser download).
# Each install is redone only when its input changed: the SHA-256 of the
# requirements or lock file is kept beside what it installed.
#
# usage: scripts/setup-tests.sh   (from anywhere; exits non-zero saying what failed)
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p target
# One installer at a time (test binaries, .ci/run, a second checkout's tests).
exec 9>target/setup-tests.lock
flock 9

say() { echo "setup-tests: $*" >&2; }

missing=()
if [ -z "${CHROMIUM:-}" ] && [ ! -x /usr/bin/chromium ]; then
  missing+=(chromium)
fi
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  missing+=(nodejs npm)
fi
if ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
  missing+=(python3 python3-venv)
fi
pg_bin=${RACELINE_PG_BIN:-/usr/lib/postgresql/15/bin}
if [ ! -x "$pg_bin/initdb" ] && ! { command -v pg_config >/dev/null 2>&1 &&
  [ -x "$(pg_config --bindir)/initdb" ]; }; then
  missing+=(postgresql)
fi
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    as_root=()
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    as_root=(sudo -n)
  else
    say "missing Debian packages: ${missing[*]}; install them as root:" \
      "apt-get install -y ${missing[*]}"
    exit 1
  fi
  say "installing ${missing[*]} (apt-get)"
  "${as_root[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq "${missing[@]}" >/dev/null
fi

stamp_of() { sha256sum "$1" | cut -d' ' -f1; }

venv=target/contract-venv
requirements=tests/contract/requirements.txt
if [ ! -x "$venv/bin/python" ]; then
  say "creating $venv"
  python3 -m venv "$venv"
fi
if [ "$(cat "$venv/.requirements.sha256" 2>/dev/null)" != "$(stamp_of "$requirements")" ]; then
  say "installing $requirements into $venv (pip)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$requirements"
  stamp_of "$requirements" >"$venv/.requirements.sha256"
fi

for dir in tests/clients/ts tests/browser; do
  if [ "$(cat "$dir/node_modules/.lock.sha256" 2>/dev/null)" != "$(stamp_of "$dir/package-lock.json")" ]; then
    say "npm ci in $dir"
    npm ci --prefix "$dir" --no-audit --no-fund --loglevel=error >&2
    stamp_of "$dir/package-lock.json" >"$dir/node_modules/.lock.sha256"
  fi
done

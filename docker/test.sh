#!/usr/bin/env bash
# CI's test container: builds the image of docker/Dockerfile from the
# checkout's release binary (no registry), then
#  1. runs the black-box HTTP suite (`cargo test --profile tests --test api` with
#     RACELINE_URL) against `raceline serve` in a container on a volume;
#  2. kills that container with SIGKILL while a job runs, starts a new one on
#     the same volume and checks that the job resumes (second attempt, every
#     event once) and ends with the result of the same job run uninterrupted;
#  3. a cluster of containers on a private PostgreSQL (the machine's server
#     binaries, on a loopback port): the API (`serve --workers 0`) and a
#     worker; a second worker joins, the first is killed with SIGKILL
#     mid-job, the second ends the job with the uninterrupted result.
# Prints the suite's summary line and the image size.
#
# The engine is Docker where a Docker engine answers, else podman (installed
# with runc from the machine's packages when missing: apt-get). Two settings
# this kind of machine needs for podman: the runtime runc (crun, podman's
# default, fails: "cgroups in hybrid mode not supported"), and
# `default_ulimits = []` under [containers] in
# /etc/containers/containers.conf (setting RLIMIT_NOFILE is not permitted).
# The containers use the host's network and listen on 127.0.0.1 only: every
# request of this script and of the suite goes to the loopback.
#
# usage: bash docker/test.sh   (from anywhere; builds what is missing)
set -euo pipefail
cd "$(dirname "$0")/.."
started=$(date +%s)
say() { echo "docker/test.sh: $*"; }
fail() {
  echo "docker/test.sh: FAILED: $*" >&2
  exit 1
}

# --- the engine ---------------------------------------------------------------
# `apt_install PACKAGES...`: Debian packages, as root.
apt_install() {
  [ "$(id -u)" = 0 ] || fail "missing: $* (apt-get install -y $*, as root)"
  say "installing $* (apt-get)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}
for tool in curl jq; do
  command -v "$tool" >/dev/null 2>&1 || apt_install "$tool"
done
if command -v docker >/dev/null 2>&1 && timeout 20 docker info >/dev/null 2>&1; then
  engine=(docker)
  build_flags=()
else
  if ! command -v podman >/dev/null 2>&1 || ! command -v runc >/dev/null 2>&1; then
    apt_install podman runc
  fi
  conf=/etc/containers/containers.conf
  if ! grep -qs '^default_ulimits = \[\]' "$conf"; then
    [ -w "$(dirname "$conf")" ] || fail "cannot write $conf (default_ulimits = [] is needed)"
    python3 - "$conf" <<'EOF'
import re, sys
path = sys.argv[1]
try:
    text = open(path).read()
except FileNotFoundError:
    text = ""
line = "default_ulimits = []"
if re.search(r"^\s*default_ulimits\s*=.*$", text, re.M):
    text = re.sub(r"^\s*default_ulimits\s*=.*$", line, text, count=1, flags=re.M)
elif re.search(r"^\[containers\]\s*$", text, re.M):
    text = re.sub(r"^\[containers\]\s*$", "[containers]\n" + line, text, count=1, flags=re.M)
else:
    text = text + ("\n" if text and not text.endswith("\n") else "") + "[containers]\n" + line + "\n"
open(path, "w").write(text)
EOF
    say "set default_ulimits = [] under [containers] in $conf"
  fi
  engine=(podman --runtime runc)
  # Docker's image format keeps HEALTHCHECK (OCI's has no field for it).
  build_flags=(--format docker)
fi
# `health_flags ADDR`: the image's health check pointed at ADDR. Docker's
# --health-cmd runs through a shell, which the image has not: there the
# script runs the check itself (`exec`). podman takes the exec form; it runs
# health checks from systemd timers, so without systemd (as here) the
# script runs them (`podman healthcheck run`).
health_flags() {
  if [ "${engine[0]}" = docker ]; then
    echo --no-healthcheck
  else
    printf '%s\n' --health-cmd "[\"raceline-healthcheck\",\"$1\"]" --health-interval
    if [ -S /run/systemd/private ]; then echo 2s; else echo disable; fi
  fi
}

# --- the binary and the image ---------------------------------------------------
# The test target builds the binary too; after `cargo test --profile tests` (CI)
# both are up to date and this builds nothing.
cargo test --profile tests --test api --no-run >/dev/null 2>&1 ||
  cargo test --profile tests --test api --no-run
bin=target/tests/raceline
[ -x "$bin" ] || fail "$bin was not built"

work=$(mktemp -d)
tag=localhost/raceline:test-$$
volume=raceline-test-$$
pg_data=""
containers=()
cleanup() {
  local c
  for c in "${containers[@]}"; do
    "${engine[@]}" rm -f "$c" >/dev/null 2>&1 || true
  done
  "${engine[@]}" volume rm -f "$volume" >/dev/null 2>&1 || true
  "${engine[@]}" rmi -f "$tag" >/dev/null 2>&1 || true
  if [ -n "$pg_data" ]; then
    as_postgres "$pg_bin/pg_ctl" -D "$pg_data" -m immediate stop >/dev/null 2>&1 || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

sh docker/rootfs.sh "$bin" "$work/context"
say "building the image (RACELINE_ROOTFS=prebuilt: the checkout's binary)"
"${engine[@]}" build -q "${build_flags[@]}" --build-arg RACELINE_ROOTFS=prebuilt \
  -f docker/Dockerfile -t "$tag" "$work/context" >/dev/null
size_bytes=$("${engine[@]}" image inspect --format '{{.Size}}' "$tag")
size="$(awk -v b="$size_bytes" 'BEGIN {printf "%.1f MB", b / 1e6}') ($size_bytes bytes)"
say "image $tag: $size"
[ "$("${engine[@]}" image inspect --format '{{.Config.User}}' "$tag")" = "10001:10001" ] ||
  fail "the image does not run as the user raceline (10001)"
[ "$("${engine[@]}" image inspect --format '{{json .Config.Healthcheck.Test}}' "$tag")" = \
  '["CMD","raceline-healthcheck","127.0.0.1:8080"]' ] || fail "the image has not its HEALTHCHECK"

free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
# The health check fails where nothing answers.
if "$work/context/rootfs/usr/local/bin/raceline-healthcheck" "127.0.0.1:$(free_port)" 2>/dev/null; then
  fail "raceline-healthcheck passes on a closed port"
fi

# `run NAME ENTRYPOINT HEALTH_ADDR ARGS...`: a detached container on the
# host's network with the database volume, its health check on HEALTH_ADDR.
run() {
  local name=$1 entrypoint=$2 health=$3
  shift 3
  containers+=("$name")
  local flags
  mapfile -t flags < <(health_flags "$health")
  "${engine[@]}" run -d --name "$name" --network host -v "$volume:/var/lib/raceline" \
    "${flags[@]}" --entrypoint "$entrypoint" "$tag" "$@" >/dev/null
}

# `wait_healthy NAME ADDR`: GET /healthz answers 200 and the image's health
# check says so.
wait_healthy() {
  local name=$1 addr=$2
  for _ in $(seq 1 100); do
    if curl -fsS "http://$addr/healthz" >/dev/null 2>&1; then
      if [ "${engine[0]}" = podman ]; then
        "${engine[@]}" healthcheck run "$name" >/dev/null ||
          fail "$name: /healthz answers but podman's health check fails"
      else
        "${engine[@]}" exec "$name" raceline-healthcheck "$addr" ||
          fail "$name: /healthz answers but the health check fails"
      fi
      return 0
    fi
    sleep 0.1
  done
  "${engine[@]}" logs "$name" >&2 || true
  fail "$name did not answer /healthz on $addr"
}

# `submit URL BODY`: the id of the new job.
submit() {
  curl -fsS -X POST "$1/v1/jobs" -H 'content-type: application/json' -d "$2" | jq -r .id
}

# `wait_evaluations URL ID N`: the job has made at least N evaluations.
wait_evaluations() {
  for _ in $(seq 1 600); do
    [ "$(curl -fsS "$1/v1/jobs/$2" | jq '.progress.evaluations // 0')" -ge "$3" ] && return 0
    sleep 0.1
  done
  fail "job $2: no $3 evaluations in 60 s"
}

# `wait_done URL ID`: the job's JSON once it has ended, which must be `done`.
wait_done() {
  local job
  for _ in $(seq 1 1800); do
    job=$(curl -fsS "$1/v1/jobs/$2")
    case $(jq -r .status <<<"$job") in
    done)
      echo "$job"
      return 0
      ;;
    failed | cancelled) fail "job $2 ended: $job" ;;
    esac
    sleep 0.1
  done
  fail "job $2 did not end in 180 s"
}

# What must not differ between two runs of one seed.
result_of() { jq -c '.result | {lap_time_s, lap_time_fine_s, best_index, w}'; }

# `check_events URL ID TOTAL`: the stream of the ended job holds evaluations
# 0..TOTAL-1, each once, then `done`.
check_events() {
  local stream seqs
  stream=$(curl -fsS -N --max-time 30 "$1/v1/jobs/$2/events")
  seqs=$(awk '/^event: / {ev = $2} /^data: / && ev == "evaluation" {print substr($0, 7)}' <<<"$stream" |
    jq -s -c '[.[].seq]')
  [ "$seqs" = "$(jq -n -c "[range(0; $3)]")" ] || fail "job $2: events $seqs, not 0..$(($3 - 1)) once each"
  [ "$(grep '^event: ' <<<"$stream" | tail -1)" = "event: done" ] || fail "job $2: the stream does not end with done"
}

# EI proposals depend on every stored lap time through the Gaussian process:
# a resumed job must re-propose exactly what it stored to end alike.
# About 2.5 s of work (125 evaluations at 1000 points): a job of 0.3 s (60
# iterations at 100 points) could end between the 15th evaluation seen and
# the kill landing.
job='{"track": "UCB", "vehicle": "f110", "options": {"method": "bo", "acquisition": "ei", "initial": 5, "iterations": 120, "seed": 4, "points": 1000, "fine_points": 1000}}'
total=125

# --- 1. the black-box suite against the container --------------------------------
"${engine[@]}" volume create "$volume" >/dev/null
port=$(free_port)
addr=127.0.0.1:$port
url=http://$addr
serve_args=(serve --addr "$addr" --db /var/lib/raceline/raceline.db --workers 2)
run raceline-test-$$-a raceline "$addr" "${serve_args[@]}"
wait_healthy raceline-test-$$-a "$addr"
pid=$("${engine[@]}" inspect --format '{{.State.Pid}}' raceline-test-$$-a)
uid=$(awk '/^Uid:/ {print $2}' "/proc/$pid/status")
[ "$uid" = 10001 ] || fail "raceline serve runs as uid $uid, not 10001"
say "suite: RACELINE_URL=$url cargo test --profile tests --test api"
suite_log=$work/suite.log
if ! RACELINE_URL=$url cargo test --profile tests --test api >"$suite_log" 2>&1; then
  cat "$suite_log" >&2
  "${engine[@]}" logs raceline-test-$$-a 2>&1 | tail -50 >&2
  fail "the suite failed against the container"
fi
summary=$(grep '^test result:' "$suite_log" | tail -1)
say "suite against the container: $summary"

# --- 2. SIGKILL mid-job, a new container on the same volume -----------------------
id=$(submit "$url" "$job")
wait_evaluations "$url" "$id" 15
"${engine[@]}" kill --signal KILL raceline-test-$$-a >/dev/null
"${engine[@]}" wait raceline-test-$$-a >/dev/null 2>&1 || true
say "killed the container (SIGKILL) after at least 15 of the $total evaluations of job $id"
run raceline-test-$$-b raceline "$addr" "${serve_args[@]}"
wait_healthy raceline-test-$$-b "$addr"
resumed=$(wait_done "$url" "$id")
[ "$(jq .attempts <<<"$resumed")" = 2 ] || fail "job $id: attempts $(jq .attempts <<<"$resumed"), not 2"
grep -q "resuming job" <<<"$("${engine[@]}" logs raceline-test-$$-b 2>&1)" ||
  fail "the new container did not say it resumed the job"
check_events "$url" "$id" "$total"
# The same job again, uninterrupted, on the same server.
again=$(submit "$url" "$job")
uninterrupted=$(wait_done "$url" "$again")
[ "$(jq .attempts <<<"$uninterrupted")" = 1 ] || fail "the uninterrupted run was interrupted"
[ "$(result_of <<<"$resumed")" = "$(result_of <<<"$uninterrupted")" ] ||
  fail "the resumed job's result $(result_of <<<"$resumed") differs from the uninterrupted $(result_of <<<"$uninterrupted")"
lap=$(jq .result.lap_time_s <<<"$resumed")
say "resumed after SIGKILL: attempt 2, $total events once each, lap $lap s, the uninterrupted run's result"
"${engine[@]}" rm -f raceline-test-$$-b >/dev/null

# --- 3. a cluster of containers on PostgreSQL ------------------------------------
pg_bin=${RACELINE_PG_BIN:-/usr/lib/postgresql/15/bin}
[ -x "$pg_bin/initdb" ] || bash scripts/setup-tests.sh >/dev/null
[ -x "$pg_bin/initdb" ] || fail "no PostgreSQL server binaries in $pg_bin (set RACELINE_PG_BIN)"
if [ "$(id -u)" = 0 ]; then
  as_postgres() { runuser -u postgres -- "$@"; }
  chown postgres:postgres "$work"
else
  as_postgres() { "$@"; }
fi
as_postgres "$pg_bin/initdb" -D "$work/pg" -A trust -U postgres -E UTF8 --no-sync >/dev/null
pg_port=$(free_port)
as_postgres "$pg_bin/pg_ctl" -D "$work/pg" -l "$work/pg.log" -w -t 60 \
  -o "-p $pg_port -h 127.0.0.1 -k $work -F" start >/dev/null
pg_data=$work/pg
db=postgres://postgres@127.0.0.1:$pg_port/postgres
run raceline-test-$$-api raceline "$addr" serve --addr "$addr" --db "$db" --workers 0
wait_healthy raceline-test-$$-api "$addr"
[ "$(curl -fsS "$url/healthz" | jq .workers)" = 0 ] || fail "the API container runs workers"
worker_args=(worker --db "$db" --workers 1 --lease-seconds 1)
metrics=()
for w in 1 2; do
  m=127.0.0.1:$(free_port)
  metrics+=("$m")
  run raceline-test-$$-w$w raceline "$m" "${worker_args[@]}" --metrics-addr "$m"
  wait_healthy raceline-test-$$-w$w "$m"
done
id=$(submit "$url" "$job")
wait_evaluations "$url" "$id" 10
# The worker that claimed the job says so on its own /metrics.
running() { curl -fsS "http://$1/metrics" | awk '$1 == "raceline_jobs_running" {print $2}'; }
if [ "$(running "${metrics[0]}")" = 1 ]; then
  victim=1 survivor=2
elif [ "$(running "${metrics[1]}")" = 1 ]; then
  victim=2 survivor=1
else
  fail "no worker says it runs job $id"
fi
"${engine[@]}" kill --signal KILL raceline-test-$$-w$victim >/dev/null
say "killed worker $victim (SIGKILL) after at least 10 of the $total evaluations of job $id"
taken=$(wait_done "$url" "$id")
[ "$(jq .attempts <<<"$taken")" = 2 ] || fail "cluster job $id: attempts $(jq .attempts <<<"$taken"), not 2"
grep -q "resuming job" <<<"$("${engine[@]}" logs raceline-test-$$-w$survivor 2>&1)" ||
  fail "the second worker did not say it resumed the job"
check_events "$url" "$id" "$total"
[ "$(result_of <<<"$taken")" = "$(result_of <<<"$uninterrupted")" ] ||
  fail "the cluster's result $(result_of <<<"$taken") differs from the uninterrupted $(result_of <<<"$uninterrupted")"
say "cluster: API (--workers 0) + 2 worker containers on PostgreSQL; worker $victim killed (SIGKILL) mid-job, worker $survivor ended it (attempt 2, $total events once each) with the uninterrupted result"

say "image size: $size"
say "container suite: $summary"
say "passed in $(($(date +%s) - started)) s"

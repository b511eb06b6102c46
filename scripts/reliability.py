#!/usr/bin/env python3
"""Reliability run of `raceline serve`: a load run, a slow-client run, a
storage-fault run and a restart run against the real binary on loopback
ports, each with its own temporary database. Prints the figures that docs/http.md quotes; asserts
nothing about speed. Python standard library only.

usage: python3 scripts/reliability.py [--binary target/release/raceline]
"""

import argparse
import http.client
import json
import os
import resource
import shutil
import socket
import sqlite3
import statistics
import subprocess
import tempfile
import threading
import time

SMALL = {"method": "bo", "acquisition": "random", "initial": 3, "iterations": 27, "fine_points": 200}


STARTED = []


class Server:
    """`raceline serve` on a free loopback port with a temporary database."""

    def __init__(self, binary, *flags, open_files=None, directory=None):
        self.dir = directory or tempfile.mkdtemp(prefix="raceline-reliability-")
        self.db = os.path.join(self.dir, "raceline.db")
        self.log = open(os.path.join(self.dir, "server.log"), "a")

        def limit():
            if open_files:
                resource.setrlimit(resource.RLIMIT_NOFILE, (open_files, open_files))

        self.proc = subprocess.Popen(
            [binary, "serve", "--addr", "127.0.0.1:0", "--db", self.db, *flags],
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
            preexec_fn=limit,
        )
        STARTED.append(self.proc)
        line = self.proc.stdout.readline()
        self.host, port = line.strip().rsplit("/", 1)[-1].split(":")
        self.port = int(port)

    def request(self, method, path, body=None, timeout=30):
        c = http.client.HTTPConnection(self.host, self.port, timeout=timeout)
        headers = {"content-type": "application/json"} if body is not None else {}
        c.request(method, path, json.dumps(body) if body is not None else None, headers)
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, dict(r.getheaders()), data

    def json(self, method, path, body=None):
        status, headers, data = self.request(method, path, body)
        return status, headers, json.loads(data) if data else None

    def follow(self, job_id):
        """Reads a job's event stream to its end: (evaluation ids, final event)."""
        c = http.client.HTTPConnection(self.host, self.port, timeout=120)
        c.request("GET", f"/v1/jobs/{job_id}/events", headers={"Accept": "text/event-stream"})
        r = c.getresponse()
        ids, final, block = [], None, {}
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line:
                key, _, value = line.partition(": ")
                block[key] = value
                continue
            if block.get("event") == "evaluation":
                ids.append(int(block["id"]))
            elif block.get("event") in ("done", "failed", "cancelled"):
                final = json.loads(block["data"])
            block = {}
        c.close()
        return ids, final

    def kill(self):
        """SIGKILL, as a crash would; the folder stays for a restart."""
        self.proc.kill()
        self.proc.wait()
        self.log.close()

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


def load_run(binary, clients, jobs_per_client):
    s = Server(binary, "--workers", "2")
    results, errors = [], []

    def client(k):
        for j in range(jobs_per_client):
            status, _, body = s.json("POST", "/v1/jobs", {"track": "UCB", "vehicle": "f110",
                                                          "options": {**SMALL, "seed": 100 * k + j}})
            if status != 202:
                errors.append(status)
                continue
            ids, final = s.follow(body["id"])
            results.append((ids, final))

    start = time.monotonic()
    threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.monotonic() - start
    s.stop()
    evaluations = sum(len(ids) for ids, _ in results)
    lost_or_duplicated = sum(1 for ids, f in results if ids != list(range(f["evaluations"])))
    done = sum(1 for _, f in results if f and f["status"] == "done")
    print(f"load: {clients} clients x {jobs_per_client} jobs (UCB, random search, 30 evaluations): "
          f"{done}/{clients * jobs_per_client} done, {len(errors)} refused, "
          f"{lost_or_duplicated} streams with a lost or duplicated event, "
          f"{wall:.2f} s, {evaluations / wall:.0f} evaluations/s, {60 * done / wall:.0f} jobs/min")


def probe_latencies(s, n, path="/healthz"):
    out = []
    for _ in range(n):
        t = time.monotonic()
        try:
            status, _, _ = s.request("GET", path, timeout=10)
        except OSError:
            status = None
        out.append((status, time.monotonic() - t))
        time.sleep(0.05)
    return out


def slow_client_run(binary, idle, slowloris, open_files):
    s = Server(binary, "--workers", "1", "--header-timeout-seconds", "5", open_files=open_files)
    conns = []
    for _ in range(idle):
        try:
            conns.append(socket.create_connection((s.host, s.port), timeout=5))
        except OSError:
            break
    slow = []
    for _ in range(slowloris):
        try:
            c = socket.create_connection((s.host, s.port), timeout=5)
            c.sendall(b"GET /v1/tracks HTTP/1.1\r\nHost: x\r\n")
            slow.append(c)
        except OSError:
            break
    # Connections past the cap that send nothing give their slot back after 0.5 s.
    time.sleep(0.8)
    during, work = [], []
    for _ in range(20):
        during += probe_latencies(s, 1)
        work += [st for st, _ in probe_latencies(s, 1, "/v1/vehicles")]
    time.sleep(5.5)
    closed = 0
    for c in conns + slow:
        try:
            c.settimeout(5)
            if c.recv(1) == b"":
                closed += 1
        except OSError:
            closed += 1
        c.close()
    after = probe_latencies(s, 10, "/v1/vehicles")
    s.stop()
    ok = [t for st, t in during if st == 200]
    print(f"slow clients: {len(conns)} idle + {len(slow)} slowloris connections, open-files limit "
          f"{open_files}: /healthz {len(ok)}/{len(during)} answered 200 while they were open "
          f"(median {1e3 * statistics.median(ok) if ok else float('nan'):.1f} ms, "
          f"max {1e3 * max(ok) if ok else float('nan'):.1f} ms); other routes answered "
          f"{ {c: work.count(c) for c in sorted(set(work), key=str)} }; "
          f"{closed}/{len(conns) + len(slow)} closed by the server after the 5 s header timeout; afterwards /v1/vehicles {sum(1 for st, _ in after if st == 200)}/{len(after)} 200")


def fault_run(binary, lock_seconds):
    s = Server(binary, "--workers", "2", "--db-retry-seconds", "2")
    long = {"method": "bo", "acquisition": "ei", "initial": 10, "iterations": 300, "fine_points": 200}
    ids = [s.json("POST", "/v1/jobs", {"track": "UCB", "vehicle": "f110",
                                       "options": {**long, "seed": k}})[2]["id"] for k in range(2)]
    finals = {}

    def follow(i):
        finals[i] = s.follow(i)[1]

    followers = [threading.Thread(target=follow, args=(i,)) for i in ids]
    for t in followers:
        t.start()
    time.sleep(1.0)
    locker = sqlite3.connect(s.db, timeout=1, isolation_level=None)
    locker.execute("BEGIN EXCLUSIVE")
    locked_at = time.monotonic()
    visible, statuses = None, []
    submit_codes, ready_codes = [], []

    def watch():
        nonlocal visible, statuses
        while time.monotonic() - locked_at < lock_seconds:
            jobs = [s.json("GET", f"/v1/jobs/{i}")[2] for i in ids]
            statuses = [(j["status"], (j["error"] or {}).get("code")) for j in jobs]
            if visible is None and all(st == "failed" for st, _ in statuses):
                visible = time.monotonic() - locked_at
            time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    watcher.start()
    while time.monotonic() - locked_at < lock_seconds:
        ready_codes.append(s.request("GET", "/readyz")[0])
        submit_codes.append(s.request("POST", "/v1/jobs", {"track": "UCB", "vehicle": "f110",
                                                           "options": SMALL})[0])
        time.sleep(0.2)
    watcher.join()
    locker.execute("ROLLBACK")
    locker.close()
    unlocked_at = time.monotonic()
    ready_after = None
    while time.monotonic() - unlocked_at < 30:
        if s.request("GET", "/readyz")[0] == 200:
            ready_after = time.monotonic() - unlocked_at
            break
        time.sleep(0.05)
    for t in followers:
        t.join(timeout=30)
    codes = {c: submit_codes.count(c) for c in sorted(set(submit_codes))}
    print(f"fault, database locked by another process for {lock_seconds} s (write retries 2 s): "
          f"the running jobs ended {statuses} "
          f"({'after %.1f s' % visible if visible is not None else 'not within the lock'}); their streams ended "
          f"with {[f['status'] if f else None for f in finals.values()]}; submissions meanwhile "
          f"answered {codes}; /readyz answered 503 {ready_codes.count(503)}/{len(ready_codes)} times; "
          f"ready again {ready_after if ready_after is None else round(ready_after, 2)} s after the lock went")
    for suffix in ("", "-wal", "-shm"):
        try:
            os.remove(s.db + suffix)
        except FileNotFoundError:
            pass
    status, _, body = s.json("POST", "/v1/jobs", {"track": "UCB", "vehicle": "f110", "options": SMALL})
    ready = s.request("GET", "/readyz")[0]
    s.stop()
    print(f"fault, database file deleted while running: a submission answered {status} "
          f"({body['error']['message'][:70]}...), /readyz {ready}")


def restart_run(binary, kill_at):
    """A Bayesian-optimisation job killed at `kill_at` evaluations: what the
    replay of the stored evaluations costs after the restart."""
    options = {"method": "bo", "acquisition": "ei", "initial": 10, "iterations": 100, "seed": 3, "fine_points": 200}
    s = Server(binary, "--workers", "1")
    job = s.json("POST", "/v1/jobs", {"track": "UCB", "vehicle": "f110", "options": options})[2]["id"]
    while s.json("GET", f"/v1/jobs/{job}")[2]["progress"]["evaluations"] < kill_at:
        time.sleep(0.01)
    s.kill()
    first = json.loads(sqlite3.connect(s.db).execute(
        "SELECT data FROM events WHERE job_id = ? AND seq = ?", (job, kill_at - 1)).fetchone()[0])
    restarted = time.monotonic()
    again = Server(binary, "--workers", "1", directory=s.dir)
    while True:
        v = again.json("GET", f"/v1/jobs/{job}")[2]
        if v["progress"]["evaluations"] > kill_at or v["status"] in ("done", "failed"):
            break
        time.sleep(0.005)
    next_after = time.monotonic() - restarted
    again.stop()
    print(f"restart: an EI job (UCB, 10 + 100 evaluations) killed after {kill_at} evaluations, which "
          f"took {first['elapsed_s']:.2f} s; after the restart its next evaluation came "
          f"{next_after:.2f} s later (the replay of the {kill_at} stored ones)")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--binary", default="target/release/raceline")
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--jobs-per-client", type=int, default=3)
    p.add_argument("--idle", type=int, default=300)
    p.add_argument("--slowloris", type=int, default=50)
    p.add_argument("--open-files", type=int, default=256)
    p.add_argument("--lock-seconds", type=float, default=6.0)
    p.add_argument("--kill-at", type=int, default=80)
    a = p.parse_args()
    try:
        load_run(a.binary, a.clients, a.jobs_per_client)
        slow_client_run(a.binary, a.idle, a.slowloris, a.open_files)
        fault_run(a.binary, a.lock_seconds)
        restart_run(a.binary, a.kill_at)
    finally:
        # No server outlives the run, whatever failed.
        for proc in STARTED:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


if __name__ == "__main__":
    main()

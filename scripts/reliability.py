#!/usr/bin/env python3
"""Reliability run of `raceline serve`: a load run, a slow-client run, a
storage-fault run and a restart run against the real binary on loopback
ports, each with its own temporary database; and a run for each fault of
issue 31: a log on a full device, a full database volume, the WAL's
headroom, PostgreSQL restarts and outages while jobs run, SIGTERM on
PostgreSQL, a healthy server's warnings, the bearer scheme's case, a track
past the point limit, requests hyper cannot parse. Prints the figures that
docs/http.md quotes; asserts nothing about speed. Python standard library
only. The volume runs mount a tmpfs and the PostgreSQL runs start a private
server from `--pg-bin` as the `postgres` user: they need root.

usage: python3 scripts/reliability.py [--binary target/release/raceline] [--runs load,pg_restart,...]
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

    def __init__(self, binary, *flags, open_files=None, directory=None, db=None, stderr=None):
        self.dir = directory or tempfile.mkdtemp(prefix="raceline-reliability-")
        self.db = db or os.path.join(self.dir, "raceline.db")
        self.log_path = os.path.join(self.dir, "server.log")
        self.log = stderr or open(self.log_path, "a")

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

    def request(self, method, path, body=None, timeout=30, headers=None):
        c = http.client.HTTPConnection(self.host, self.port, timeout=timeout)
        headers = dict(headers or {})
        if body is not None:
            headers["content-type"] = "application/json"
        c.request(method, path, json.dumps(body) if body is not None else None, headers)
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, dict(r.getheaders()), data

    def json(self, method, path, body=None, timeout=30):
        status, headers, data = self.request(method, path, body, timeout=timeout)
        try:
            return status, headers, json.loads(data) if data else None
        except ValueError:
            return status, headers, None

    def try_json(self, method, path, body=None, timeout=5):
        """(status, body), or (None, None) when no answer came."""
        try:
            status, _, body = self.json(method, path, body, timeout=timeout)
            return status, body
        except OSError:
            return None, None

    def wait_end(self, job_id, timeout=600):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            status, body = self.try_json("GET", f"/v1/jobs/{job_id}")
            if status == 200 and body["status"] in ("done", "failed", "cancelled"):
                return body
            time.sleep(0.05)
        return None

    def cpu_seconds(self):
        with open(f"/proc/{self.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def threads(self):
        names = []
        for t in os.listdir(f"/proc/{self.proc.pid}/task"):
            try:
                with open(f"/proc/{self.proc.pid}/task/{t}/comm") as f:
                    names.append(f.read().strip())
            except OSError:
                pass
        return sorted(names)

    def log_text(self):
        try:
            with open(self.log_path) as f:
                return f.read()
        except OSError:
            return ""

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
        "SELECT data FROM evaluations WHERE job_id = ? AND idx = ?", (job, kill_at - 1)).fetchone()[0])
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
          f"took {first['wall_time_s']:.2f} s; after the restart its next evaluation came "
          f"{next_after:.2f} s later (the replay of the {kill_at} stored ones)")


# --- the faults of issue 31 -------------------------------------------------

UCB = {"track": "UCB", "vehicle": "f110"}
EI = {"method": "bo", "acquisition": "ei", "initial": 5, "iterations": 25, "fine_points": 200}


def same_result(a, b):
    """Two jobs' results are the same line: lap time, offsets, best index."""
    ra, rb = (a or {}).get("result") or {}, (b or {}).get("result") or {}
    return bool(ra) and all(ra.get(k) == rb.get(k) for k in ("lap_time_s", "lap_time_fine_s", "best_index", "w"))


def uninterrupted(binary, bodies):
    """The jobs' results on a server that nothing interrupts."""
    s = Server(binary, "--workers", "2")
    ids = [s.json("POST", "/v1/jobs", b)[2]["id"] for b in bodies]
    out = [s.wait_end(i) for i in ids]
    s.stop()
    return out


def log_full_run(binary, jobs):
    """stderr on /dev/full: jobs, workers, health."""
    full = open("/dev/full", "w")
    try:
        s = Server(binary, "--workers", "2", stderr=full)
    except ValueError:
        proc = STARTED[-1]
        print(f"log on /dev/full: the server did not start (exit {proc.wait()})")
        return
    bodies = [{**UCB, "options": {**SMALL, "seed": 300 + k}} for k in range(jobs)]
    ids = [s.json("POST", "/v1/jobs", b)[2]["id"] for b in bodies]
    ends = [s.wait_end(i, timeout=300) for i in ids]
    reference = uninterrupted(binary, bodies)
    lost = sum(1 for e, r in zip(ends, reference) if not same_result(e, r))
    workers = sum(1 for n in s.threads() if n.startswith("raceline-worker"))
    _, health = s.try_json("GET", "/healthz")
    _, _, metrics = s.request("GET", "/metrics")
    dropped = [l for l in metrics.decode().splitlines() if l.startswith("raceline_log_lines_dropped_total")]
    s.stop()
    print(f"log on /dev/full: {jobs} jobs, {lost} lost (not done with the uninterrupted result); "
          f"{workers}/2 worker threads alive; /healthz status {health['status']}, log {health['log']}; "
          f"/metrics {dropped[0] if dropped else 'no counter'}")


def mount_tmpfs(size):
    d = tempfile.mkdtemp(prefix="raceline-volume-")
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", d], check=True)
    return d


def umount(d):
    subprocess.run(["umount", "-l", d], check=False)
    shutil.rmtree(d, ignore_errors=True)


def fill(directory):
    path = os.path.join(directory, "filler")
    f = open(path, "wb", buffering=0)
    try:
        while True:
            f.write(b"\0" * 4096)
    except OSError:
        pass
    try:
        f.close()
    except OSError:
        pass
    return path


def disk_full_run(binary, hold_seconds):
    """The SQLite volume fills while a job runs and another waits."""
    volume = mount_tmpfs("4m")
    try:
        s = Server(binary, "--workers", "1", db=os.path.join(volume, "raceline.db"))
        running = s.json("POST", "/v1/jobs", {**UCB, "options": {**SMALL, "iterations": 900, "seed": 1}})[2]["id"]
        while s.json("GET", f"/v1/jobs/{running}")[2]["progress"]["evaluations"] < 3:
            time.sleep(0.02)
        body = {**UCB, "options": {**SMALL, "seed": 2}}
        queued = s.json("POST", "/v1/jobs", body)[2]["id"]
        filler = fill(volume)
        s.request("DELETE", f"/v1/jobs/{running}")
        full_at = time.monotonic()
        honest = None
        while time.monotonic() - full_at < 10:
            status, h = s.try_json("GET", "/healthz")
            if status == 200 and h["status"] == "degraded":
                honest = time.monotonic() - full_at
                break
            time.sleep(0.02)
        cpu0, ready = s.cpu_seconds(), []
        t0 = time.monotonic()
        while time.monotonic() - t0 < hold_seconds:
            ready.append(s.try_json("GET", "/readyz")[0])
            time.sleep(0.2)
        cpu = (s.cpu_seconds() - cpu0) / (time.monotonic() - t0)
        spins = s.log_text().count("taken over by another worker")
        os.remove(filler)
        end = s.wait_end(queued, timeout=120)
        cancelled = s.wait_end(running, timeout=60)
        s.stop()
        reference = uninterrupted(binary, [body])[0]
        print(f"full SQLite volume for {hold_seconds} s with a job queued: /healthz degraded after "
              f"{honest if honest is None else round(honest, 3)} s; /readyz 503 {ready.count(503)}/{len(ready)}; "
              f"CPU {100 * cpu:.1f} % of a core; {spins} 'taken over' warnings; after room came back the queued "
              f"job ended {end['status'] if end else None} ({'the' if same_result(end, reference) else 'NOT the'} "
              f"uninterrupted result), the cancelled one {cancelled['status'] if cancelled else None}")
    finally:
        umount(volume)


def wal_headroom_run(binary):
    """The largest WAL file during a default job, and the smallest volume that stores one."""
    s = Server(binary, "--workers", "1")
    job = s.json("POST", "/v1/jobs", {**UCB, "options": {}})[2]["id"]
    peak = 0
    while True:
        try:
            peak = max(peak, os.path.getsize(s.db + "-wal"))
        except OSError:
            pass
        status, body = s.try_json("GET", f"/v1/jobs/{job}")
        if status == 200 and body["status"] in ("done", "failed", "cancelled"):
            break
        time.sleep(0.05)
    evaluations = body["progress"]["evaluations"]
    db_size = os.path.getsize(s.db)
    s.stop()
    stored = {}
    for size in ("2m", "3m"):
        volume = mount_tmpfs(size)
        try:
            v = Server(binary, "--workers", "1", db=os.path.join(volume, "raceline.db"))
            j = v.json("POST", "/v1/jobs", {**UCB, "options": {}})[2]["id"]
            end = v.wait_end(j, timeout=600)
            stored[size] = end["status"] if end else None
            v.stop()
        finally:
            umount(volume)
    print(f"WAL: a default job (UCB, {evaluations} evaluations) grew the WAL to {peak / 1024:.0f} KiB at most "
          f"(database file {db_size / 1024:.0f} KiB); on a tmpfs of " +
          ", ".join(f"{k}B it ended {v}" for k, v in stored.items()))


class Postgres:
    """A private PostgreSQL server (initdb, pg_ctl as the postgres user)."""

    def __init__(self, bindir):
        self.bin = bindir
        self.dir = tempfile.mkdtemp(prefix="raceline-pg-")
        subprocess.run(["chown", "-R", "postgres:postgres", self.dir], check=True)
        self.data = os.path.join(self.dir, "data")
        self.pglog = os.path.join(self.dir, "postgres.log")
        self.run("initdb", "-D", self.data, "-A", "trust", "-U", "postgres", "-E", "UTF8", "--no-sync")
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            self.port = sock.getsockname()[1]
        self.options = f"-p {self.port} -k {self.dir} -h 127.0.0.1 -F -c max_connections=200"
        self.start()
        self.url = f"postgres://postgres@127.0.0.1:{self.port}/postgres"

    def run(self, tool, *args):
        subprocess.run(["runuser", "-u", "postgres", "--", os.path.join(self.bin, tool), *args],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def ctl(self, *args):
        self.run("pg_ctl", "-D", self.data, *args)

    def start(self):
        self.ctl("-o", self.options, "-l", self.pglog, "-w", "-t", "60", "start")

    def stop(self, mode="fast"):
        self.ctl("-m", mode, "-w", "stop")

    def restart(self):
        self.ctl("-m", "fast", "-o", self.options, "-l", self.pglog, "-w", "-t", "60", "restart")

    def close(self):
        try:
            self.stop("immediate")
        except subprocess.CalledProcessError:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def pg_outage_run(binary, pg_bin, outages):
    """Jobs on PostgreSQL through restarts and outages shorter than the retry window."""
    bodies = [{**UCB, "options": {**EI, "seed": 400 + k}} for k in range(2)]
    reference = uninterrupted(binary, bodies)
    for outage in outages:
        pg = Postgres(pg_bin)
        try:
            s = Server(binary, "--workers", "2", "--db-retry-seconds", "10", db=pg.url)
            ids = [s.json("POST", "/v1/jobs", b)[2]["id"] for b in bodies]
            for i in ids:
                while (s.try_json("GET", f"/v1/jobs/{i}")[1] or {}).get("progress", {}).get("evaluations", 0) < 3:
                    time.sleep(0.02)
            honest, slowest = None, 0.0
            t0 = time.monotonic()
            if outage == 0:
                pg.restart()
                what = "pg_ctl restart -m fast"
            else:
                pg.stop()
                down = time.monotonic()
                while time.monotonic() - down < outage:
                    t = time.monotonic()
                    status, _ = s.try_json("GET", "/healthz", timeout=15)
                    slowest = max(slowest, time.monotonic() - t)
                    if honest is None and status == 503:
                        honest = time.monotonic() - down
                    t = time.monotonic()
                    s.try_json("GET", "/v1/jobs", timeout=15)
                    slowest = max(slowest, time.monotonic() - t)
                    time.sleep(0.05)
                pg.start()
                what = f"an outage of {outage} s (pg_ctl stop -m fast, start)"
            back = None
            while time.monotonic() - t0 < 60:
                status, h = s.try_json("GET", "/healthz")
                if status == 200 and h["status"] == "ok":
                    back = time.monotonic() - t0
                    break
                time.sleep(0.05)
            ends = [s.wait_end(i, timeout=300) for i in ids]
            lost = sum(1 for e, r in zip(ends, reference) if not same_result(e, r))
            workers = sum(1 for n in s.threads() if n.startswith("raceline-worker"))
            code = stop_code(s)
            print(f"PostgreSQL, {what} while 2 EI jobs ran (retries 10 s): {lost}/2 lost; "
                  + (f"/healthz 503 after {honest if honest is None else round(honest, 3)} s, "
                     f"slowest answer during it {slowest:.2f} s; " if outage else "")
                  + f"ok again {back if back is None else round(back, 2)} s after the fault began; "
                  f"{workers}/2 worker threads alive; SIGTERM exit {code}")
        finally:
            pg.close()


def stop_code(s):
    s.proc.terminate()
    try:
        code = s.proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        s.proc.kill()
        code = s.proc.wait()
    s.log.close()
    shutil.rmtree(s.dir, ignore_errors=True)
    return code


def pg_sigterm_run(binary, pg_bin):
    pg = Postgres(pg_bin)
    try:
        api = Server(binary, "--workers", "0", db=pg.url)
        api.json("POST", "/v1/jobs", {**UCB, "options": SMALL})
        first = stop_code(api)
        node = Server(binary, "--workers", "1", db=pg.url)
        node.wait_end(node.json("POST", "/v1/jobs", {**UCB, "options": SMALL})[2]["id"])
        pg.restart()
        time.sleep(1)
        second = stop_code(node)
        print(f"PostgreSQL, SIGTERM: serve --workers 0 exited {first}; serve --workers 1 after a "
              f"database restart exited {second}")
    finally:
        pg.close()


def healthy_warnings_run(binary, jobs):
    s = Server(binary, "--workers", "2")
    opts = {"method": "bo", "acquisition": "random", "initial": 2, "iterations": 1, "fine_points": 20000}
    ids = [s.json("POST", "/v1/jobs", {**UCB, "options": {**opts, "seed": 500 + k}})[2]["id"] for k in range(jobs)]
    done = sum(1 for i in ids if (s.wait_end(i) or {}).get("status") == "done")
    log = s.log_text()
    s.stop()
    print(f"healthy server, {jobs} jobs with fine_points 20000 on 2 workers: {done} done, "
          f"{log.count(' WARN ')} warnings, {log.count('no longer this worker')} 'no longer this worker's'")


def bearer_run(binary):
    s = Server(binary, "--token", "tok", "--private")
    codes = {a: s.request("GET", "/v1/jobs", headers={"Authorization": a})[0]
             for a in ("Bearer tok", "bearer tok", "BEARER tok", "Bearer TOK")}
    s.stop()
    print(f"bearer scheme: {codes}")


def circle(n):
    import math
    pts = [[round(200 * math.cos(2 * math.pi * i / n), 4), round(200 * math.sin(2 * math.pi * i / n), 4)]
           for i in range(n)]
    return {"name": "circle", "center_line": pts, "width": 10.0}


def big_track_run(binary):
    s = Server(binary, "--workers", "0", "--max-body-bytes", "8000000")
    status, _, body = s.json("POST", "/v1/jobs", {"track": circle(100_000), "vehicle": "f110", "options": SMALL})
    refused = f"{status} {body['error']['field']}" if body and "error" in body else status
    costs = []
    for n in (2_500, 5_000, 10_000):
        job = s.json("POST", "/v1/jobs", {"track": circle(n), "vehicle": "f110", "options": SMALL})[2]["id"]
        cpu, t = s.cpu_seconds(), time.monotonic()
        code = s.request("GET", f"/v1/jobs/{job}/geometry", timeout=300)[0]
        costs.append(f"{n} points {code} in {time.monotonic() - t:.2f} s, {s.cpu_seconds() - cpu:.2f} s CPU")
    s.stop()
    print(f"track size: 100,000 points answered {refused}; GET /geometry: " + "; ".join(costs))


def raw_errors_run(binary):
    s = Server(binary, "--workers", "1")
    many = "".join(f"X-H{i}: a\r\n" for i in range(2000))
    cases = {
        "duplicate Content-Length": b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\n{}",
        "Transfer-Encoding: gzip": b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip\r\n\r\n",
        "garbage request line": b"GARBAGE\r\n\r\n",
        "NUL in a header": b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a\0b\r\n\r\n",
        "2,000 headers": f"GET /healthz HTTP/1.1\r\nHost: x\r\n{many}\r\n".encode(),
    }
    out = []
    for what, raw in cases.items():
        c = socket.create_connection((s.host, s.port), timeout=10)
        try:
            c.sendall(raw)
        except OSError:
            pass
        data = b""
        try:
            while True:
                chunk = c.recv(65536)
                if not chunk:
                    break
                data += chunk
        except OSError:
            pass
        c.close()
        head, _, body = data.partition(b"\r\n\r\n")
        status = head.split(b" ")[1].decode() if b" " in head else "?"
        try:
            code = json.loads(body)["error"]["code"]
        except ValueError:
            code = f"no JSON body ({len(body)} bytes)"
        out.append(f"{what} {status} {code}")
    s.stop()
    print("unparsable requests: " + "; ".join(out))


RUNS = ["load", "slow", "fault", "restart", "log_full", "disk_full", "wal", "pg_outage", "pg_sigterm",
        "warnings", "bearer", "big_track", "raw_errors"]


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
    p.add_argument("--pg-bin", default="/usr/lib/postgresql/15/bin")
    p.add_argument("--outages", default="0,5.7", help="PostgreSQL outages (s; 0: a fast restart)")
    p.add_argument("--runs", default=",".join(RUNS), help="which runs, of " + ",".join(RUNS))
    a = p.parse_args()
    runs = a.runs.split(",")
    todo = {
        "load": lambda: load_run(a.binary, a.clients, a.jobs_per_client),
        "slow": lambda: slow_client_run(a.binary, a.idle, a.slowloris, a.open_files),
        "fault": lambda: fault_run(a.binary, a.lock_seconds),
        "restart": lambda: restart_run(a.binary, a.kill_at),
        "log_full": lambda: log_full_run(a.binary, 4),
        "disk_full": lambda: disk_full_run(a.binary, 15),
        "wal": lambda: wal_headroom_run(a.binary),
        "pg_outage": lambda: pg_outage_run(a.binary, a.pg_bin, [float(x) for x in a.outages.split(",")]),
        "pg_sigterm": lambda: pg_sigterm_run(a.binary, a.pg_bin),
        "warnings": lambda: healthy_warnings_run(a.binary, 13),
        "bearer": lambda: bearer_run(a.binary),
        "big_track": lambda: big_track_run(a.binary),
        "raw_errors": lambda: raw_errors_run(a.binary),
    }
    try:
        for name in RUNS:
            if name in runs:
                todo[name]()
    finally:
        # No server outlives the run, whatever failed.
        for proc in STARTED:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


if __name__ == "__main__":
    main()

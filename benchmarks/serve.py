"""`graspplan serve` under load: /select latency with 1 and 8 clients, beside the CLI per call.

    python benchmarks/serve.py [--quick]

One run measures, on this machine:

1. /select for the hammer on a table (object pose "0.45 0.05 0.015 0.9659 0 0 0.2588", panda,
   table 0, 32 candidates, a different seed per request): p50 / p99 latency and throughput with
   1 and with 8 concurrent clients (persistent HTTP/1.1 connections), for the two concurrency
   models — worker processes (``--workers 2``) and threads with per-thread robot copies
   (``--workers 0``) — beside the same selections run in this process (the work itself) and
   the CLI per call (``graspplan select … --json``, a fresh process each time); the two servers
   and the in-process reference are measured in interleaved rounds (the machine is shared);
2. 10 000 requests from 8 clients with 0 errors: a cheap mix (/health, /objects,
   /objects/hammer/clusters, /sample, /classify) with every 100th request a /select;
3. 1000 malformed requests from a seeded generated corpus, all answered 4xx, the server up after.

Targets (issue 14): p50 <= 30 ms with one client; throughput with 8 clients >= 1.8x one client.
"""

from __future__ import annotations

import os

# one BLAS thread everywhere, as the service's worker processes have (graspplan.serve.workers):
# the in-process reference and the threads mode are then measured in the same configuration
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import http.client  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POSE = "0.45 0.05 0.015 0.9659 0 0 0.2588"
SELECT = {"object": "hammer", "robot": "panda", "object_pose": POSE, "table": 0.0}


# ------------------------------------------------------------------------------ the server
def start_server(workers: int, timeout: float = 180.0):
    """A ``graspplan serve`` subprocess on a free loopback port; (process, host, port)."""
    cmd = [sys.executable, "-m", "graspplan", "serve", "--host", "127.0.0.1", "--port", "0",
           "--robot", "panda", "--workers", str(workers)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = [None]

    def read():
        line[0] = proc.stdout.readline()

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout)
    if not line[0] or "listening on" not in line[0]:
        proc.kill()
        raise SystemExit(f"the server did not start: {line[0]!r} {proc.stderr.read()[-2000:]}")
    hostport = line[0].split("http://", 1)[1].split()[0]
    host, port = hostport.rsplit(":", 1)
    return proc, host, int(port)


def stop_server(proc) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class Conn:
    """One client: a persistent HTTP/1.1 connection."""

    def __init__(self, host, port):
        self.c = http.client.HTTPConnection(host, port, timeout=120)

    def call(self, method, path, body=None, raw: bytes | None = None, headers=None):
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        h = {"Content-Type": "application/json", **(headers or {})}
        try:
            self.c.request(method, path, body=data, headers=h)
            r = self.c.getresponse()
            payload = r.read()
        except (http.client.HTTPException, OSError):
            self.c.close()  # the server closed the connection (e.g. after a 413): reconnect
            self.c.connect()
            self.c.request(method, path, body=data, headers=h)
            r = self.c.getresponse()
            payload = r.read()
        if r.getheader("connection", "").lower() == "close":
            self.c.close()
        return r.status, payload


def run_clients(host, port, n_clients: int, jobs: list, *, timeout: float = 1800.0):
    """Send ``jobs`` ((method, path, body)) from ``n_clients`` threads; (latencies [s] in job
    order, statuses, wall time [s]).
    """
    lat = [0.0] * len(jobs)
    status = [0] * len(jobs)
    work = [0.0] * len(jobs)  # the selection's own elapsed_s, when the answer has one
    nxt = iter(range(len(jobs)))
    lock = threading.Lock()

    def worker():
        c = Conn(host, port)
        while True:
            with lock:
                i = next(nxt, None)
            if i is None:
                return
            m, p, b = jobs[i]
            t0 = time.perf_counter()
            try:
                status[i], payload = c.call(m, p, b)
            except Exception:  # noqa: BLE001 - counted as an error
                status[i], payload = -1, b""
            lat[i] = time.perf_counter() - t0
            if p == "/select" and status[i] == 200:
                work[i] = json.loads(payload)["elapsed_s"]

    threads = [threading.Thread(target=worker, daemon=True) for _ in range(n_clients)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout)
    run_clients.work = np.array(work)
    return np.array(lat), np.array(status), time.perf_counter() - t0


def select_jobs(n: int, seed0: int, **extra):
    return [("POST", "/select", {**SELECT, "seed": seed0 + i, **extra}) for i in range(n)]


# ------------------------------------------------------------------------------ malformed
def malformed_corpus(n: int, rng: np.random.Generator) -> list:
    """``n`` bad requests (method, path, raw body bytes or None, headers), seeded."""
    good = {"object": "hammer", "robot": "panda", "object_pose": [0.45, 0.05, 0.015, 1, 0, 0, 0]}

    def pick(seq):  # not rng.choice: numpy strings drop trailing NULs
        return seq[int(rng.integers(len(seq)))]

    def mutate():
        b = json.loads(json.dumps(good))
        k = int(rng.integers(16))
        if k == 0:
            b["object_pose"] = [float(x) for x in rng.normal(size=int(rng.integers(8, 12)))]
        elif k == 1:
            b["object_pose"] = [0.4, 0, 0, 2.0, 0, 0, 0]  # not a unit quaternion
        elif k == 2:
            b["object"] = pick(["mug", "", "../../etc/passwd", "hammer\x00", "hammer "])
        elif k == 3:
            b["robot"] = pick(["franka", "/etc/passwd", "robots/panda.toml"])
        elif k == 4:
            b["clusters"] = ["nope"]
        elif k == 5:
            b["n"] = pick([0, -1, -10**9])
        elif k == 6:
            b["candidates"] = pick([0, 10**6, -3])
        elif k == 7:
            b["object_pose"] = "1 2 three 4 5 6 7"
        elif k == 8:
            b[pick(["object-pose", "floor", "file", "__proto__"])] = 1
        elif k == 9:
            del b["object_pose"]
        elif k == 10:
            b["table"] = "low"
        elif k == 11:
            b["q_current"] = [0.0] * int(rng.integers(0, 10))
        elif k == 12:
            b["base"] = [0, 0, 0, 0, 0, 0, 0]
        elif k == 13:
            b["seed"] = -1
        elif k == 14:
            b["pregrasp_offset"] = pick([-0.1, 5.0])
        else:
            b["object_pose"] = {"x": 1}
        return b

    out = []
    for i in range(n):
        k = i % 10
        if k < 5:
            out.append(("POST", "/select", json.dumps(mutate()).encode(), None))
        elif k == 5:  # broken JSON: truncated, garbage bytes, NaN
            s = json.dumps(good).encode()
            choice = int(rng.integers(4))
            raw = [s[: int(rng.integers(1, len(s)))], bytes(rng.integers(0, 256, 64).tolist()),
                   s.replace(b"0.45", b"NaN"), b"[]"][choice]
            out.append(("POST", "/select", raw, None))
        elif k == 6:  # the other endpoints
            path, body = [("/sample", {"object": "hammer", "n": 0}),
                          ("/classify", {"object": "hammer", "poses": [[1, 2, 3]]}),
                          ("/classify", {"object": "hammer", "poses": [[0] * 7]}),
                          ("/reach", {"robot": "panda"}),
                          ("/reach", {"target": [0.5, 0, 0.3, 1, 0, 0, 0], "rate": 1e9}),
                          ("/scene", {"obstacles": [{"kind": "mesh", "pose": [0, 0, 0, 1, 0, 0, 0],
                                                     "file": "../../../etc/passwd"}]}),
                          ("/scene", {"obstacles": [{"kind": "box", "pose": [0, 0, 0, 1, 0, 0, 0],
                                                     "size": [1, -1, 1]}]}),
                          ("/scene", {"obstacles": [{"kind": "teapot",
                                                     "pose": [0, 0, 0, 1, 0, 0, 0]}]}),
                          ][int(rng.integers(8))]
            out.append(("POST", path, json.dumps(body).encode(), None))
        elif k == 7:  # too large
            out.append(("POST", "/classify", b'{"poses": [' + b"[0,0,0,1,0,0,0]," * 80_000
                        + b"[0,0,0,1,0,0,0]]}", None))
        elif k == 8:  # wrong paths, methods, objects
            m, p = [("GET", "/select"), ("DELETE", "/scene"), ("GET", "/nope"),
                    ("GET", "/objects/mug/clusters"), ("GET", "/objects/%2e%2e%2fetc/clusters"),
                    ("PUT", "/objects")][int(rng.integers(6))]
            out.append((m, p, None, None))
        else:  # wrong content type
            out.append(("POST", "/sample", b"object=hammer&n=3",
                        {"Content-Type": "application/x-www-form-urlencoded"}))
    return out


# ------------------------------------------------------------------------------ reporting
def pct(a, q):
    return float(np.percentile(a, q)) * 1e3


class Mode:
    """One running server and what was measured on it, accumulated over the rounds."""

    def __init__(self, workers: int):
        self.proc, self.host, self.port = start_server(workers)
        run_clients(self.host, self.port, 2, select_jobs(6, 10**6))  # warm both workers
        self.l1, self.work1, self.l8, self.lh = [], [], [], []
        self.wall1 = self.wall8 = 0.0

    def round(self, n1: int, n8: int, seed: int) -> None:
        l1, s1, w1 = run_clients(self.host, self.port, 1, select_jobs(n1, seed))
        self.work1 += list(run_clients.work)
        l8, s8, w8 = run_clients(self.host, self.port, 8, select_jobs(n8, seed + n1))
        assert np.all(s1 == 200) and np.all(s8 == 200), (s1, s8)
        lh, _, _ = run_clients(self.host, self.port, 1, [("GET", "/health", None)] * 20)
        self.l1 += list(l1)
        self.l8 += list(l8)
        self.lh += list(lh)
        self.wall1 += w1
        self.wall8 += w8

    def fast_round(self, n1: int, seed: int) -> None:
        """1 client, the same request with ``"clearance": false`` (no distances)."""
        l1, s1, _ = run_clients(self.host, self.port, 1, select_jobs(n1, seed, clearance=False))
        assert np.all(s1 == 200), s1
        self.lfast = getattr(self, "lfast", []) + list(l1)

    def summary(self) -> dict:
        l1, l8 = np.array(self.l1), np.array(self.l8)
        return {"p50_1": pct(l1, 50), "p99_1": pct(l1, 99), "thr_1": len(l1) / self.wall1,
                "p50_8": pct(l8, 50), "p99_8": pct(l8, 99), "thr_8": len(l8) / self.wall8,
                "work_1": pct(self.work1, 50), "overhead_1": pct(l1 - np.array(self.work1), 50),
                "health_1": pct(self.lh, 50)}


class InProcess:
    """The same selections in this process (the work itself, no HTTP)."""

    def __init__(self):
        from graspplan.menu import GraspMenu
        from graspplan.quaternion import parse_pose
        from graspplan.robot import load_robot
        from graspplan.selector import GraspSelector

        self.menu = GraspMenu.load(ROOT / "models")
        self.sel = GraspSelector(self.menu, load_robot("panda"), obj="hammer", table=0.0)
        self.pose = parse_pose(POSE)

    def run(self, n: int, seed: int) -> list:
        out = []
        for i in range(n):
            t0 = time.perf_counter()
            self.sel.select(self.pose, rng=np.random.default_rng(seed + i))
            out.append(time.perf_counter() - t0)
        return out


def copy_cost(menu) -> None:
    """What a copy per request would cost: a Robot (its pin.Data; the Pinocchio model is cached
    per file) and a selector (its reach sphere and manipulability reference).
    """
    from graspplan.robot import load_robot
    from graspplan.selector import GraspSelector

    t0 = time.perf_counter()
    robots = [load_robot("panda") for _ in range(20)]
    t_robot = (time.perf_counter() - t0) / 20
    t0 = time.perf_counter()
    for r in robots[:5]:
        GraspSelector(menu, r, obj="hammer", table=0.0)
    t_sel = (time.perf_counter() - t0) / 5
    print(f"a copy per request would add: load_robot (cached model) {t_robot * 1e3:.2f} ms + "
          f"GraspSelector() {t_sel * 1e3:.1f} ms; the service keeps one per worker instead")


def cli_per_call(k: int) -> np.ndarray:
    cmd = [sys.executable, "-m", "graspplan", "select", "models/hammer.json", "--robot", "panda",
           "--object-pose", POSE, "--table", "0", "--json"]
    out = []
    for _ in range(k):
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
        out.append(time.perf_counter() - t0)
        assert r.returncode == 0, r.stderr
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer requests (a smoke run)")
    args = ap.parse_args()
    n1, n8 = (20, 40) if args.quick else (100, 200)
    n_mix, n_bad = (1000, 200) if args.quick else (10_000, 1000)
    print(f"graspplan serve benchmark ({os.cpu_count()} cores; /select hammer on a table, "
          f"panda, 32 candidates; {n1} requests with 1 client, {n8} with 8)")
    print("load average at the start (the machine is shared): "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))

    cli = cli_per_call(3)
    inproc = InProcess()
    copy_cost(inproc.menu)
    procs, thrs = Mode(2), Mode(0)
    ref_t: list = []
    try:
        # the two models and the in-process reference in interleaved rounds: the machine is
        # shared, and its load drifts over a run
        rounds = 2 if args.quick else 4
        for r in range(rounds):
            seed = r * (n1 + n8) // rounds
            for m in (procs, thrs) if r % 2 == 0 else (thrs, procs):
                m.round(n1 // rounds, n8 // rounds, seed)
            procs.fast_round(n1 // rounds, seed)
            ref_t += inproc.run(n1 // rounds, seed)
    except BaseException:
        stop_server(procs.proc)
        stop_server(thrs.proc)
        raise
    stop_server(thrs.proc)
    res, thr, ref = procs.summary(), thrs.summary(), np.array(ref_t)
    proc, host, port = procs.proc, procs.host, procs.port
    try:
        print(f"\n{'':34s}{'p50 1 cl':>10s}{'p99 1 cl':>10s}{'p50 8 cl':>10s}{'p99 8 cl':>10s}"
              f"{'req/s 1':>9s}{'req/s 8':>9s}{'8 vs 1':>8s}")
        for name, r in (("serve --workers 2 (processes)", res),
                        ("serve --workers 0 (threads)", thr)):
            print(f"{name:34s}{r['p50_1']:8.1f}ms{r['p99_1']:8.1f}ms{r['p50_8']:8.1f}ms"
                  f"{r['p99_8']:8.1f}ms{r['thr_1']:9.1f}{r['thr_8']:9.1f}"
                  f"{r['thr_8'] / r['thr_1']:7.2f}x")
        print(f"{'in-process GraspSelector.select':34s}{pct(ref, 50):8.1f}ms{pct(ref, 99):8.1f}ms"
              f"{'':20s}{1 / np.mean(ref):9.1f}")
        print(f"{'CLI per call (3 calls)':34s}{np.median(cli) * 1e3:8.0f}ms"
              f"{np.max(cli) * 1e3:8.0f}ms{'':20s}{1 / np.median(cli):9.2f}")
        lf = np.array(procs.lfast)
        label = 'processes, "clearance": false'
        print(f"{label:34s}{pct(lf, 50):8.1f}ms{pct(lf, 99):8.1f}ms"
              f"{'':20s}{len(lf) / lf.sum():9.1f}   (no distances for the top n)")
        for name, r in (("processes", res), ("threads", thr)):
            print(f"{name}, 1 client: the selection itself (elapsed_s) p50 {r['work_1']:.1f} ms; "
                  f"the service around it (latency - elapsed_s) p50 {r['overhead_1']:.1f} ms; "
                  f"GET /health p50 {r['health_1']:.2f} ms")
        print(f"\nprocesses vs threads with 8 clients: {res['thr_8'] / thr['thr_8']:.2f}x the "
              f"throughput; CLI per call / serve p50 (1 client): "
              f"{np.median(cli) * 1e3 / res['p50_1']:.1f}x; serve p50 - in-process p50: "
              f"{res['p50_1'] - pct(ref, 50):+.1f} ms")
        print(f"target p50 <= 30 ms with one client: {'met' if res['p50_1'] <= 30 else 'NOT met'}"
              f" ({res['p50_1']:.1f} ms); target 8-client throughput >= 1.8x one client: "
              f"{'met' if res['thr_8'] / res['thr_1'] >= 1.8 else 'NOT met'} "
              f"({res['thr_8'] / res['thr_1']:.2f}x)")

        # ---- 10 000 requests, 0 errors
        poses = [[0.13, 0.0, 0.0, 0.7071, 0.0, -0.7071, 0.0], [0.0, 0.0, 0.0, 1, 0, 0, 0]] * 3
        cheap = [("GET", "/health", None), ("GET", "/objects", None),
                 ("GET", "/objects/hammer/clusters", None),
                 ("POST", "/sample", {"object": "hammer", "n": 10}),
                 ("POST", "/classify", {"object": "hammer", "poses": poses})]
        jobs = [("POST", "/select", {**SELECT, "seed": i}) if i % 100 == 99 else cheap[i % 5]
                for i in range(n_mix)]
        lat, st, wall = run_clients(host, port, 8, jobs)
        errors = int(np.sum(st != 200))
        print(f"\n{n_mix} requests from 8 clients (cheap mix: /health, /objects, /clusters, "
              f"/sample, /classify; every 100th a /select): {errors} errors, {wall:.1f} s, "
              f"{n_mix / wall:.0f} req/s, p50 {pct(lat, 50):.1f} ms, p99 {pct(lat, 99):.1f} ms")

        # ---- malformed corpus
        corpus = malformed_corpus(n_bad, np.random.default_rng(14))
        c = Conn(host, port)
        codes = []
        for m, p, raw, h in corpus:
            try:
                codes.append(c.call(m, p, raw=raw, headers=h)[0])
            except Exception:  # noqa: BLE001 - counted
                codes.append(-1)
        codes = np.array(codes)
        bad = int(np.sum((codes < 400) | (codes >= 500)))
        up = c.call("GET", "/health")[0] == 200 and proc.poll() is None
        kinds = {int(k): int(v) for k, v in zip(*np.unique(codes, return_counts=True))}
        print(f"{n_bad} malformed requests: {n_bad - bad} answered 4xx, {bad} not "
              f"(status counts {kinds}); server up after: {up}")
    finally:
        stop_server(proc)
    print("load average at the end: " + " ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Streams through a rolling restart: 64 streams at 90 fps (`mixmatch bench --resume-every`)
across three mixmatch-server replicas while every replica in turn is stopped (SIGTERM: it
drains, its streams get a final resume point and end), started again on the same ports and
given time to come back, one after the other. The streams resume on the other replicas.

Two ways in front of the replicas: HAProxy (deploy/proxy/haproxy.cfg, its /ready checks) and
the client's own round robin (--lb round_robin over ipv4:A,B,C). For each, a run without
restarts first (the baseline, same load), then the rolling restart. Per run: frames sent and
answered (lost = sent - answered; every frame sent again after a resume is counted once),
resumes, the longest gap between two answers of a stream, end-to-end p99 and max (from each
frame's due time, so an outage shows), and the largest joint step into the first answer after a
resume (the seam) beside the largest elsewhere.

Usage: scripts/bench-rolling-restart.py [--streams 64] [--fps 90] [--duration 30]
  [--resume-every 90] [--modes haproxy,round_robin] [--json OUT]
Environment: MIXMATCH_BUILD_DIR (default build/release).
"""
import argparse
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path, pattern, proc, seconds=30):
    deadline = time.time() + seconds
    while time.time() < deadline:
        text = path.read_text() if path.exists() else ""
        m = re.search(pattern, text)
        if m:
            return m
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise RuntimeError("%s: no %r\n%s" % (path, pattern, path.read_text()[-2000:]))


class Replica:
    def __init__(self, server, work, i):
        self.server, self.work, self.i = server, work, i
        self.port, self.metrics = free_port(), free_port()
        self.proc = None
        self.starts = 0

    def start(self):
        self.starts += 1
        self.log = self.work / ("replica%d-%d.log" % (self.i, self.starts))
        self.proc = subprocess.Popen(
            [self.server, "--models", str(ROOT / "models"), "--host", "127.0.0.1",
             "--port", str(self.port), "--metrics-port", str(self.metrics),
             "--drain-timeout", "10s"],
            stdout=open(self.log, "w"), stderr=subprocess.STDOUT)
        wait_for(self.log, r"models serving: [1-9]", self.proc)

    def stop(self):
        t0 = time.time()
        self.proc.send_signal(signal.SIGTERM)
        code = self.proc.wait(timeout=30)
        return time.time() - t0, code

    def addr(self):
        return "127.0.0.1:%d" % self.port


def run(client, target, lb, args, restart=None):
    cmd = [client, "--server", target, "--json"] + (["--lb", lb] if lb else []) + [
        "bench", "--streams", str(args.streams), "--fps", str(args.fps), "--duration",
        "%ds" % args.duration, "--warmup", "2s", "--model", "sbu-online", "--label", "hugging",
        "--resume-every", str(args.resume_every)]
    bench = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    events = []
    if restart is not None:
        events = restart()
    out, err = bench.communicate(timeout=args.duration + 120)
    if bench.returncode not in (0, 9) or not out.strip():
        raise RuntimeError("bench exited %d\n%s%s" % (bench.returncode, out, err))
    return json.loads(out), events


def row(name, r):
    res = r.get("resume", {})
    lost = r["frames_sent"] - r["frames_received"]
    return ("| %s | %d | %d | %d | %d | %d | %.1f | %.2f | %.1f | %.2f | %.2f | %.2f / %.2f |" % (
        name, r["frames_sent"], r["frames_received"], lost, r["frames_dropped"],
        res.get("resumes", 0), res.get("longest_gap_ms", 0), r["latency_ms"]["p99"],
        r["latency_ms"]["max"], 100 * res.get("seam_joint_jump_max_m", 0),
        100 * max(0.0, res.get("seam_excess_max_m", 0)),
        100 * res.get("other_joint_step_p99_m", 0), 100 * res.get("other_joint_step_max_m", 0)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--streams", type=int, default=64)
    ap.add_argument("--fps", type=float, default=90)
    ap.add_argument("--duration", type=int, default=30)
    ap.add_argument("--resume-every", type=int, default=90)
    ap.add_argument("--modes", default="haproxy,round_robin")
    ap.add_argument("--json")
    args = ap.parse_args()
    build = pathlib.Path(os.environ.get("MIXMATCH_BUILD_DIR", ROOT / "build/release"))
    server, client = build / "server/mixmatch-server", build / "client/mixmatch"
    for b in (server, client):
        if not b.exists():
            sys.exit("%s not found: build it first" % b)
    modes = args.modes.split(",")
    haproxy = shutil.which("haproxy")
    if "haproxy" in modes and haproxy is None:
        sys.exit("haproxy is not installed (apt-get install haproxy)")
    print("load: %s" % open("/proc/loadavg").read().strip(), flush=True)
    results = {}
    lines = ["| run | frames sent | answered | lost | dropped | resumes | longest gap (ms) | "
             "p99 (ms) | max (ms) | seam step max (cm) | seam step beyond its neighbours (cm) | "
             "other steps p99 / max (cm) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        work = pathlib.Path(tmp)
        replicas = [Replica(str(server), work, i) for i in (1, 2, 3)]
        procs = []
        try:
            for r in replicas:
                r.start()
            env = dict(os.environ)
            proxy = "127.0.0.1:%d" % free_port()
            env["MIXMATCH_PROXY_BIND"] = proxy
            for r in replicas:
                env["MIXMATCH_REPLICA_%d" % r.i] = r.addr()
                env["MIXMATCH_REPLICA_%d_METRICS_PORT" % r.i] = str(r.metrics)
            if "haproxy" in modes:
                h = subprocess.Popen([haproxy, "-f", str(ROOT / "deploy/proxy/haproxy.cfg")],
                                     env=env, stdout=open(work / "haproxy.log", "w"),
                                     stderr=subprocess.STDOUT)
                procs.append(h)
                time.sleep(1.5)

            def rolling():
                events = []
                time.sleep(2 + args.duration * 0.15)  # warm-up, then some steady state
                gap = args.duration * 0.6 / len(replicas)
                for r in replicas:
                    t0 = time.time()
                    took, code = r.stop()
                    r.start()
                    events.append({"replica": r.i, "stop_seconds": round(took, 3),
                                   "exit_code": code,
                                   "down_seconds": round(time.time() - t0, 3)})
                    print("  replica %d: stopped in %.2f s (exit %d), serving again after "
                          "%.2f s" % (r.i, took, code, time.time() - t0), flush=True)
                    time.sleep(max(0.0, gap - (time.time() - t0)))
                return events

            for mode in modes:
                target, lb = (proxy, None) if mode == "haproxy" else (
                    "ipv4:" + ",".join(r.addr() for r in replicas), "round_robin")
                for kind in ("baseline", "rolling restart"):
                    print("== %s, %s: %d streams at %g fps for %d s" % (
                        mode, kind, args.streams, args.fps, args.duration), flush=True)
                    r, events = run(str(client), target, lb, args,
                                    rolling if kind != "baseline" else None)
                    results["%s %s" % (mode, kind)] = {"bench": r, "restarts": events}
                    lines.append(row("%s, %s" % (mode, kind), r))
                    print(lines[-1], flush=True)
        finally:
            for p in procs:
                p.terminate()
            for r in replicas:
                if r.proc is not None and r.proc.poll() is None:
                    r.proc.send_signal(signal.SIGTERM)
                    r.proc.wait(timeout=30)
    print("\n".join(lines))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()

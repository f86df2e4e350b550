#!/usr/bin/env python3
"""Streams across replicas: deploy/proxy/haproxy.cfg in front of three mixmatch-server
processes spreads the streams of one client connection over all three, and so does the
client's own round robin (`mixmatch --lb round_robin`) over the three addresses.

Usage: haproxy_test.py MIXMATCH_SERVER_BINARY MIXMATCH_CLIENT_BINARY REPOSITORY_ROOT
Starts the servers on free loopback ports with the repository's models, HAProxy on another,
runs `mixmatch bench` (9 streams at 90 fps for 2 s over one connection) through HAProxy, then
with `--lb round_robin` against `ipv4:A,B,C`, and requires every frame answered and every
replica to have served streams both times. Then a replica is drained (SIGTERM) under a bench
whose streams resume (--resume-every): HAProxy must take it out of the rotation (its /ready
check), its streams must resume on the others, and every frame must still be answered.
Exit 77 (skipped)
without haproxy, unless $CI is "true" or $MIXMATCH_REQUIRE_SBU is 1 (.ci/run).
"""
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


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path, pattern, proc, seconds=60):
    deadline = time.time() + seconds
    while time.time() < deadline:
        m = re.search(pattern, path.read_text())
        if m:
            return m
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise RuntimeError("%s: no %r\n%s" % (path, pattern, path.read_text()))


def main():
    server, client, root = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
    haproxy = shutil.which("haproxy")
    if haproxy is None:
        required = os.environ.get("CI") == "true" or os.environ.get("MIXMATCH_REQUIRE_SBU") == "1"
        print(("FAIL: " if required else "SKIP: ") + "haproxy is not installed")
        sys.exit(1 if required else 77)
    procs = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        try:
            env = dict(os.environ)
            for i in (1, 2, 3):
                log = tmp / ("server%d.log" % i)
                p = subprocess.Popen([server, "--port=0", "--metrics-port=0",
                                      "--models=%s" % (root / "models"), "--drain-timeout=2s"],
                                     stdout=open(log, "w"), stderr=subprocess.STDOUT)
                procs.append(p)
                m = wait_for(log, r"listening on (127\.0\.0\.1:\d+)", p)
                wait_for(log, r"models serving: [1-9]", p)
                env["MIXMATCH_REPLICA_%d" % i] = m.group(1)
                env["MIXMATCH_REPLICA_%d_METRICS_PORT" % i] = wait_for(
                    log, r"metrics on http://[^:]+:(\d+)/", p).group(1)
            proxy = "127.0.0.1:%d" % free_port()
            env["MIXMATCH_PROXY_BIND"] = proxy
            check = subprocess.run([haproxy, "-c", "-f", str(root / "deploy/proxy/haproxy.cfg")],
                                   env=env, capture_output=True, text=True)
            if check.returncode != 0:
                print("FAIL: haproxy -c:\n" + check.stdout + check.stderr)
                return 1
            hlog = tmp / "haproxy.log"
            h = subprocess.Popen([haproxy, "-f", str(root / "deploy/proxy/haproxy.cfg")], env=env,
                                 stdout=open(hlog, "w"), stderr=subprocess.STDOUT)
            procs.append(h)
            deadline = time.time() + 20
            while subprocess.run([client, "--server", proxy, "--retries", "1", "--timeout", "1",
                                  "health"], capture_output=True).returncode != 0:
                if time.time() > deadline or h.poll() is not None:
                    print("FAIL: no health through haproxy\n" + hlog.read_text())
                    return 1
                time.sleep(0.1)
            failures = []
            before = [0, 0, 0]
            direct = "ipv4:" + ",".join(env["MIXMATCH_REPLICA_%d" % i] for i in (1, 2, 3))
            for name, target in (("through haproxy", ["--server", proxy]),
                                 ("client round robin",
                                  ["--lb", "round_robin", "--server", direct])):
                bench = subprocess.run([client] + target +
                                       ["bench", "--streams", "9", "--fps", "90", "--duration",
                                        "2s", "--warmup", "0.5s", "--model", "sbu-online",
                                        "--label", "pushing"],
                                       capture_output=True, text=True, timeout=60)
                print("== %s\n%s%s" % (name, bench.stdout, bench.stderr))
                if bench.returncode != 0:
                    failures.append("%s: bench exited %d" % (name, bench.returncode))
                if "dropped 0, unanswered 0" not in bench.stdout:
                    failures.append("%s: frames dropped or unanswered" % name)
                total = [(tmp / ("server%d.log" % i)).read_text().count("session start")
                         for i in (1, 2, 3)]
                sessions = [t - b for t, b in zip(total, before)]
                before = total
                print("%s: streams per replica %s" % (name, sessions))
                if sum(sessions) != 9:
                    failures.append("%s: 9 streams, the replicas logged %d" % (name, sum(sessions)))
                if min(sessions) < 2:
                    failures.append("%s: round robin should give each replica 3 streams, got %s"
                                    % (name, sessions))
            # Drain replica 1 under resuming streams.
            bench = subprocess.Popen([client, "--server", proxy, "--json", "bench", "--streams",
                                      "9", "--fps", "90", "--duration", "3s", "--warmup", "1s",
                                      "--model", "sbu-online", "--label", "pushing",
                                      "--resume-every", "45"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            # A stream without resume points holds replica 1 open through its drain (up to
            # --drain-timeout): HAProxy must see the drain itself (/ready), not a closed port.
            holder = subprocess.Popen([client, "--server", env["MIXMATCH_REPLICA_1"], "bench",
                                       "--streams", "1", "--fps", "90", "--duration", "10s",
                                       "--model", "sbu-online", "--label", "pushing"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            procs.append(holder)
            time.sleep(2)
            procs[0].send_signal(signal.SIGTERM)
            out, err = bench.communicate(timeout=60)
            print("== drain of replica 1 under resuming streams\n%s%s" % (out, err))
            import json
            r = json.loads(out) if out.strip() else {}
            resumed = r.get("resume", {}).get("resumes", 0)
            if bench.returncode != 0 or r.get("frames_unanswered", 1) != 0 or \
                    r.get("frames_dropped", 1) != 0:
                failures.append("drain: bench exited %d, unanswered %s" %
                                (bench.returncode, r.get("frames_unanswered")))
            if resumed < 2:
                failures.append("drain: replica 1's ~3 streams should resume, %d did" % resumed)
            if procs[0].wait(timeout=15) != 0:
                failures.append("drain: replica 1 exited %d" % procs[0].returncode)
            log1 = (tmp / "server1.log").read_text()
            if "streams end with a resume point" not in log1:
                failures.append("drain: replica 1 did not end its streams with resume points")
            if not re.search(r"replica1 is DOWN, reason: Layer7", hlog.read_text()):
                failures.append("drain: haproxy did not take replica 1 out on its /ready\n" +
                                hlog.read_text() + "\nreplica 1:\n" + log1[-3000:])
            for f in failures:
                print("FAIL: " + f)
            return 1 if failures else 0
        finally:
            for p in procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
            for p in procs:
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()


if __name__ == "__main__":
    sys.exit(main())

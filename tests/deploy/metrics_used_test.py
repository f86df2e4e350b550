#!/usr/bin/env python3
"""Every metric that deploy/monitoring's rules and dashboard query, and deploy/k8s's autoscaler
scales on, is exposed by a running mixmatch-server (so that a renamed metric cannot leave an
alert silently empty).

Usage: metrics_used_test.py MIXMATCH_SERVER_BINARY MIXMATCH_CLIENT_BINARY REPOSITORY_ROOT
Starts the server on free loopback ports with the repository's models and a fresh jobs
database, makes one call with the client (series labelled by method appear with their first
call), reads /metrics, stops it with SIGTERM.
"""
import json
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request


def used_names(root):
    mon = root / "deploy" / "monitoring"
    text = (mon / "mixmatch.rules.yml").read_text()
    for panel in json.loads((mon / "grafana-dashboard.json").read_text())["panels"]:
        text += "\n".join(t["expr"] for t in panel["targets"])
    text += json.dumps(json.loads((mon / "grafana-dashboard.json").read_text())["templating"])
    # The autoscaler's custom metric and the adapter rule that serves it.
    for f in sorted((root / "deploy" / "k8s").rglob("*.yaml")):
        text += f.read_text()
    # Recording rules are named "mixmatch:...": only raw metric names match here.
    return set(re.findall(r"\bmixmatch_[a-z0-9_]+\b", text))


def exposed_names(exposition):
    names = set()
    for m in re.finditer(r"^# TYPE (\S+) (\S+)$", exposition, re.M):
        name, kind = m.group(1), m.group(2)
        names.add(name)
        if kind in ("histogram", "summary"):
            names.update({name + "_bucket", name + "_sum", name + "_count"})
    return names


def main():
    server, client, root = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
    with tempfile.TemporaryDirectory() as tmp:
        log_path = pathlib.Path(tmp) / "server.log"
        with open(log_path, "w") as log:
            proc = subprocess.Popen(
                [server, "--port=0", "--metrics-port=0", "--models=%s" % (root / "models"),
                 "--jobs-db=%s" % (pathlib.Path(tmp) / "jobs.db")],
                stdout=log, stderr=subprocess.STDOUT)
        try:
            port = None
            deadline = time.time() + 60
            while time.time() < deadline:
                text = log_path.read_text()
                m = re.search(r"metrics on http://127\.0\.0\.1:(\d+)/metrics", text)
                g = re.search(r"listening on (127\.0\.0\.1:\d+)", text)
                if m and g and "models serving:" in text:
                    port = int(m.group(1))
                    grpc_address = g.group(1)
                    break
                if proc.poll() is not None:
                    break
                time.sleep(0.05)
            if port is None:
                print("server did not come up:\n" + log_path.read_text())
                return 1
            subprocess.run([client, "--server", grpc_address, "models"], check=True,
                           stdout=subprocess.DEVNULL, timeout=60)
            exposition = urllib.request.urlopen(
                "http://127.0.0.1:%d/metrics" % port, timeout=10).read().decode()
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
    used, exposed = used_names(root), exposed_names(exposition)
    missing = sorted(used - exposed)
    print("%d metric names used by the rules and the dashboard, %d exposed by the server"
          % (len(used), len(exposed)))
    if missing:
        print("used but not exposed: " + ", ".join(missing))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

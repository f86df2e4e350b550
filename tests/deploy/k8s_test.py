#!/usr/bin/env python3
"""deploy/k8s renders and holds together, without a cluster.

Usage: k8s_test.py MIXMATCH_SERVER_BINARY NODE REPOSITORY_ROOT

1. `kubectl kustomize` renders the base and every overlay (kubectl's built-in kustomize works
   offline; `kubectl apply --dry-run=client` does not: it asks a server for the schemas).
2. Every rendered object is valid against the Kubernetes 1.32 API schema of its kind (npm
   kubernetes-models, tests/deploy/k8s-schema/validate.mjs: types, formats, required fields and
   enums; it does not flag unknown field names, which the checks below cover where it matters).
3. What the schema cannot know: every flag a container passes mixmatch-server exists (its
   --help lists it); the probes ask grpc.health.v1 on the port the server listens on (kubelet's
   gRPC probe, or the image's CLI `health` with TLS); terminationGracePeriodSeconds covers
   preStop + --drain-timeout + the server's 3 s shutdown grace; the Services, the PDB and the
   HPA select and name the pods and metrics that exist; file flags point into mounted volumes;
   the SQLite job queue has exactly one replica and a PostgreSQL URL no password; the
   streaming Service is headless;
   deploy/monitoring/prometheus-kubernetes.yml keeps the pods (their annotations and labels).

Exit 77 (skipped) without kubectl; without the npm packages too, unless $CI is "true" or
$MIXMATCH_REQUIRE_SBU is 1 (.ci/run), where that is a failure.
"""
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys

import yaml

SHUTDOWN_GRACE_S = 3  # server/main.cc kShutdownGrace: the watchdog after the drain deadline
failures = []


def fail(where, what):
    failures.append("%s: %s" % (where, what))


def skip_or_fail(message):
    required = os.environ.get("CI") == "true" or os.environ.get("MIXMATCH_REQUIRE_SBU") == "1"
    print(("FAIL: " if required else "SKIP: ") + message)
    sys.exit(1 if required else 77)


def seconds(text):
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(ms|s|m)", text)
    if not m:
        raise ValueError("not a duration: " + text)
    return float(m.group(1)) * {"ms": 0.001, "s": 1, "m": 60}[m.group(2)]


def server_flags(server):
    out = subprocess.run([server, "--help"], capture_output=True, text=True, timeout=30)
    flags = set(re.findall(r"^\s+--([a-z][a-z0-9-]*)", out.stdout + out.stderr, re.M))
    if len(flags) < 20:
        raise RuntimeError("mixmatch-server --help listed only %d flags" % len(flags))
    return flags


def parse_args(args):
    """--name=value pairs (the manifests' form) into a dict; anything else is a failure."""
    parsed = {}
    for a in args:
        m = re.fullmatch(r"--([a-z][a-z0-9-]*)=(.*)", a)
        if not m:
            raise ValueError("argument %r is not --flag=value" % a)
        parsed[m.group(1)] = m.group(2)
    return parsed


def mounted(path, container, obj):
    """The volume (or StatefulSet volume claim) mounted where `path` lies, else None."""
    volumes = {v["name"]: v for v in obj["spec"]["template"]["spec"].get("volumes", [])}
    volumes.update({t["metadata"]["name"]: t for t in obj["spec"].get("volumeClaimTemplates", [])})
    for m in container.get("volumeMounts", []):
        if path.startswith(m["mountPath"].rstrip("/") + "/") and m["name"] in volumes:
            return volumes[m["name"]]
    return None


def check_probe(where, probe, port, tls):
    if probe is None:
        fail(where, "missing")
        return
    if "grpc" in probe:
        if tls:
            fail(where, "kubelet's gRPC probe speaks plaintext, the server TLS")
        if probe["grpc"].get("port") != port:
            fail(where, "gRPC probe on port %s, the server listens on %s" % (probe["grpc"].get("port"), port))
    elif "exec" in probe:
        cmd = probe["exec"]["command"]
        if cmd[0] != "/usr/local/bin/mixmatch" or cmd[-1] != "health":
            fail(where, "exec probe is not the image's `mixmatch ... health`: %s" % cmd)
        if "--server" not in cmd or not cmd[cmd.index("--server") + 1].endswith(":%d" % port):
            fail(where, "exec probe does not ask port %d" % port)
        if tls and "--tls-ca" not in cmd:
            fail(where, "exec probe without --tls-ca against a TLS server")
    else:
        fail(where, "neither a gRPC nor an exec probe: %s" % sorted(probe))


def check_workload(obj, flags, services, pdbs):
    where = "%s/%s" % (obj["kind"], obj["metadata"]["name"])
    pod = obj["spec"]["template"]["spec"]
    labels = obj["spec"]["template"]["metadata"].get("labels", {})
    if obj["spec"]["selector"]["matchLabels"].items() - labels.items():
        fail(where, "selector does not match the pod labels")
    for c in pod["containers"]:
        cw = "%s container %s" % (where, c["name"])
        try:
            args = parse_args(c.get("args", []))
        except ValueError as e:
            fail(cw, str(e))
            continue
        for name in args:
            if name not in flags:
                fail(cw, "mixmatch-server has no flag --%s" % name)
        port = int(args.get("port", "0"))
        if port == 0 or {"name": "grpc", "containerPort": port}.items() - \
                next((p for p in c.get("ports", []) if p.get("name") == "grpc"), {}).items():
            fail(cw, "no containerPort named grpc equal to --port (%s)" % args.get("port"))
        tls = "tls-cert" in args
        if tls != ("tls-key" in args):
            fail(cw, "--tls-cert and --tls-key come together")
        if args.get("host", "127.0.0.1") not in ("127.0.0.1", "localhost") and not (
                tls or "tokens-file" in args or args.get("insecure") == "yes"):
            fail(cw, "a non-loopback --host needs tokens or TLS (the server refuses otherwise)")
        for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
            check_probe("%s %s" % (cw, probe), c.get(probe), port, tls)
        db = args.get("jobs-db", "")
        postgres = db.startswith(("postgresql://", "postgres://"))
        if postgres and re.search(r"^postgres(ql)?://[^/@]*:[^/@]*@|[?&]password=", db):
            fail(cw, "the --jobs-db URL holds a password: give it as PGPASSWORD from a Secret")
        for name in ("tokens-file", "tls-cert", "tls-key", "jobs-db", "sbu-dir", "models"):
            if name in args:
                path = args[name]
                if name == "jobs-db" and postgres:
                    continue
                if name == "models" and path.startswith("/opt/mixmatch/"):
                    continue  # the image's bundled models
                if mounted(path + ("/" if name in ("models", "sbu-dir") else ""), c, obj) is None:
                    fail(cw, "--%s=%s is not inside a mounted volume" % (name, path))
        drain = seconds(args.get("drain-timeout", "10s"))
        pre = c.get("lifecycle", {}).get("preStop", {})
        pre_s = 0
        if "exec" in pre:
            cmd = pre["exec"]["command"]
            if cmd[0] != "sleep":
                fail(cw, "preStop is not a sleep: %s" % cmd)
            pre_s = float(cmd[1])
        elif "sleep" in pre:
            pre_s = pre["sleep"]["seconds"]
        grace = pod.get("terminationGracePeriodSeconds", 30)
        if grace < pre_s + drain + SHUTDOWN_GRACE_S:
            fail(cw, "terminationGracePeriodSeconds %s < preStop %s + --drain-timeout %s + %s"
                 % (grace, pre_s, drain, SHUTDOWN_GRACE_S))
        if db and not postgres and (obj["kind"] != "StatefulSet" or obj["spec"].get("replicas", 1) != 1):
            fail(cw, "the SQLite job queue must have exactly one replica (a StatefulSet of 1)")
        sc = c.get("securityContext", {})
        if not pod.get("securityContext", {}).get("runAsNonRoot"):
            fail(where, "pods run as non-root")
        if sc.get("allowPrivilegeEscalation") is not False:
            fail(cw, "allowPrivilegeEscalation must be false")
    ann = obj["spec"]["template"]["metadata"].get("annotations", {})
    if ann.get("prometheus.io/scrape") == "true":
        mport = next((parse_args(c.get("args", [])).get("metrics-port") for c in pod["containers"]), None)
        if ann.get("prometheus.io/port") != mport:
            fail(where, "prometheus.io/port %s != --metrics-port %s" % (ann.get("prometheus.io/port"), mport))
    else:
        fail(where, "no prometheus.io/scrape annotation")
    if not any(s["spec"].get("selector", {}).items() <= labels.items() for s in services):
        fail(where, "no Service selects these pods")
    return labels


def scrape_keeps(root):
    """The pod annotations and labels prometheus-kubernetes.yml's job requires, with the values."""
    config = yaml.safe_load((root / "deploy" / "monitoring" / "prometheus-kubernetes.yml").read_text())
    keeps = []
    for rule in config["scrape_configs"][0]["relabel_configs"]:
        if rule.get("action") == "keep":
            (label,) = rule["source_labels"]
            keeps.append((label, rule["regex"]))
    if not keeps:
        raise RuntimeError("prometheus-kubernetes.yml keeps no pods")
    return keeps


def meta_name(key):
    return re.sub(r"[^a-zA-Z0-9_]", "_", key)


def check_scraped(where, template, keeps):
    """Kubernetes discovery names a pod's annotation a.b/c __meta_kubernetes_pod_annotation_a_b_c."""
    meta = {}
    for key, value in template["metadata"].get("annotations", {}).items():
        meta["__meta_kubernetes_pod_annotation_" + meta_name(key)] = value
    for key, value in template["metadata"].get("labels", {}).items():
        meta["__meta_kubernetes_pod_label_" + meta_name(key)] = value
    for label, regex in keeps:
        if not re.fullmatch(regex, meta.get(label, "")):
            fail(where, "prometheus-kubernetes.yml would not scrape it (%s !~ %s)" % (label, regex))


def check_render(name, docs, flags, keeps):
    kinds = {}
    for d in docs:
        kinds.setdefault(d["kind"], []).append(d)
    services = kinds.get("Service", [])
    for k in ("Deployment", "Service", "HorizontalPodAutoscaler"):
        if k not in kinds:
            fail(name, "no %s" % k)
    workloads = {w["metadata"]["name"] for k in ("Deployment", "StatefulSet") for w in kinds.get(k, [])}
    for w in ("mixmatch-server", "mixmatch-jobs"):
        if w not in workloads:
            fail(name, "no workload %s" % w)
    for w in kinds.get("Deployment", []) + kinds.get("StatefulSet", []):
        check_workload(w, flags, services, kinds.get("PodDisruptionBudget", []))
        check_scraped("%s/%s" % (w["kind"], w["metadata"]["name"]), w["spec"]["template"], keeps)
    streams = next((s for s in services if s["metadata"]["name"] == "mixmatch-server"), None)
    if streams is None or streams["spec"].get("clusterIP") != "None":
        fail(name, "the streaming Service mixmatch-server must be headless (clusterIP: None)")
    deployments = {d["metadata"]["name"]: d for d in kinds.get("Deployment", [])}
    pods = [w["spec"]["template"]["metadata"]["labels"]
            for k in ("Deployment", "StatefulSet") for w in kinds.get(k, [])]
    for pdb in kinds.get("PodDisruptionBudget", []):
        sel = pdb["spec"]["selector"]["matchLabels"]
        if not any(sel.items() <= labels.items() for labels in pods):
            fail(name, "PodDisruptionBudget %s selects no pods" % pdb["metadata"]["name"])
    for hpa in kinds.get("HorizontalPodAutoscaler", []):
        if hpa["spec"]["scaleTargetRef"]["name"] not in deployments:
            fail(name, "HPA %s scales no Deployment of the render" % hpa["metadata"]["name"])
    return kinds


def main():
    server, node, root = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        # Not a Debian package (bookworm's kubernetes-client is 1.20, its kustomize too old
        # for components): a skip everywhere, CI included.
        print("SKIP: kubectl (with its built-in kustomize, v1.21 or later) is not installed")
        sys.exit(77)
    schema = root / "tests" / "deploy" / "k8s-schema"
    if not (schema / "node_modules" / "kubernetes-models").is_dir():
        skip_or_fail("no %s/node_modules (scripts/install-deps.sh runs npm ci there)" % schema)
    flags = server_flags(server)
    keeps = scrape_keeps(root)
    k8s = root / "deploy" / "k8s"
    renders = [k8s / "base"] + sorted(p for p in (k8s / "overlays").iterdir() if p.is_dir())
    for target in renders:
        name = str(target.relative_to(root))
        r = subprocess.run([kubectl, "kustomize", str(target)], capture_output=True, text=True, timeout=60)
        if r.returncode != 0:
            fail(name, "kubectl kustomize: " + r.stderr.strip())
            continue
        docs = [d for d in yaml.safe_load_all(r.stdout) if d]
        v = subprocess.run([node, str(schema / "validate.mjs")], input=json.dumps(docs),
                           capture_output=True, text=True, timeout=60)
        print("== %s: %d objects" % (name, len(docs)))
        print(v.stdout, end="")
        if v.returncode != 0:
            fail(name, "schema validation failed: " + (v.stderr.strip() or "see above"))
        kinds = check_render(name, docs, flags, keeps)
        if target.parent.name == "overlays":
            images = {c["image"] for k in ("Deployment", "StatefulSet") for w in kinds.get(k, [])
                      for c in w["spec"]["template"]["spec"]["containers"]}
            if any(i.startswith("mixmatch:") for i in images):
                fail(name, "an overlay names its registry's image, not %s" % images)
    for f in failures:
        print("FAIL " + f)
    print("%d renders, %d failures" % (len(renders), len(failures)))
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()

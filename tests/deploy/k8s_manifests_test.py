#!/usr/bin/python3
"""Checks deploy/k8s's manifests: they parse as YAML, kustomization.yaml lists them all, and
they say what docs/deploy.md promises: one server replica whose SQLite file lies on a
PersistentVolumeClaim, a Service in front of it that the workers point at, workers as a
scalable Deployment, tokens and TLS files only as mounted Secrets (never in env or argv
values), non-root pods, and every granrheo flag they use accepted by the binaries' --help.

Usage: k8s_manifests_test.py K8S_DIR SERVER_BIN WORKER_BIN
Exits 77 (SKIPPED) without python3-yaml or the built binaries.
"""
import pathlib
import re
import subprocess
import sys

from script_test import Checks, require_built, skip

try:
    import yaml
except ImportError:
    skip("python3-yaml is not installed (Debian package python3-yaml)")

k8s_dir = pathlib.Path(sys.argv[1])
binaries = {"granrheo-server": sys.argv[2], "granrheo-worker": sys.argv[3]}
require_built(*binaries.values())
checks = Checks()
check = checks.check


documents = {}
for path in sorted(k8s_dir.glob("*.yaml")):
    with open(path) as stream:
        documents[path.name] = [doc for doc in yaml.safe_load_all(stream) if doc is not None]

kustomization = documents.pop("kustomization.yaml")[0]
check(sorted(kustomization["resources"]) == sorted(documents),
      f"kustomization.yaml lists {kustomization['resources']}, the folder has {sorted(documents)}")

objects = {}
for name, docs in documents.items():
    for doc in docs:
        for field in ("apiVersion", "kind", "metadata"):
            check(field in doc, f"{name}: an object without {field}")
        objects[(doc["kind"], doc["metadata"]["name"])] = doc

server = objects.get(("StatefulSet", "granrheo-server"))
workers = objects.get(("Deployment", "granrheo-worker"))
service = objects.get(("Service", "granrheo-server"))
check(server and workers and service,
      "expected StatefulSet/granrheo-server, Service/granrheo-server, Deployment/granrheo-worker")
if checks.failures:
    checks.finish("")


def flag_values(command):
    """{'--db': '/var/lib/...', ...} from a container command of --flag=value words."""
    values = {}
    for word in command[1:]:
        check(word.startswith("--") and "=" in word, f"{command[0]}: write flags as --flag=value, got {word}")
        flag, _, value = word.partition("=")
        values[flag] = value
    return values


def under(path, mounts):
    return any(path.startswith(mount.rstrip("/") + "/") for mount in mounts)


help_texts = {name: subprocess.run([path, "--help"], capture_output=True, text=True).stdout
              for name, path in binaries.items()}

for kind_name, workload in (("StatefulSet/granrheo-server", server),
                            ("Deployment/granrheo-worker", workers)):
    pod = workload["spec"]["template"]["spec"]
    check(pod.get("securityContext", {}).get("runAsNonRoot") is True, f"{kind_name}: runAsNonRoot")
    check(workload["spec"]["selector"]["matchLabels"].items()
          <= workload["spec"]["template"]["metadata"]["labels"].items(),
          f"{kind_name}: the selector does not match the pod's labels")
    secret_volumes = {v["name"] for v in pod["volumes"] if "secret" in v}
    container = pod["containers"][0]
    secret_mounts = [m["mountPath"] for m in container["volumeMounts"] if m["name"] in secret_volumes]
    for env in container.get("env", []):
        check("valueFrom" not in env or "secretKeyRef" not in env["valueFrom"],
              f"{kind_name}: secret {env['name']} passed in the environment; mount it as a file")
    binary = container["command"][0]
    check(binary in binaries, f"{kind_name}: runs {binary}, not a granrheo binary")
    values = flag_values(container["command"])
    for flag, value in values.items():
        check(re.search(rf"(^|\s){re.escape(flag)}\b", help_texts.get(binary, "")),
              f"{kind_name}: {binary} --help has no {flag}")
        if "token" in flag or flag.startswith("--tls"):
            check(flag.endswith("-file") or flag.startswith("--tls"),
                  f"{kind_name}: {flag} must name a file, not carry a secret")
            check(under(value, secret_mounts), f"{kind_name}: {flag}={value} is not on a Secret volume")

server_pod = server["spec"]["template"]["spec"]
check(server["spec"]["replicas"] == 1, "the server must have exactly one replica (one SQLite writer)")
claims = {claim["metadata"]["name"] for claim in server["spec"].get("volumeClaimTemplates", [])}
server_container = server_pod["containers"][0]
claim_mounts = [m["mountPath"] for m in server_container["volumeMounts"] if m["name"] in claims]
server_flags = flag_values(server_container["command"])
check(under(server_flags.get("--db", ""), claim_mounts),
      f"--db={server_flags.get('--db')} is not on the PersistentVolumeClaim")
check("--tls-cert" in server_flags and "--tls-key" in server_flags,
      "the server listens beyond loopback, so it needs --tls-cert and --tls-key")

server_labels = server["spec"]["template"]["metadata"]["labels"]
check(service["spec"]["selector"].items() <= server_labels.items(),
      "Service/granrheo-server does not select the server pod")
port_names = {p["name"] for p in server_container["ports"]}
service_port = service["spec"]["ports"][0]
check(service_port["targetPort"] in port_names, "the Service targets no named port of the server")

worker_flags = flag_values(workers["spec"]["template"]["spec"]["containers"][0]["command"])
check(worker_flags.get("--server") == f"granrheo-server:{service_port['port']}",
      f"workers point at {worker_flags.get('--server')}, the Service is granrheo-server:{service_port['port']}")
check("--tls-ca" in worker_flags, "workers reach the server over the network: they need --tls-ca")
check("--exit-when-idle" not in worker_flags, "a Deployment restarts exited pods: no --exit-when-idle")
check(workers["spec"]["replicas"] >= 1, "the worker Deployment needs replicas >= 1")
check(workers["spec"]["template"]["spec"].get("terminationGracePeriodSeconds", 30) >= 60,
      "workers need time on SIGTERM to checkpoint and hand back their jobs")

checks.finish(f"k8s: {sum(len(d) for d in documents.values())} objects in {len(documents)} files check out")

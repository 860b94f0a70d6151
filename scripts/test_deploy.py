#!/usr/bin/env python3
"""The Kubernetes manifests of deploy/k8s, checked offline.

Every manifest validates (strictly: no unknown field) against the Kubernetes 1.30 schemas that
the kubernetes-validate package ships, both as files and as kustomize renders them (`kubectl
kustomize`, from the machine's google-cloud-cli; skipped only when no kubectl is installed).
The configuration file the pods mount loads in the real binary, which then answers the
probes' and the scrape annotation's paths on the ports the Deployment and Service name; the
sampling Jobs only use flags the binary has.

Run: `$(scripts/venv.sh) scripts/test_deploy.py` (TPDG_BIN: the tpdg binary)."""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request
from pathlib import Path

import yaml
import kubernetes_validate

ROOT = Path(__file__).resolve().parent.parent
K8S = ROOT / "deploy" / "k8s"
VERSION = "1.30.0"


def tpdg_bin():
    if os.environ.get("TPDG_BIN"):
        return os.environ["TPDG_BIN"]
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return str(target / "release" / "tpdg")


def documents(path):
    return [d for d in yaml.safe_load_all(path.read_text()) if d]


def validate(doc):
    kubernetes_validate.validate(doc, VERSION, strict=True)


def rendered(directory):
    out = subprocess.run(["kubectl", "kustomize", str(directory)], check=True,
                         capture_output=True, text=True).stdout
    return [d for d in yaml.safe_load_all(out) if d]


class Manifests(unittest.TestCase):
    def test_every_manifest_file_validates(self):
        files = [p for p in K8S.rglob("*.yaml") if p.name != "kustomization.yaml"]
        self.assertGreaterEqual(len(files), 8)
        for path in files:
            for doc in documents(path):
                with self.subTest(file=str(path.relative_to(ROOT)), kind=doc.get("kind")):
                    validate(doc)

    def test_kustomizations_list_existing_files_and_render_valid_resources(self):
        for directory in [K8S, K8S / "sampling"]:
            k = documents(directory / "kustomization.yaml")[0]
            for res in k["resources"]:
                self.assertTrue((directory / res).is_file(), f"{directory}/{res}")
            for gen in k.get("configMapGenerator", []):
                for f in gen["files"]:
                    self.assertTrue((directory / f).is_file(), f)
            if shutil.which("kubectl") is None:
                print("kubectl not installed: the rendered form is not checked", file=sys.stderr)
                continue
            docs = rendered(directory)
            self.assertGreaterEqual(len(docs), len(k["resources"]))
            for doc in docs:
                with self.subTest(dir=str(directory.relative_to(ROOT)), kind=doc["kind"]):
                    validate(doc)
                    self.assertEqual(doc["metadata"]["labels"]["app.kubernetes.io/name"], "tpdg")

    def test_serving_pods_are_hardened_and_probed(self):
        dep = documents(K8S / "deployment.yaml")[0]
        pod = dep["spec"]["template"]["spec"]
        c = pod["containers"][0]
        self.assertTrue(pod["securityContext"]["runAsNonRoot"])
        self.assertTrue(c["securityContext"]["readOnlyRootFilesystem"])
        self.assertEqual(c["resources"]["requests"]["cpu"], "2")
        self.assertEqual(c["readinessProbe"]["httpGet"]["path"], "/readyz")
        self.assertEqual(c["livenessProbe"]["httpGet"]["path"], "/livez")
        # The grace period covers preStop plus the drain (in-flight solves end by the deadline).
        self.assertGreater(pod["terminationGracePeriodSeconds"],
                           int(c["lifecycle"]["preStop"]["exec"]["command"][1]) + 1)
        svc = documents(K8S / "service.yaml")[0]
        self.assertEqual({p["name"] for p in svc["spec"]["ports"]}, {"http", "grpc"})
        self.assertEqual(documents(K8S / "pdb.yaml")[0]["spec"]["minAvailable"], 1)


class AgainstTheBinary(unittest.TestCase):
    def test_the_mounted_config_loads_and_serves_the_probed_paths_on_its_ports(self):
        dep = documents(K8S / "deployment.yaml")[0]
        c = dep["spec"]["template"]["spec"]["containers"][0]
        ports = {p["name"]: p["containerPort"] for p in c["ports"]}
        toml = (K8S / "tpdg.toml").read_text()
        self.assertIn(f'listen = "0.0.0.0:{ports["http"]}"', toml)
        self.assertIn(f'grpc_listen = "0.0.0.0:{ports["grpc"]}"', toml)
        annotations = dep["spec"]["template"]["metadata"]["annotations"]
        self.assertEqual(int(annotations["prometheus.io/port"]), ports["http"])
        # What the container runs: `command` replaces the image's ENTRYPOINT, `args` follow it.
        entrypoint = json.loads(re.search(r"^ENTRYPOINT (.*)$", (ROOT / "Dockerfile").read_text(),
                                          re.M).group(1))
        argv = c.get("command", entrypoint) + c["args"]
        self.assertEqual(argv, ["tpdg", "serve", "--config", "/etc/tpdg/tpdg.toml"])
        mount = c["volumeMounts"][0]["mountPath"]
        self.assertEqual(str(Path(argv[3]).parent), mount)
        # Then the binary with the file as mounted there; loopback and free ports here.
        env = dict(os.environ, TPDG__SERVER__LISTEN="127.0.0.1:0",
                   TPDG__SERVER__GRPC_LISTEN="127.0.0.1:0")
        proc = subprocess.Popen([tpdg_bin(), "serve", "--config", str(K8S / "tpdg.toml")],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stdout.readline()
            m = re.search(r"http://(\S+)", line)
            self.assertIsNotNone(m, f"no banner: {line!r} {proc.stderr.read() if proc.poll() is not None else ''}")
            base = "http://" + m.group(1)
            for path in ["/readyz", "/livez", annotations["prometheus.io/path"]]:
                with urllib.request.urlopen(base + path, timeout=5) as r:
                    self.assertEqual(r.status, 200, path)
            with urllib.request.urlopen(base + "/v1/model", timeout=5) as r:
                self.assertEqual(json.load(r)["source"], "embedded")
        finally:
            proc.terminate()
            proc.wait(timeout=10)
            proc.stdout.close()
            proc.stderr.close()
        self.assertEqual(proc.returncode, 0)

    def test_the_sampling_jobs_use_flags_the_binary_has(self):
        job = documents(K8S / "sampling" / "sample-job.yaml")[0]
        self.assertEqual(job["spec"]["completionMode"], "Indexed")
        k = job["spec"]["completions"]
        script = job["spec"]["template"]["spec"]["containers"][0]["args"][0]
        self.assertIn(f'--shard "${{JOB_COMPLETION_INDEX}}/{k}"', script)
        help_text = subprocess.run([tpdg_bin(), "sample", "--help"], check=True,
                                   capture_output=True, text=True).stdout
        for flag in re.findall(r"(--[a-z-]+)", script):
            self.assertIn(flag, help_text, flag)
        merge = documents(K8S / "sampling" / "merge-job.yaml")[0]
        mscript = merge["spec"]["template"]["spec"]["containers"][0]["args"][0]
        self.assertIn("dataset merge --out", mscript)
        self.assertIn(script.split('--out "')[1].split("/shard-")[0], mscript)


if __name__ == "__main__":
    result = unittest.main(exit=False, verbosity=2).result
    failed = len(result.failures) + len(result.errors)
    print(f"{result.testsRun - failed} passed, {failed} failed")
    sys.exit(1 if failed else 0)

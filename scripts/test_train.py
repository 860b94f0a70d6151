#!/usr/bin/env python3
"""Smoke test of scripts/train.py: a tiny model, two epochs, on the committed fixture dataset.
Checks the exported files and manifest, then has the Rust loader (`tpdg model check`) load the
ONNX graphs and reproduce PyTorch's outputs on the fixture inputs within 1e-4.

Run: `$(scripts/venv.sh) scripts/test_train.py` (TPDG_BIN: the tpdg binary; default: the
release build under CARGO_TARGET_DIR or target/)."""

import json
import os
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def tpdg_bin():
    if os.environ.get("TPDG_BIN"):
        return os.environ["TPDG_BIN"]
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return str(target / "release" / "tpdg")


class TrainSmoke(unittest.TestCase):
    def test_smoke_training_exports_models_the_rust_loader_runs(self):
        with tempfile.TemporaryDirectory() as out:
            cmd = [sys.executable, str(ROOT / "scripts/train.py"), "--data",
                   str(ROOT / "tests/data/fixture-dataset"), "--out", out, "--smoke", "--threads", "1"]
            subprocess.run(cmd, check=True, capture_output=True)
            for f in ["constraints.onnx", "tf.onnx", "manifest.json", "fixture.json"]:
                self.assertTrue((Path(out) / f).is_file(), f)
            m = json.loads((Path(out) / "manifest.json").read_text())
            data = json.loads((ROOT / "tests/data/fixture-dataset/manifest.json").read_text())
            self.assertEqual(m["format"], "tpdg-models-v1")
            self.assertEqual(m["layout_fingerprint"], data["layout_fingerprint"])
            self.assertEqual(m["strategy_len"], 397)
            self.assertEqual(m["inputs"]["columns"], data["theta_columns"] + ["m0_kg"])
            # The fixture's first plans all start at the configured wet mass.
            self.assertEqual(m["inputs"]["range"]["min"][9], m["inputs"]["range"]["max"][9])
            self.assertTrue(0 < m["constraints"]["threshold"] < 1)
            self.assertEqual(m["tf"]["target"], "seconds")
            self.assertGreaterEqual(m["test_metrics"]["tf_rel_error_p90"], m["test_metrics"]["tf_rel_error_p50"])
            split = m["dataset"]["split"]
            self.assertEqual(split["train"] + split["validation"] + split["test"], m["dataset"]["samples"])
            r = subprocess.run([tpdg_bin(), "model", "check", "--models", out], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr + r.stdout)
            report = json.loads(r.stdout)
            self.assertLessEqual(report["max_abs_diff_prob"], 1e-4)
            self.assertLessEqual(report["max_abs_diff_tf_s"], 1e-4)

    def test_a_log_target_tf_model_exports_positive_seconds_the_rust_loader_reproduces(self):
        # --tf-target log: the graph ends in exp(), so every prediction is a positive time in
        # seconds, and tract must reproduce PyTorch's on the fixture inputs like the default's.
        with tempfile.TemporaryDirectory() as out:
            cmd = [sys.executable, str(ROOT / "scripts/train.py"), "--data",
                   str(ROOT / "tests/data/fixture-dataset"), "--out", out, "--smoke", "--threads", "1",
                   "--tf-target", "log"]
            subprocess.run(cmd, check=True, capture_output=True)
            m = json.loads((Path(out) / "manifest.json").read_text())
            self.assertEqual(m["tf"]["target"], "log")
            fixture = json.loads((Path(out) / "fixture.json").read_text())
            self.assertTrue(all(t > 0 for t in fixture["tf_s"]), fixture["tf_s"])
            r = subprocess.run([tpdg_bin(), "model", "check", "--models", out], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr + r.stdout)
            self.assertLessEqual(json.loads(r.stdout)["max_abs_diff_tf_s"], 1e-4)

    def test_several_datasets_are_split_each_and_listed(self):
        with tempfile.TemporaryDirectory() as out:
            data = str(ROOT / "tests/data/fixture-dataset")
            cmd = [sys.executable, str(ROOT / "scripts/train.py"), "--data", data, data, "--out", out,
                   "--smoke", "--threads", "2"]
            subprocess.run(cmd, check=True, capture_output=True)
            m = json.loads((Path(out) / "manifest.json").read_text())
            parts = m["dataset"]["parts"]
            self.assertEqual(len(parts), 2)
            self.assertEqual(sum(p["samples"] for p in parts), m["dataset"]["samples"])
            self.assertEqual(parts[0]["seed"], 20261213)
            split = json.loads((Path(out) / "test_split.json").read_text())
            self.assertEqual(len(split["datasets"]), 2)
            self.assertEqual(split["datasets"][0]["index"], split["index"])
            self.assertEqual(sum(p["test"] for p in parts), m["dataset"]["split"]["test"])

    def test_the_models_forward_equals_the_textbook_transformer(self):
        # train.py's forward skips the last block's work on tokens the head never reads and
        # writes the embedding and the softmax in forms that run faster in tract; the output
        # must be the plain encoder's (every token through every block, torch.softmax, the
        # broadcast embedding) to float rounding, on inputs across the shipped models' domain.
        import math
        import numpy as np
        import torch
        sys.path.insert(0, str(ROOT / "scripts"))
        import train  # noqa: E402

        def textbook(core, x):
            z = (train.features(x) - core.mean) / core.std
            h = torch.cat([core.cls.expand(x.shape[0], -1, -1), z.unsqueeze(-1) * core.w + core.b], dim=1)
            for blk in core.blocks:
                b, t, d = h.shape
                q, k, v = (a.reshape(b, t, blk.h, blk.dk).transpose(1, 2) for a in blk.qkv(blk.n1(h)).chunk(3, -1))
                att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(blk.dk), dim=-1)
                h = h + blk.proj((att @ v).transpose(1, 2).reshape(b, t, d))
                h = h + blk.ff(blk.n2(h))
            return core.head(core.norm(h[:, 0]))

        m = json.loads((ROOT / "models/manifest.json").read_text())
        lo, hi = np.array(m["inputs"]["range"]["min"]), np.array(m["inputs"]["range"]["max"])
        g = np.random.default_rng(7)
        x = torch.tensor(lo + (hi - lo) * g.random((256, 10)), dtype=torch.float32)
        torch.manual_seed(3)
        for layers, out in [(1, 5), (2, 397), (3, 1)]:
            mean = train.features(x).mean(0).numpy()
            std = train.features(x).std(0).numpy() + 1e-3
            core = train.ThetaTransformer(mean, std, out, 64, 4, layers, 128).eval()
            with torch.no_grad():
                for p in core.parameters():
                    p.add_(0.1 * torch.randn_like(p))
                got, want = core(x), textbook(core, x)
            self.assertEqual(got.shape, want.shape)
            err = (got - want).abs().max().item()
            self.assertLessEqual(err, 1e-4 * max(1.0, want.abs().max().item()), f"{layers} layers: {err}")

    def test_reexporting_the_shipped_models_keeps_their_outputs(self):
        # scripts/reexport.py reads the shipped weights back into train.py's modules (it refuses
        # unless they reproduce the fixture) and exports them again: tract must reproduce the
        # fixture from the new files, and a second re-export must write the same bytes.
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
            for src, out in [(ROOT / "models", a), (Path(a), b)]:
                subprocess.run([sys.executable, str(ROOT / "scripts/reexport.py"), "--models", str(src),
                                "--out", out], check=True, capture_output=True)
            r = subprocess.run([tpdg_bin(), "model", "check", "--models", a], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr + r.stdout)
            report = json.loads(r.stdout)
            self.assertLessEqual(report["max_abs_diff_prob"], 1e-4)
            self.assertLessEqual(report["max_abs_diff_tf_s"], 1e-4)
            for f in ["constraints.onnx", "tf.onnx", "manifest.json", "fixture.json"]:
                self.assertEqual((Path(a) / f).read_bytes(), (Path(b) / f).read_bytes(), f)

    def test_split_is_disjoint_and_deterministic(self):
        sys.path.insert(0, str(ROOT / "scripts"))
        import train  # noqa: E402
        a = train.split(1000, 0)
        b = train.split(1000, 0)
        for x, y in zip(a, b):
            self.assertEqual(list(x), list(y))
        tr, va, te = map(set, a)
        self.assertFalse(tr & va or tr & te or va & te)
        self.assertEqual(len(tr | va | te), 1000)


if __name__ == "__main__":
    result = unittest.main(exit=False, verbosity=2).result
    failed = len(result.failures) + len(result.errors)
    print(f"{result.testsRun - failed} passed, {failed} failed")
    sys.exit(1 if failed else 0)

#!/usr/bin/env python3
"""Train the T-PDG strategy models and export them to ONNX for the Rust service.

Two models, as in the paper: one predicts which of the 8N-3 inequality constraints are tight
(per-bit probabilities, binary cross-entropy), the other the optimal final time tf* (MSE).

Unlike the published code, each of the nine theta parameters is its own token (a learned
per-parameter embedding of its standardised value), so self-attention has nine keys to attend
over, and every feature is standardised with its own mean and standard deviation. The
standardisation (and tf's de-standardisation) is part of the exported graph: the service feeds
raw theta in the dataset's units (degrees, metres, m/s) and reads probabilities and seconds.

Usage (the shipped models):
    scripts/train.py --data data/train-60k --out models
Smoke test (tiny, seconds):
    scripts/train.py --data tests/data/fixture-dataset --out /tmp/m --smoke

Run through scripts/venv.sh's interpreter, e.g. `$(scripts/venv.sh) scripts/train.py ...`.
"""

import argparse
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

FORMAT = "tpdg-models-v1"


# ----------------------------------------------------------------------------- model pieces
class LayerNorm(nn.Module):
    """LayerNorm written out (ReduceMean/Sqrt in ONNX) so any ONNX runtime runs it."""

    def __init__(self, d, eps=1e-5):
        super().__init__()
        self.g = nn.Parameter(torch.ones(d))
        self.b = nn.Parameter(torch.zeros(d))
        self.eps = eps

    def forward(self, x):
        mu = x.mean(-1, keepdim=True)
        var = ((x - mu) ** 2).mean(-1, keepdim=True)
        return (x - mu) / torch.sqrt(var + self.eps) * self.g + self.b


class Block(nn.Module):
    """Pre-norm transformer encoder block with explicit attention (exports to plain MatMul)."""

    def __init__(self, d, heads, ffn):
        super().__init__()
        assert d % heads == 0
        self.h, self.dk = heads, d // heads
        self.n1, self.n2 = LayerNorm(d), LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ffn), nn.SiLU(), nn.Linear(ffn, d))

    def forward(self, x):
        b, t, d = x.shape
        q, k, v = self.qkv(self.n1(x)).chunk(3, dim=-1)
        q = q.reshape(b, t, self.h, self.dk).transpose(1, 2)
        k = k.reshape(b, t, self.h, self.dk).transpose(1, 2)
        v = v.reshape(b, t, self.h, self.dk).transpose(1, 2)
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(self.dk), dim=-1)
        y = (att @ v).transpose(1, 2).reshape(b, t, d)
        x = x + self.proj(y)
        return x + self.ff(self.n2(x))


class ThetaTransformer(nn.Module):
    """theta [B, 9] (raw units) -> [B, out]: one token per parameter plus a summary token."""

    def __init__(self, mean, std, out, d=64, heads=4, layers=3, ffn=128):
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))
        n = len(mean)
        self.w = nn.Parameter(torch.randn(n, d) * 0.5)  # per-parameter value embedding
        self.b = nn.Parameter(torch.randn(n, d) * 0.5)  # per-parameter identity embedding
        self.cls = nn.Parameter(torch.zeros(1, 1, d))
        self.blocks = nn.ModuleList([Block(d, heads, ffn) for _ in range(layers)])
        self.norm = LayerNorm(d)
        self.head = nn.Linear(d, out)

    def forward(self, theta):
        z = (theta - self.mean) / self.std
        tok = z.unsqueeze(-1) * self.w + self.b  # [B, 9, d]
        x = torch.cat([self.cls.expand(theta.shape[0], -1, -1), tok], dim=1)
        for blk in self.blocks:
            x = blk(x)
        return self.head(self.norm(x[:, 0]))


class ThetaMLP(nn.Module):
    """The comparison model: standardised theta through a plain MLP."""

    def __init__(self, mean, std, out, width=256, depth=3):
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))
        layers, d_in = [], len(mean)
        for _ in range(depth):
            layers += [nn.Linear(d_in, width), nn.SiLU()]
            d_in = width
        layers.append(nn.Linear(d_in, out))
        self.net = nn.Sequential(*layers)

    def forward(self, theta):
        return self.net((theta - self.mean) / self.std)


class Probabilities(nn.Module):
    """Exported constraint model: sigmoid of the logits."""

    def __init__(self, core):
        super().__init__()
        self.core = core

    def forward(self, theta):
        return torch.sigmoid(self.core(theta))


class Seconds(nn.Module):
    """Exported final-time model: de-standardised tf in seconds."""

    def __init__(self, core, tf_mean, tf_std):
        super().__init__()
        self.core = core
        self.register_buffer("tf_mean", torch.tensor(tf_mean, dtype=torch.float32))
        self.register_buffer("tf_std", torch.tensor(tf_std, dtype=torch.float32))

    def forward(self, theta):
        return self.core(theta) * self.tf_std + self.tf_mean


# ----------------------------------------------------------------------------- data
def load_dataset(path: Path):
    manifest_bytes = (path / "manifest.json").read_bytes()
    manifest = json.loads(manifest_bytes)
    d = np.load(path / "dataset.npz")
    theta = d["theta"].astype(np.float32)
    bits = d["strategy"].astype(np.float32)
    tf = d["tf_s"].astype(np.float32)
    return manifest, hashlib.sha256(manifest_bytes).hexdigest()[:16], theta, bits, tf


def split(n, seed, val_frac=0.1, test_frac=0.1):
    """Sample-level split; the test part is never used for training or model selection."""
    perm = np.random.default_rng(seed).permutation(n)
    n_test, n_val = int(round(test_frac * n)), int(round(val_frac * n))
    return perm[n_test + n_val:], perm[n_test:n_test + n_val], perm[:n_test]


def input_range(theta_train, margin_rel=0.02):
    """The models' domain: each column's training range widened by margin_rel of its width on
    both sides. The service answers theta outside it with the full search (the networks have
    never seen such inputs; in-flight re-planning states are the usual case)."""
    lo, hi = theta_train.min(axis=0).astype(np.float64), theta_train.max(axis=0).astype(np.float64)
    pad = margin_rel * (hi - lo)
    return {"min": [float(x) for x in lo - pad], "max": [float(x) for x in hi + pad],
            "margin_rel": margin_rel,
            "from": f"training split, each column widened by {margin_rel:g} of its range"}


# ----------------------------------------------------------------------------- training
def build(kind, mean, std, out, args, which):
    if kind == "mlp":
        return ThetaMLP(mean, std, out, width=args.mlp_width, depth=args.mlp_depth)
    if which == "constraints":
        return ThetaTransformer(mean, std, out, args.d_model, args.heads, args.layers, args.ffn)
    return ThetaTransformer(mean, std, out, args.tf_d_model, args.tf_heads, args.tf_layers, args.tf_ffn)


def train(model, loss_fn, x_tr, y_tr, x_va, y_va, epochs, lr, batch, budget_s, log):
    """AdamW with warm-up and cosine decay over whichever ends first, the epochs or the time
    budget (progress = max(step fraction, time fraction)), so a budget-limited run still
    anneals. Keeps the weights of the best validation epoch."""
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * max(1, math.ceil(len(x_tr) / batch))
    best, best_state, t0, step = float("inf"), None, time.time(), 0
    g = torch.Generator().manual_seed(0)
    done = False
    for ep in range(epochs):
        model.train()
        perm = torch.randperm(len(x_tr), generator=g)
        for i in range(0, len(x_tr), batch):
            progress = max(step / steps, (time.time() - t0) / budget_s)
            if progress >= 1.0:
                done = True
                break
            warm = min(1.0, progress / 0.05)
            for group in opt.param_groups:
                group["lr"] = lr * warm * 0.5 * (1.0 + math.cos(math.pi * progress))
            idx = perm[i:i + batch]
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(model(x_tr[idx]), y_tr[idx])
            loss.backward()
            opt.step()
            step += 1
        model.eval()
        with torch.no_grad():
            va = float(loss_fn(model(x_va), y_va))
        if va < best:
            best, best_state = va, {k: v.clone() for k, v in model.state_dict().items()}
        log(f"  epoch {ep + 1}/{epochs}: validation loss {va:.6f} ({time.time() - t0:.0f} s)")
        if done:
            log(f"  time budget reached after {ep + 1} epochs")
            break
    model.load_state_dict(best_state)
    model.eval()
    return time.time() - t0


def choose_threshold(p_val, y_val, target_recall):
    """Largest threshold whose validation recall of tight bits reaches the target (the
    pipeline prefers keeping a constraint: a missed one costs a repair round)."""
    for t in [round(x, 3) for x in np.arange(0.5, 0.049, -0.025)] + [0.04, 0.03, 0.02, 0.01, 0.005]:
        pred = p_val >= t
        tp = (pred & (y_val > 0.5)).sum()
        if tp / max(1, (y_val > 0.5).sum()) >= target_recall:
            return t
    return 0.005


def bit_metrics(p, y, thr):
    pred = p >= thr
    truth = y > 0.5
    tp = (pred & truth).sum()
    return {
        "element_accuracy": float((pred == truth).mean()),
        "recall_tight": float(tp / max(1, truth.sum())),
        "precision_tight": float(tp / max(1, pred.sum())),
        "exact_match": float((pred == truth).all(axis=1).mean()),
        "missed_tight_per_sample": float((truth & ~pred).sum(axis=1).mean()),
        "extra_kept_per_sample": float((pred & ~truth).sum(axis=1).mean()),
    }


def export(module, path, opset):
    dummy = torch.zeros(2, 9)
    torch.onnx.export(
        module, (dummy,), str(path), input_names=["theta"], output_names=["output"],
        dynamic_axes={"theta": {0: "batch"}, "output": {0: "batch"}}, opset_version=opset,
        dynamo=False,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="dataset directory (manifest.json, dataset.npz)")
    ap.add_argument("--out", type=Path, required=True, help="output directory for the ONNX models")
    ap.add_argument("--arch", choices=["transformer", "mlp"], default="transformer")
    ap.add_argument("--d-model", type=int, default=64)
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--ffn", type=int, default=128)
    ap.add_argument("--tf-d-model", type=int, default=64)
    ap.add_argument("--tf-heads", type=int, default=4)
    ap.add_argument("--tf-layers", type=int, default=3)
    ap.add_argument("--tf-ffn", type=int, default=128)
    ap.add_argument("--mlp-width", type=int, default=256)
    ap.add_argument("--mlp-depth", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--tf-epochs", type=int, default=None, help="default: --epochs")
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--minutes", type=float, default=25.0, help="time budget per model (the shipped run is epoch-limited: 150 epochs end first)")
    ap.add_argument("--target-recall", type=float, default=0.999)
    ap.add_argument("--split-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--smoke", action="store_true", help="tiny model, two epochs (tests)")
    args = ap.parse_args()
    if args.smoke:
        args.d_model = args.tf_d_model = 16
        args.heads = args.tf_heads = 2
        args.layers = args.tf_layers = 1
        args.ffn = args.tf_ffn = 32
        args.mlp_width, args.mlp_depth = 32, 2
        args.epochs, args.minutes = 2, 1.0
    tf_epochs = args.tf_epochs or args.epochs

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731

    manifest, data_hash, theta, bits, tf = load_dataset(args.data)
    n, m = bits.shape
    tr, va, te = split(n, args.split_seed)
    log(f"{n} samples x {m} bits: train {len(tr)}, validation {len(va)}, test {len(te)}")
    mean = theta[tr].mean(axis=0)
    std = np.maximum(theta[tr].std(axis=0), 1e-6)
    tf_mean, tf_std = float(tf[tr].mean()), float(max(tf[tr].std(), 1e-6))

    X = torch.from_numpy(theta)
    Y = torch.from_numpy(bits)
    T = torch.from_numpy((tf - tf_mean) / tf_std).unsqueeze(1)

    log("constraint model")
    cm = build(args.arch, mean, std, m, args, "constraints")
    bce = nn.BCEWithLogitsLoss()
    c_time = train(cm, bce, X[tr], Y[tr], X[va], Y[va], args.epochs, args.lr, args.batch, 60 * args.minutes, log)
    log("final-time model")
    tm = build(args.arch, mean, std, 1, args, "tf")
    mse = nn.MSELoss()
    t_time = train(tm, mse, X[tr], T[tr], X[va], T[va], tf_epochs, args.lr, args.batch, 60 * args.minutes, log)

    prob_model, tf_model = Probabilities(cm).eval(), Seconds(tm, tf_mean, tf_std).eval()
    with torch.no_grad():
        p_va = prob_model(X[va]).numpy()
        p_te = prob_model(X[te]).numpy()
        tf_te = tf_model(X[te]).numpy()[:, 0]
    thr = choose_threshold(p_va, bits[va], args.target_recall)
    err = tf_te - tf[te]
    metrics = {
        "test_samples": int(len(te)),
        "threshold": thr,
        **bit_metrics(p_te, bits[te], thr),
        "element_accuracy_at_0_5": float(((p_te >= 0.5) == (bits[te] > 0.5)).mean()),
        "tf_rmse_s": float(np.sqrt((err ** 2).mean())),
        "tf_mse_s2": float((err ** 2).mean()),
        "tf_mae_s": float(np.abs(err).mean()),
        "tf_max_abs_error_s": float(np.abs(err).max()),
    }
    log(json.dumps(metrics, indent=1))

    args.out.mkdir(parents=True, exist_ok=True)
    export(prob_model, args.out / "constraints.onnx", args.opset)
    export(tf_model, args.out / "tf.onnx", args.opset)

    # Fixture for the Rust equality test: a few test-split inputs and PyTorch's outputs.
    fx = X[te[:8]]
    with torch.no_grad():
        fixture = {
            "theta": fx.numpy().astype(float).tolist(),
            "tight_prob": prob_model(fx).numpy().astype(float).tolist(),
            "tf_s": tf_model(fx).numpy()[:, 0].astype(float).tolist(),
        }
    (args.out / "fixture.json").write_text(json.dumps(fixture))
    # The held-out draws, by draw number, for `tpdg eval` (never used in training or selection).
    index = np.load(args.data / "dataset.npz")["index"]
    (args.out / "test_split.json").write_text(json.dumps({"index": [int(i) for i in index[te]]}))

    def arch(which):
        if args.arch == "mlp":
            return {"kind": "mlp", "width": args.mlp_width, "depth": args.mlp_depth}
        p = (args.d_model, args.heads, args.layers, args.ffn) if which == "c" else (
            args.tf_d_model, args.tf_heads, args.tf_layers, args.tf_ffn)
        return {"kind": "transformer", "tokens": "one per theta parameter + summary token",
                "d_model": p[0], "heads": p[1], "layers": p[2], "ffn": p[3]}

    out_manifest = {
        "format": FORMAT,
        "layout_fingerprint": manifest["layout_fingerprint"],
        "strategy_len": m,
        "inputs": {"name": "theta", "shape": ["batch", 9], "columns": manifest["theta_columns"],
                   "dtype": "float32", "units": "raw: degrees, metres, m/s (standardisation is inside the graph)",
                   "range": input_range(theta[tr])},
        "constraints": {"file": "constraints.onnx", "output": "per-entry probability of being tight, catalogue order",
                        "threshold": thr, "architecture": arch("c"),
                        "parameters": sum(p.numel() for p in cm.parameters()), "train_seconds": round(c_time, 1)},
        "tf": {"file": "tf.onnx", "output": "optimal final time tf*, s", "architecture": arch("t"),
               "parameters": sum(p.numel() for p in tm.parameters()), "train_seconds": round(t_time, 1)},
        "dataset": {"path": str(args.data), "manifest_sha256_16": data_hash, "samples": int(n),
                    "split": {"train": int(len(tr)), "validation": int(len(va)), "test": int(len(te)),
                              "seed": args.split_seed}},
        "training_command": " ".join(["scripts/train.py"] + sys.argv[1:]),
        "torch_version": torch.__version__,
        "test_metrics": metrics,
    }
    (args.out / "manifest.json").write_text(json.dumps(out_manifest, indent=2) + "\n")
    log(f"wrote {args.out}/constraints.onnx, tf.onnx, manifest.json, fixture.json, test_split.json")


if __name__ == "__main__":
    main()

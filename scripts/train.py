#!/usr/bin/env python3
"""Train the T-PDG strategy models and export them to ONNX for the Rust service.

Two models, as in the paper: one predicts which of the 8N-3 inequality constraints are tight
(per-bit probabilities, binary cross-entropy), the other the optimal final time tf* (MSE).

The inputs are the nine theta parameters and the current mass m0_kg (a re-planning vehicle is
lighter than at its first plan; the datasets' m0_kg column, NaN for first plans, which start at
the wet mass). Derived features a guidance engineer would compute (horizontal distance, speed,
closing speed, elevation, a time-to-go scale) are computed inside the graph from those ten.
Unlike the published code, each feature is its own token (a learned per-feature embedding of
its standardised value), so self-attention has a key per feature to attend over, and every
feature is standardised with its own mean and standard deviation. The features, the
standardisation (and tf's de-standardisation) are part of the exported graph: the service feeds
the raw ten columns in the dataset's units (degrees, metres, m/s, kg) and reads probabilities
and seconds.

Usage (the shipped models: several datasets are concatenated, each split on its own):
    scripts/train.py --data data/paper-40k data/flight-11 --out models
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
MASS_COLUMN = "m0_kg"
ROOT = Path(__file__).resolve().parent.parent


def default_wet_mass():
    """The configured wet mass (config/default.toml, vehicle.wet_mass_kg): the mass of every
    first plan, whose m0_kg is stored as NaN."""
    import tomllib
    with open(ROOT / "config" / "default.toml", "rb") as f:
        return float(tomllib.load(f)["vehicle"]["wet_mass_kg"])


# ----------------------------------------------------------------------------- features
DERIVED = ["r_horizontal_m", "speed_mps", "v_horizontal_mps", "closing_speed_mps",
           "sin_elevation", "time_scale_s"]


def features(x):
    """[B, 10] raw inputs (theta columns, m0_kg) -> [B, 16]: the inputs and the derived
    features in DERIVED order. Only ops every ONNX runtime has (Mul, Add, Sqrt, Div)."""
    r, v = x[:, 3:6], x[:, 6:9]
    rh = torch.sqrt(r[:, 0:1] ** 2 + r[:, 1:2] ** 2 + 1e-6)
    rn = torch.sqrt((r * r).sum(-1, keepdim=True) + 1e-6)
    vn = torch.sqrt((v * v).sum(-1, keepdim=True) + 1e-6)
    vh = torch.sqrt(v[:, 0:1] ** 2 + v[:, 1:2] ** 2 + 1e-6)
    closing = -(r * v).sum(-1, keepdim=True) / (rn + 1.0)
    sin_elev = r[:, 2:3] / (rn + 1.0)
    tscale = rn / (vn + 1.0)
    return torch.cat([x, rh, vn, vh, closing, sin_elev, tscale], dim=-1)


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

    def forward(self, x, summary_only=False):
        """x [B, T, d] -> [B, T, d]; with `summary_only`, [B, 1, d]: the summary token's output
        alone (its query attends over every token's key and value; the other tokens' queries,
        attention rows, projections and feed-forwards are skipped). The model's last block runs
        so, because the head reads only the summary token: the same output for a third to a
        half less work (the exported graph runs this too)."""
        b, t, d = x.shape
        h = self.n1(x)
        w, bias = self.qkv.weight, self.qkv.bias
        if summary_only:
            q = nn.functional.linear(h[:, :1], w[:d], bias[:d])
            k, v = nn.functional.linear(h, w[d:], bias[d:]).chunk(2, dim=-1)
            x, tq = x[:, :1], 1
        else:
            q, k, v = self.qkv(h).chunk(3, dim=-1)
            tq = t
        q = q.reshape(b, tq, self.h, self.dk).transpose(1, 2)
        k = k.reshape(b, t, self.h, self.dk).transpose(1, 2)
        v = v.reshape(b, t, self.h, self.dk).transpose(1, 2)
        # softmax as exp / sum: tract's Softmax runs a kernel call per 17-long row (slow); with
        # no max subtracted the clamp keeps exp finite. Scores over the shipped models' whole
        # input box stay within +-16, so the clamp never binds there: the same softmax.
        e = torch.exp(torch.clamp(q @ k.transpose(-1, -2) / math.sqrt(self.dk), -80.0, 80.0))
        att = e / e.sum(-1, keepdim=True)
        y = (att @ v).transpose(1, 2).reshape(b, tq, d)
        x = x + self.proj(y)
        return x + self.ff(self.n2(x))


class ThetaTransformer(nn.Module):
    """inputs [B, 10] (raw units) -> [B, out]: one token per feature plus a summary token.
    mean/std are the features' (see `features`)."""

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
        z = (features(theta) - self.mean) / self.std
        # z_i * w_i as one product with a block-diagonal [n, n*d] weight: in tract a matmul, a
        # sixth of the broadcast multiply's time (the same values: the other terms are zeros).
        n, d = self.w.shape
        wide = (torch.eye(n).unsqueeze(-1) * self.w.unsqueeze(0)).reshape(n, n * d)
        tok = (z @ wide).reshape(-1, n, d) + self.b  # [B, features, d]
        x = torch.cat([self.cls.expand(theta.shape[0], -1, -1), tok], dim=1)
        last = len(self.blocks) - 1
        for i, blk in enumerate(self.blocks):
            x = blk(x, summary_only=i == last)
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
        return self.net((features(theta) - self.mean) / self.std)


class Probabilities(nn.Module):
    """Exported constraint model: sigmoid of the logits."""

    def __init__(self, core):
        super().__init__()
        self.core = core

    def forward(self, theta):
        return torch.sigmoid(self.core(theta))


class Seconds(nn.Module):
    """Exported final-time model: de-standardised tf in seconds (exp of the de-standardised
    output when the model was trained on log tf*)."""

    def __init__(self, core, tf_mean, tf_std, log_target):
        super().__init__()
        self.core = core
        self.log_target = log_target
        self.register_buffer("tf_mean", torch.tensor(tf_mean, dtype=torch.float32))
        self.register_buffer("tf_std", torch.tensor(tf_std, dtype=torch.float32))

    def forward(self, theta):
        y = self.core(theta) * self.tf_std + self.tf_mean
        return torch.exp(y) if self.log_target else y


# ----------------------------------------------------------------------------- data
def load_dataset(path: Path, wet_mass_kg: float):
    """One dataset: its manifest, manifest hash, inputs [n, 10] (theta and the current mass,
    NaN replaced by the wet mass), tight bits, tf* and draw numbers."""
    manifest_bytes = (path / "manifest.json").read_bytes()
    manifest = json.loads(manifest_bytes)
    d = np.load(path / "dataset.npz")
    theta = d["theta"].astype(np.float64)
    m0 = d["m0_kg"].astype(np.float64) if "m0_kg" in d.files else np.full(len(theta), np.nan)
    m0 = np.where(np.isnan(m0), wet_mass_kg, m0)
    x = np.concatenate([theta, m0[:, None]], axis=1).astype(np.float32)
    bits = d["strategy"].astype(np.float32)
    tf = d["tf_s"].astype(np.float32)
    return manifest, hashlib.sha256(manifest_bytes).hexdigest()[:16], x, bits, tf, d["index"]


def tf_relative_metrics(pred, true, short_s=10.0):
    """Relative tf* errors, |pred / true - 1|: median, p90, p99 over all test samples and over
    those with tf* under short_s (re-plans near touchdown, where an absolute error of a second
    is a large fraction of the time to go)."""
    rel = np.abs(pred / true - 1.0)
    short = rel[true < short_s]
    out = {f"tf_rel_error_{k}": float(np.quantile(rel, q)) for k, q in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99))}
    out["tf_short_s"] = short_s
    out["tf_short_samples"] = int(len(short))
    out.update({f"tf_short_rel_error_{k}": (float(np.quantile(short, q)) if len(short) else None)
                for k, q in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99))})
    return out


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


def fit(job):
    """Builds and trains one model (a picklable job, so it can run in its own process):
    (which, feature mean, feature std, outputs, args, x_train, y_train, x_val, y_val, epochs)
    -> (trained weights, seconds). Weights, not the module: they unpickle in any process."""
    which, mean, std, out, args, x_tr, y_tr, x_va, y_va, epochs = job
    torch.manual_seed(args.seed)
    if args.parallel and args.threads >= 2:
        torch.set_num_threads(max(1, args.threads // 2))
    log = lambda s: print(f"[{which}] {s}", file=sys.stderr, flush=True)  # noqa: E731
    log(f"{which} model")
    model = build(args.arch, mean, std, out, args, which)
    loss = nn.BCEWithLogitsLoss() if which == "constraints" else nn.MSELoss()
    secs = train(model, loss, x_tr, y_tr, x_va, y_va, epochs, args.lr, args.batch, 60 * args.minutes, log)
    return model.state_dict(), secs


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
    dummy = torch.ones(2, 9 + 1)
    torch.onnx.export(
        module, (dummy,), str(path), input_names=["theta"], output_names=["output"],
        dynamic_axes={"theta": {0: "batch"}, "output": {0: "batch"}}, opset_version=opset,
        dynamo=False,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, nargs="+", required=True,
                    help="dataset directories (manifest.json, dataset.npz), concatenated; each is split on its own")
    ap.add_argument("--wet-mass-kg", type=float, default=None,
                    help="mass of first plans (NaN m0_kg); default: config/default.toml's vehicle.wet_mass_kg")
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
    ap.add_argument("--tf-target", choices=["seconds", "log"], default="seconds",
                    help="what the tf model regresses, standardised: tf* in seconds (the default, the shipped "
                         "models: the absolute error, long final times dominate) or log tf* (the relative error: "
                         "a re-plan 5 s from touchdown counts as much as a 60 s first plan; measured, not shipped, "
                         "BENCHMARKS.md)")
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
    ap.add_argument("--parallel", action=argparse.BooleanOptionalAction, default=True,
                    help="train the two models in two processes (with --threads >= 2)")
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

    wet = args.wet_mass_kg if args.wet_mass_kg is not None else default_wet_mass()
    parts, offset = [], 0
    for path in args.data:
        manifest, data_hash, x, b, t, index = load_dataset(path, wet)
        ptr, pva, pte = split(len(x), args.split_seed)
        parts.append({"path": path, "manifest": manifest, "hash": data_hash, "x": x, "bits": b, "tf": t,
                      "index": index, "split": (ptr + offset, pva + offset, pte + offset), "local_test": pte})
        offset += len(x)
        log(f"{path}: {len(x)} samples ({manifest.get('distribution', 'paper')})")
    fingerprints = {p["manifest"]["layout_fingerprint"] for p in parts}
    if len(fingerprints) != 1:
        sys.exit(f"datasets of different constraint layouts: {sorted(fingerprints)}")
    manifest = parts[0]["manifest"]
    theta = np.concatenate([p["x"] for p in parts])
    bits = np.concatenate([p["bits"] for p in parts])
    tf = np.concatenate([p["tf"] for p in parts])
    tr, va, te = (np.concatenate([p["split"][i] for p in parts]) for i in range(3))
    n, m = bits.shape
    log(f"{n} samples x {m} bits: train {len(tr)}, validation {len(va)}, test {len(te)}")
    with torch.no_grad():
        feats = features(torch.from_numpy(theta[tr])).numpy().astype(np.float64)
    mean = feats.mean(axis=0)
    std = np.maximum(feats.std(axis=0), 1e-6)
    log_target = args.tf_target == "log"
    tf_target = np.log(tf) if log_target else tf
    tf_mean, tf_std = float(tf_target[tr].mean()), float(max(tf_target[tr].std(), 1e-6))

    X = torch.from_numpy(theta)
    Y = torch.from_numpy(bits)
    T = torch.from_numpy((tf_target - tf_mean) / tf_std).unsqueeze(1)

    jobs = [("constraints", mean, std, m, args, X[tr], Y[tr], X[va], Y[va], args.epochs),
            ("tf", mean, std, 1, args, X[tr], T[tr], X[va], T[va], tf_epochs)]
    if args.parallel and args.threads >= 2:
        # The two models are independent: one process each, the threads shared out, which on a
        # small CPU beats two threads per model one after the other (the matmuls are small).
        import concurrent.futures
        import multiprocessing
        log(f"training both models in parallel, {args.threads // 2} thread(s) each")
        with concurrent.futures.ProcessPoolExecutor(
                max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
            results = list(pool.map(fit, jobs))
    else:
        results = [fit(j) for j in jobs]
    (c_state, c_time), (t_state, t_time) = results
    cm = build(args.arch, mean, std, m, args, "constraints")
    cm.load_state_dict(c_state)
    tm = build(args.arch, mean, std, 1, args, "tf")
    tm.load_state_dict(t_state)
    cm.eval()
    tm.eval()

    prob_model, tf_model = Probabilities(cm).eval(), Seconds(tm, tf_mean, tf_std, log_target).eval()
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
        **tf_relative_metrics(tf_te, tf[te]),
    }
    with torch.no_grad():
        by = {}
        for p in parts:
            idx = p["split"][2]
            pp = prob_model(X[idx]).numpy()
            e = tf_model(X[idx]).numpy()[:, 0] - tf[idx]
            by[str(p["path"])] = {"test_samples": int(len(idx)), **bit_metrics(pp, bits[idx], thr),
                                  "tf_rmse_s": float(np.sqrt((e ** 2).mean())) if len(idx) else None}
    metrics["by_dataset"] = by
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
    # The held-out draws, by draw number, for `tpdg eval` (never used in training or selection):
    # `index` for the first dataset, `datasets` for each (matched by manifest hash).
    split_json = {
        "index": [int(i) for i in parts[0]["index"][parts[0]["local_test"]]],
        "datasets": [{"path": str(p["path"]), "manifest_sha256_16": p["hash"],
                      "index": [int(i) for i in p["index"][p["local_test"]]]} for p in parts],
    }
    (args.out / "test_split.json").write_text(json.dumps(split_json))

    def arch(which):
        if args.arch == "mlp":
            return {"kind": "mlp", "width": args.mlp_width, "depth": args.mlp_depth}
        p = (args.d_model, args.heads, args.layers, args.ffn) if which == "c" else (
            args.tf_d_model, args.tf_heads, args.tf_layers, args.tf_ffn)
        return {"kind": "transformer", "tokens": "one per feature (inputs and derived) + summary token",
                "d_model": p[0], "heads": p[1], "layers": p[2], "ffn": p[3]}

    out_manifest = {
        "format": FORMAT,
        "layout_fingerprint": manifest["layout_fingerprint"],
        "strategy_len": m,
        "inputs": {"name": "theta", "shape": ["batch", theta.shape[1]],
                   "columns": manifest["theta_columns"] + [MASS_COLUMN],
                   "dtype": "float32",
                   "units": "raw: degrees, metres, m/s, kg (features and standardisation are inside the graph)",
                   "derived_features": DERIVED, "first_plan_mass_kg": wet,
                   "range": input_range(theta[tr])},
        "constraints": {"file": "constraints.onnx", "output": "per-entry probability of being tight, catalogue order",
                        "threshold": thr, "architecture": arch("c"),
                        "parameters": sum(p.numel() for p in cm.parameters()), "train_seconds": round(c_time, 1)},
        "tf": {"file": "tf.onnx", "output": "optimal final time tf*, s", "target": args.tf_target,
               "architecture": arch("t"),
               "parameters": sum(p.numel() for p in tm.parameters()), "train_seconds": round(t_time, 1)},
        "dataset": {"path": " ".join(str(p["path"]) for p in parts),
                    "manifest_sha256_16": parts[0]["hash"], "samples": int(n),
                    "parts": [{"path": str(p["path"]), "manifest_sha256_16": p["hash"],
                               "distribution": p["manifest"].get("distribution", "paper"),
                               "seed": (p["manifest"].get("sampler") or {}).get("seed"),
                               "samples": int(len(p["x"])), "test": int(len(p["local_test"]))}
                              for p in parts],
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

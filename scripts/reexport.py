#!/usr/bin/env python3
"""Re-export a trained model set's ONNX graphs with the current `train.py` graph code, without
retraining: the weights are read back from the set's ONNX files into `train.py`'s PyTorch
modules (architecture from its manifest.json) and exported again, and the other files
(manifest.json, fixture.json, test_split.json) are copied unchanged.

Why: a change to how the graph computes (not what), such as the last block computing only the
summary token the head reads, makes the shipped models cheaper to run while the trained weights,
their metrics and the fixture stay valid. The script refuses to write unless the re-built
PyTorch modules reproduce the set's fixture (PyTorch's outputs at training time) within 1e-5,
which proves the weights were read back into the right places; `tpdg model check --models OUT`
then checks the new ONNX files in tract against the same fixture.

Usage:
    $(scripts/venv.sh) scripts/reexport.py --models models --out /tmp/models-lean
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import onnx
import onnx.numpy_helper
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import train  # noqa: E402  (the graph code lives there)


def initializers(model):
    """name -> numpy array for every initializer of the ONNX model."""
    return {i.name: onnx.numpy_helper.to_array(i) for i in model.graph.initializer}


def matmul_weights(model):
    """The exporter stores an nn.Linear's weight, when the graph multiplies by it, as a
    transposed initializer named `onnx::MatMul_K`: in module order (the order of the MatMul
    nodes reading them) each block's qkv, proj, ff.0 and ff.2 weights. A block that computes
    only the summary token slices its qkv weight, which then stays a named initializer
    (`core.blocks.I.qkv.weight`) and is not in this list."""
    names = {i.name for i in model.graph.initializer if i.name.startswith("onnx::MatMul")}
    order = []
    for node in model.graph.node:
        for inp in node.input:
            if inp in names and inp not in order:
                order.append(inp)
    return order


def rebuild(path, arch, out_width):
    """A train.ThetaTransformer holding the weights of the ONNX file `path` (exported by
    train.py before or after the summary-only last block and the embedding as one product)."""
    if arch.get("kind") != "transformer":
        raise SystemExit(f"{path}: only transformer sets are re-exported (architecture {arch})")
    model = onnx.load(str(path))
    init = initializers(model)
    n, d = len(init["core.mean"]), arch["d_model"]
    core = train.ThetaTransformer(init["core.mean"], init["core.std"], out_width, d,
                                  arch["heads"], arch["layers"], arch["ffn"])
    state = {k[len("core."):]: torch.from_numpy(np.array(v)) for k, v in init.items() if k.startswith("core.")}
    if "w" not in state:
        # The per-feature value embedding, exported as its broadcast [1, n, d] factor.
        wide = [k for k, v in init.items() if k.startswith("onnx::Mul") and list(v.shape) == [1, n, d]]
        if len(wide) != 1:
            raise SystemExit(f"{path}: no single [1, {n}, {d}] embedding weight ({wide})")
        state["w"] = torch.from_numpy(np.array(init[wide[0]])[0].copy())
    mm = iter(matmul_weights(model))
    for layer in range(arch["layers"]):
        linears = ["proj", "ff.0", "ff.2"]
        if f"blocks.{layer}.qkv.weight" not in state:
            linears.insert(0, "qkv")
        for which in linears:
            name = next(mm, None)
            if name is None:
                raise SystemExit(f"{path}: too few MatMul weights for {arch['layers']} blocks")
            state[f"blocks.{layer}.{which}.weight"] = torch.from_numpy(np.array(init[name]).T.copy())
    if next(mm, None) is not None:
        raise SystemExit(f"{path}: more MatMul weights than {arch['layers']} blocks hold")
    missing = set(core.state_dict()) - set(state)
    if missing:
        raise SystemExit(f"{path}: weights not found for {sorted(missing)}")
    core.load_state_dict(state)
    return core.eval(), init


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", type=Path, required=True, help="the trained set (manifest.json, *.onnx, fixture.json)")
    ap.add_argument("--out", type=Path, required=True, help="where to write the re-exported set")
    ap.add_argument("--opset", type=int, default=17)
    args = ap.parse_args()
    manifest = json.loads((args.models / "manifest.json").read_text())
    fixture = json.loads((args.models / "fixture.json").read_text())

    c_core, _ = rebuild(args.models / manifest["constraints"]["file"],
                        manifest["constraints"]["architecture"], manifest["strategy_len"])
    t_core, t_init = rebuild(args.models / manifest["tf"]["file"], manifest["tf"]["architecture"], 1)
    log_target = manifest["tf"].get("target", "seconds") == "log"
    prob = train.Probabilities(c_core).eval()
    secs = train.Seconds(t_core, float(t_init["tf_mean"]), float(t_init["tf_std"]), log_target).eval()

    x = torch.tensor(fixture["theta"], dtype=torch.float32)
    with torch.no_grad():
        dp = np.abs(prob(x).numpy() - np.array(fixture["tight_prob"])).max()
        dt = np.abs(secs(x).numpy()[:, 0] - np.array(fixture["tf_s"])).max()
    print(f"rebuilt modules vs the fixture: max |d prob| {dp:.2e}, max |d tf| {dt:.2e} s")
    if dp > 1e-5 or dt > 1e-5 * max(1.0, float(np.abs(fixture["tf_s"]).max())):
        raise SystemExit("the rebuilt modules do not reproduce the fixture: not writing")

    args.out.mkdir(parents=True, exist_ok=True)
    train.export(prob, args.out / manifest["constraints"]["file"], args.opset)
    train.export(secs, args.out / manifest["tf"]["file"], args.opset)
    for f in ("manifest.json", "fixture.json", "test_split.json"):
        if (args.models / f).exists() and (args.models / f).resolve() != (args.out / f).resolve():
            shutil.copy(args.models / f, args.out / f)
    for f in (manifest["constraints"]["file"], manifest["tf"]["file"]):
        print(f"wrote {args.out / f}: {len(onnx.load(str(args.out / f)).graph.node)} nodes")


if __name__ == "__main__":
    main()

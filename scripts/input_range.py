#!/usr/bin/env python3
"""Adds the models' input domain (inputs.range) to an existing models/manifest.json.

    $(scripts/venv.sh) scripts/input_range.py --data data/train-61k --models models

It recomputes the training split exactly as scripts/train.py does (same split seed, read from
the manifest) and writes the same `inputs.range` that train.py now writes itself, so models
trained before the field existed need not be retrained to get it.
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train import input_range, load_dataset, split  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--models", type=Path, required=True)
    args = ap.parse_args()
    path = args.models / "manifest.json"
    m = json.loads(path.read_text())
    _, data_hash, theta, _, _ = load_dataset(args.data)
    if data_hash != m["dataset"]["manifest_sha256_16"]:
        sys.exit(f"{args.data} is not the dataset these models were trained on")
    tr, _, _ = split(len(theta), m["dataset"]["split"]["seed"])
    if len(tr) != m["dataset"]["split"]["train"]:
        sys.exit("training split size differs from the manifest")
    m["inputs"]["range"] = input_range(theta[tr])
    path.write_text(json.dumps(m, indent=2) + "\n")
    print(f"{path}: inputs.range = {m['inputs']['range']}")


if __name__ == "__main__":
    main()

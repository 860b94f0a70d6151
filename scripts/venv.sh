#!/usr/bin/env bash
# Creates (or reuses) scripts/.venv with the pinned requirements and prints its python path.
# PyTorch from PyPI is the CUDA build (several GB): installed once, reused afterwards.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${TPDG_VENV:-$here/.venv}"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$here/requirements.txt" | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python3 -m venv "$venv" >&2
  "$venv/bin/python" -m pip install --quiet --upgrade pip >&2
  "$venv/bin/python" -m pip install --quiet -r "$here/requirements.txt" >&2
  echo "$want" > "$stamp"
fi
echo "$venv/bin/python"

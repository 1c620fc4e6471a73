#!/usr/bin/env bash
# Fetch every wheel of docker/requirements.txt (the image's lock) into docker/wheels on the
# host, so that the image build installs them with --no-index and needs no network. An sdist
# in the lock is built into a wheel here. The CPU torch wheel comes from the configured pip
# indexes, else from TORCH_INDEX (default PyTorch's CPU index).
#   scripts/fetch-wheels.sh [PYTHON]    (default .venv/bin/python, a Python 3.11 like the image's)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:-.venv/bin/python}
DEST=docker/wheels
TORCH_INDEX=${TORCH_INDEX:-https://download.pytorch.org/whl/cpu}
mkdir -p "$DEST"
lock=docker/requirements.txt
t0=$(date +%s)
# torch first: the +cpu local version is on PyTorch's index, or on a mirror configured for pip
torch=$(grep '^torch==' "$lock")
"$PY" -m pip download -q --no-deps --only-binary=:all: -d "$DEST" "$torch" 2>/dev/null \
  || "$PY" -m pip download -q --no-deps --only-binary=:all: -d "$DEST" \
       --extra-index-url "$TORCH_INDEX" "$torch"
grep -v '^torch==' "$lock" | "$PY" -m pip wheel -q --no-deps -w "$DEST" -r /dev/stdin
echo "fetch-wheels: $(ls "$DEST"/*.whl | wc -l) wheels, $(du -sh "$DEST" | cut -f1), in $(( $(date +%s) - t0 )) s -> $DEST"

#!/usr/bin/env bash
# One-time setup of a fresh machine: a virtualenv in .venv with reachfcn installed (editable) and its test tools.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
# Every version from requirements.lock (the versions the recorded results were made with). The CPU build of
# PyTorch first: a plain `torch` requirement would pull a multi-GB CUDA build (see the README for CUDA).
python -m pip install -q -c requirements.lock "torch==2.13.0"
python -m pip install -q -c requirements.lock -e ".[test]"

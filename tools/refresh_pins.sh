#!/usr/bin/env bash
# Move constraints.txt forward: the newest versions pyproject.toml allows, installed in a scratch venv and checked by
# the whole of CI's work (ruff, mypy, the suite). The lock is rewritten only if all of it passes; on a failure the
# scratch venv is kept for a look and the lock stays as it was.
#
#   tools/refresh_pins.sh           every floating package to its newest; the exact tool pins (mypy, ruff, types-*)
#                                   stay as pyproject.toml has them
#   tools/refresh_pins.sh --tools   the exact tool pins too: the newest mypy, ruff and stubs, written back into
#                                   pyproject.toml when they pass (fix what a new mypy finds first)
set -euo pipefail
cd "$(dirname "$0")/.."
tools=0
if [[ "${1:-}" == "--tools" ]]; then tools=1; fi
scratch="$(mktemp -d)"
echo "scratch venv: $scratch/venv"
python3.11 -m venv "$scratch/venv"
# shellcheck disable=SC1091
. "$scratch/venv/bin/activate"
pip install -q torch==2.13.0          # the CPU wheel (a looser spec pulls a multi-GB CUDA build)
pip install -q -e '.[all]'            # no -c: the newest that pyproject.toml allows
if [[ $tools == 1 ]]; then
    pip install -q -U mypy ruff types-PyYAML types-tqdm types-requests
fi
ruff check .
ruff format --check .
mypy
python -m pytest -n auto -p no:cacheprovider
if [[ $tools == 1 ]]; then
    python tools/pins.py --out constraints.txt --sync-pyproject
else
    python tools/pins.py --out constraints.txt
fi
python tools/pins.py --check
git --no-pager diff --stat -- constraints.txt pyproject.toml
echo "passed: commit constraints.txt (and pyproject.toml with --tools); rm -r $scratch"

#!/usr/bin/env bash
# Packaging check (run by CI through `make wheel-check`): build the wheel, show that it installs one
# top-level import package (pivot_gym), install it into a fresh venv and run every command from an
# empty directory, far from the source tree. Everything it makes lives in one temporary folder,
# removed on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
python="${1:-python3}"
torch_req="${TORCH:-torch==2.13.0}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
step() { printf '==> %s\n' "$*"; }

step "build the wheel"
"$python" -m pip wheel --quiet --no-deps --wheel-dir "$work/dist" . 2>&1 | grep -v -i "warning" || true
wheel="$(ls "$work"/dist/pivot_gym-*.whl)"
step "top-level import names in $(basename "$wheel")"
"$python" - "$wheel" <<'PY'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
top = sorted({n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))})
print("   ", top)
if top != ["pivot_gym"]:
    raise SystemExit(f"wheel installs {top}, expected ['pivot_gym'] only")
PY

step "install it into a fresh venv"
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$torch_req"
"$work/venv/bin/python" -m pip install --quiet "${wheel}[rl,plots,ray,stats]"
bin="$work/venv/bin"

mkdir "$work/empty" && cd "$work/empty"
# A short benchmark (every learned policy and baseline, two conditions, 8 episodes): the check is that the command
# works from the wheel with its packaged policies; the full run's time is measured in docs/benchmark.md.
step "from an empty directory: pivot-gym benchmark (short)"
"$bin/pivot-gym" benchmark --out bench --episodes 8 --conditions nominal realistic --design-rate-conditions nominal | tail -n 3
step "pivot-gym reproduce"
"$bin/pivot-gym" reproduce --out repro | tail -n 1
step "pivot-gym train --algo ppo --timesteps 2048"
"$bin/pivot-gym" train --algo ppo --timesteps 2048 --eval-freq 1024 --eval-episodes 2 --out run --no-progress
step "pivot-gym train --algo ppo --recipe robust --timesteps 1024 (the packaged robust config)"
"$bin/pivot-gym" train --algo ppo --recipe robust --timesteps 1024 --eval-freq 0 --out run_robust --no-progress
step "pivot-gym sweep --config small (the packaged sweep file)"
"$bin/pivot-gym" sweep --config small --out sweep | tail -n 1
step "wheel check passed"

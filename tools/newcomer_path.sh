#!/usr/bin/env bash
# The README's path from nothing to DSEC-MOD data, run end to end against a local mirror laid out like the
# official DSEC server (docs/download.md shows its output). No real DSEC sequence can be fetched here, so each of
# DSEC-MOD's 16 sequence names holds the same 3 s synthetic day sequence's five files (hard links): the listing has
# the real layout and names, the sizes are the synthetic ones. The labels are the real DSEC-GT.pkl's, so they do
# not match the synthetic pictures; the path is what this run shows.
#   bash tools/newcomer_path.sh WORK_DIR [DSEC-GT.pkl]   (default: ../shared/realdata/renet/DSEC-GT.pkl)
set -euo pipefail
work=${1:?give a work folder}
pickle=${2:-"$(cd "$(dirname "$0")/.." && pwd)/../shared/realdata/renet/DSEC-GT.pkl"}
mkdir -p "$work" && cd "$work"
[ -d synth/synth_day ] || dsecmod synth synth --name synth_day --seconds 3 --seed 0 --quiet
[ -d mirror ] || {
  dsecmod mirror pack synth/synth_day --out packed
  python - <<'PY'
import os
from pathlib import Path
from dsecmod.download.catalog import dsec_parts, named_sets
parts = dsec_parts()
for name in named_sets()["dsec-mod"]:
    folder = Path("mirror") / parts[name] / name
    folder.mkdir(parents=True)
    for source in Path("packed/train/synth_day").iterdir():
        os.link(source, folder / source.name.replace("synth_day", name))
PY
}
dsecmod mirror serve mirror --port 0 > serve.log & server=$!
trap 'kill $server' EXIT
until grep -q http serve.log; do sleep 0.2; done
export DSECMOD_DSEC_URL=$(grep -o 'http://[0-9.:]*' serve.log | head -1)   # a lab mirror, as a user would set it
set -x
dsecmod download dsec-mod --out dsec --dry-run
time dsecmod download zurich_city_13_a zurich_city_04_e --out dsec
dsecmod download zurich_city_13_a zurich_city_04_e --out dsec --quiet        # a rerun fetches nothing
dsecmod info dsec/zurich_city_13_a
dsecmod labels import --from renet-pkl "$pickle" --out labels
time dsecmod convert dsec/zurich_city_13_a dsec/zurich_city_04_e --out converted --labels labels --workers 2 --quiet
dsecmod export shards converted --out shards --split-file dsec-mod --quiet
dsecmod export verify shards

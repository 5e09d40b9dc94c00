#!/usr/bin/env bash
# The viewer's soak (docs/reliability.md, "The viewer"): `pbvr view` scripted for FRAMES frames
# (default 10000) with camera moves and, every 25 frames, the next of a transfer-function edit,
# a field switch, a resize and a volume switch, on a two-member .pvd series, on the CPU backend
# and on the GPU backend (lavapipe when there is no GPU), under xvfb-run when there is no
# display. Prints per backend the resident memory and the C heap (in use, held) at frame 100
# (after the first full cycle of edits) and at the end, and the growth between them; the frame
# logs stay in OUT. Needs a release build with the viewer (built here) and ../shared/datasets.
#
#   scripts/soak.sh              # 10,000 frames per backend
#   FRAMES=2000 OUT=/tmp/s scripts/soak.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
SHARED=${SHARED:-$ROOT/../shared}
FRAMES=${FRAMES:-10000}
OUT=${OUT:-$(mktemp -d)}
BACKENDS=${BACKENDS:-"cpu gpu"}
mkdir -p "$OUT"
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
cargo build --release -p pbvr-cli
BIN=$ROOT/target/release/pbvr

# A two-member series of a three-field mesh (scalars f and g, the vector velocity).
cp "$SHARED/datasets/fixtures/cube_tet_multifield.vtu" "$OUT/m0.vtu"
cp "$SHARED/datasets/fixtures/cube_tet_multifield.vtu" "$OUT/m1.vtu"
cat >"$OUT/series.pvd" <<EOF
<?xml version="1.0"?>
<VTKFile type="Collection" version="0.1">
  <Collection>
    <DataSet timestep="0" file="m0.vtu"/>
    <DataSet timestep="1" file="m1.vtu"/>
  </Collection>
</VTKFile>
EOF

X=()
if [ -z "${DISPLAY:-}" ]; then X=(xvfb-run -a -s "-screen 0 1280x1024x24"); fi
for b in $BACKENDS; do
    echo "== $b: $FRAMES frames" >&2
    t0=$(date +%s)
    "${X[@]}" "$BIN" view "$OUT/series.pvd" --backend "$b" --budget-ms 20 --orbit 0.5 \
        --frames "$FRAMES" --soak-every 25 --frame-log "$OUT/$b.jsonl" --exit >"$OUT/$b.out" 2>&1 \
        || { echo "$b: pbvr view failed:" >&2; tail -20 "$OUT/$b.out" >&2; exit 1; }
    echo "$b: $(($(date +%s) - t0)) s" >"$OUT/$b.time"
done

python3 - "$OUT" $BACKENDS <<'PY'
import json, sys, os
out, backends = sys.argv[1], sys.argv[2:]
for b in backends:
    rows = [json.loads(l) for l in open(os.path.join(out, b + ".jsonl"))]
    at = {r["frame"]: r for r in rows}
    first, last = at.get(100, rows[0]), rows[-1]
    def g(r, k): return r.get(k) if r.get(k) is not None else float("nan")
    every = ", ".join(f"{g(r, 'rss_mb'):.1f}" for r in rows if r["frame"] % 1000 == 0)
    print(f"{b}: {len(rows)} frames ({open(os.path.join(out, b + '.time')).read().split(': ')[1].strip()}); "
          f"resident {g(first, 'rss_mb'):.1f} MiB at frame {first['frame']} -> {g(last, 'rss_mb'):.1f} at frame {last['frame']} "
          f"({(g(last, 'rss_mb') / g(first, 'rss_mb') - 1) * 100:+.1f} %); "
          f"C heap in use {g(first, 'heap_mb'):.1f} -> {g(last, 'heap_mb'):.1f} MiB, held {g(first, 'heap_held_mb'):.1f} -> {g(last, 'heap_held_mb'):.1f} MiB; "
          f"resident every 1000 frames: {every}")
PY

#!/usr/bin/env bash
# Times the views from inside the mesh and the opaque view (issue 14, BENCHMARKS.md "Views from
# inside the mesh and opaque views"): each scene of benches/inside with the particle renderer
# (physical mode, 16 ensembles, as the scene says) and with pbvr's exact ray caster on the same
# view and size, the inside rfa view at three sizes (time against pixels), and the opaque view
# against the same view at the shared scene's opacity. Prints the markdown table; the raw JSON of
# every run stays in $OUT. Needs ../shared (datasets) and python3.
#
#   scripts/bench_inside.sh                          # builds target/release/pbvr (no viewer)
#   BIN=path/to/pbvr BEFORE=path/to/old/pbvr scripts/bench_inside.sh   # time given builds; BEFORE
#                                                    # adds the "before" column (an older pbvr)
#   REPEAT=5 scripts/bench_inside.sh                 # rounds per run (default 3): the table shows medians
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=${OUT:-$(mktemp -d)}
mkdir -p "$OUT"
if [ -z "${BIN:-}" ]; then
    cargo build --release -p pbvr-cli --no-default-features
    BIN=$ROOT/target/release/pbvr
fi
S=$ROOT/benches/inside
[ -f "$S/block_333k.vtu" ] || "$BIN" gen --cells 333000 -o "$S/block_333k.vtu" >/dev/null

# name, binary, scene, then render flags: the JSON report, or the error text, in $OUT/name.json
run() {
    local name=$1 bin=$2 scene=$3
    shift 3
    echo "== $name" >&2
    if ! "$bin" render "$scene" -o "$OUT/$name.png" --json "$@" >"$OUT/$name.json" 2>"$OUT/$name.err"; then
        echo "{\"error\": $(python3 -c 'import json,sys; print(json.dumps(open(sys.argv[1]).read().strip()[-300:]))' "$OUT/$name.err")}" >"$OUT/$name.json"
    fi
}

# REPEAT rounds (default 3), interleaved; the table takes each run's median frame time.
for k in $(seq "${REPEAT:-3}"); do
    for v in rfa_inside fighter_inside block_centre fighter_opaque fighter_shared_opacity; do
        run "$v.r$k" "$BIN" "$S/$v.json"
        run "${v}_raycast.r$k" "$BIN" "$S/$v.json" --method raycast
        if [ -n "${BEFORE:-}" ]; then run "${v}_before.r$k" "$BEFORE" "$S/$v.json"; fi
    done
    for size in 160x120 640x480; do
        run "rfa_inside_$size.r$k" "$BIN" "$S/rfa_inside.json" --size "$size"
        run "rfa_inside_${size}_raycast.r$k" "$BIN" "$S/rfa_inside.json" --size "$size" --method raycast
    done
done

python3 - "$OUT" "${BEFORE:+yes}" <<'PY'
import json, os, sys
out, before = sys.argv[1], sys.argv[2] == "yes"
import glob
def J1(p):
    t = open(p).read()
    return json.loads(t[t.index("{"):]) if "{" in t else {"error": t.strip()}
def J(n):
    """The run of `n` with the median frame time over its rounds (the first error otherwise)."""
    runs = [J1(p) for p in sorted(glob.glob(os.path.join(out, n + ".r*.json")))]
    ok = sorted((r for r in runs if "frame_ms" in r), key=lambda r: r["frame_ms"])
    if not ok:
        return runs[0] if runs else {"error": "not run"}
    return ok[(len(ok) - 1) // 2]
def secs(d):
    if "error" in d:
        return "refused" if "candidates" in d["error"] else "error"
    return f"{d['frame_ms'] / 1e3:.2f}"
print("| view | size | pbvr 16 ens. (s) | candidates / pixel | clipped away | culled | off screen | ray caster (s) | pbvr / ray caster |"
      + (" before (s) | before: candidates / pixel |" if before else ""))
print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: | ---: |" if before else ""))
rows = [(v, v) for v in ["rfa_inside", "fighter_inside", "block_centre", "fighter_opaque", "fighter_shared_opacity"]]
rows[1:1] = [("rfa_inside_160x120", "rfa_inside"), ("rfa_inside_640x480", "rfa_inside")]
for name, view in rows:
    a, r = J(name), J(name + "_raycast")
    px = a.get("width", 0) * a.get("height", 0)
    size = f"{a.get('width', '?')}x{a.get('height', '?')}"
    cpp = f"{a['candidates'] / px:.0f}" if "candidates" in a and px else "–"
    ratio = f"{a['frame_ms'] / r['frame_ms']:.2f}" if "frame_ms" in a and "frame_ms" in r else "–"
    clip = f"{a.get('candidates_clipped', 0):.3g}" if "error" not in a else "–"
    cull = f"{a.get('candidates_culled', 0):.3g}" if "error" not in a else "–"
    off = f"{a.get('candidates_off_screen', 0):.3g}" if "error" not in a else "–"
    line = f"| {view} | {size} | {secs(a)} | {cpp} | {clip} | {cull} | {off} | {secs(r)} | {ratio} |"
    if before:
        if glob.glob(os.path.join(out, name + "_before.r*.json")):
            b = J(name + "_before")
            bcpp = f"{b['candidates'] / px:.0f}" if "candidates" in b and px else "–"
            line += f" {secs(b)} | {bcpp} |"
        else:
            line += " | |"
    print(line)
o, s = J("fighter_opaque"), J("fighter_shared_opacity")
if "frame_ms" in o and "frame_ms" in s:
    print(f"\nopaque / shared opacity, same view: {o['frame_ms'] / s['frame_ms']:.2f}x")
PY

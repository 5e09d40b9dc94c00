#!/usr/bin/env bash
# The GPU backend on a real GPU (docs/gpu.md): correctness tests and benchmarks, for a lent
# machine without network and with a few minutes.
#
#   bash scripts/gpu_check.sh bundle          # here (cargo): build and pack everything into gpu_bundle/
#   bash scripts/gpu_check.sh run [--quick]   # there, from the repository root: results in $OUT/gpu_check
#
# `bundle` builds the `pbvr` binary (the dev profile, optimised) and the GPU test binaries (golden vectors, agreement,
# every view) once, strips them fully, and gzips them with the shared meshes beside the Vulkan
# loader (libvulkan.so.1), the shared scenes and the inside/opaque bench scenes into gpu_bundle/
# (git-ignored, at most 40 MiB: carry it to the machine). `run` needs only that folder and the
# GPU's Vulkan driver: it unpacks into a temporary folder, points the loader at the NVIDIA
# manifest when the loader's own folders hold none, and runs every step even when one fails.
# Each step's output goes to $OUT/gpu_check (./gpu_check_out/gpu_check without $OUT);
# summary.md has one line per step (passed / failed, and why), the benchmark table and a last
# line `N passed, M failed`; the script exits 1 when any step failed. `--quick` draws small
# pictures and 2 frames a bench (a dry run on lavapipe: docs/gpu.md says how long it takes).
set -uo pipefail
cd "$(dirname "$0")/.."
B=gpu_bundle
LIMIT_MIB=40

bundle() {
    set -e
    if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
        export PATH="$HOME/.cargo/bin:$PATH"
    fi
    rm -rf "$B" && mkdir -p "$B/bin" "$B/lib" "$B/shared/scenes" "$B/shared/datasets" "$B/inside"
    # The workspace's one build profile (dev: opt-level 2, what CI and the tests build), so the
    # bundle costs no second build of the dependencies.
    cargo build --locked -p pbvr-cli
    # The test binaries (test profile, the same settings): their paths from cargo's JSON.
    local tests
    tests=$(cargo test --locked -p pbvr-gpu --no-run --message-format=json 2>/dev/null |
        python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] in ("golden", "agreement", "every_view"):
        print(m["target"]["name"], m["executable"])')
    local target="${CARGO_TARGET_DIR:-target}"
    cp "$target/debug/pbvr" "$B/bin/pbvr"
    while read -r name exe; do cp "$exe" "$B/bin/test_$name"; done <<<"$tests"
    for f in "$B"/bin/*; do
        strip --strip-all "$f"
        gzip -9 "$f"
    done
    local loader
    loader=$(ldconfig -p | awk '/libvulkan.so.1 .*x86-64/ {print $NF; exit}')
    cp -L "$loader" "$B/lib/libvulkan.so.1"
    cp ../shared/scenes/*.json "$B/shared/scenes/"
    for m in rfa fighter; do gzip -9 -c "../shared/datasets/$m.vtu" >"$B/shared/datasets/$m.vtu.gz"; done
    cp benches/inside/*.json "$B/inside/"
    du -sh "$B"
    ls -la "$B/bin" "$B/shared/datasets"
    local kib
    kib=$(du -sk "$B" | cut -f1)
    if [ "$kib" -gt $((LIMIT_MIB * 1024)) ]; then
        echo "gpu_check.sh: the bundle is $((kib / 1024)) MiB, over its $LIMIT_MIB MiB" >&2
        exit 1
    fi
}

# The Vulkan loader finds no driver in NVIDIA's containers: their manifest sits in the driver's
# own folders. Point it there when the loader's folders hold none and nothing else is set.
find_driver() {
    if [ -n "${VK_DRIVER_FILES:-}${VK_ICD_FILENAMES:-}" ]; then return; fi
    if ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json /usr/local/share/vulkan/icd.d/*.json >/dev/null 2>&1; then
        return
    fi
    local m
    for m in /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json /usr/local/nvidia/icd.d/nvidia_icd.json \
        $(find /usr/local/nvidia /usr/lib/x86_64-linux-gnu /usr/share/nvidia /etc -name 'nvidia_icd*.json' 2>/dev/null); do
        if [ -f "$m" ]; then
            export VK_DRIVER_FILES="$m"
            echo "gpu_check.sh: VK_DRIVER_FILES=$m (the loader's own folders hold no driver manifest)"
            return
        fi
    done
}

run() {
    local quick=0
    [ "${1:-}" = "--quick" ] && quick=1
    local out="${OUT:-$PWD/gpu_check_out}/gpu_check"
    mkdir -p "$out"
    : >"$out/steps.txt"
    : >"$out/log.txt"
    if [ ! -d "$B/bin" ]; then
        echo "gpu_check.sh: no $B/ here: run 'bash scripts/gpu_check.sh bundle' first and carry it" >&2
        echo "- failed: bundle (no $B/ folder)" >"$out/summary.md"
        echo "0 passed, 1 failed" >>"$out/summary.md"
        exit 1
    fi
    # The unpacked bundle (global: the EXIT trap runs after this function has returned).
    U=$(mktemp -d)
    trap 'rm -rf "${U:-}"' EXIT
    local u="$U"
    mkdir -p "$u/bin" "$u/shared/datasets" "$u/scenes"
    for f in "$B"/bin/*.gz; do gzip -dc "$f" >"$u/bin/$(basename "$f" .gz)"; done
    chmod +x "$u"/bin/*
    for f in "$B"/shared/datasets/*.gz; do gzip -dc "$f" >"$u/shared/datasets/$(basename "$f" .gz)"; done
    cp -r "$B/shared/scenes" "$u/shared/scenes"
    # The bench scenes with their meshes pointed at the unpacked copies.
    python3 - "$B/inside" "$u/shared/scenes" "$u/scenes" "$u/shared/datasets" <<'EOF'
import json, os, sys
inside, shared, dst, data = sys.argv[1:]
for d in (inside, shared):
    for n in sorted(os.listdir(d)):
        if n.endswith(".json"):
            s = json.load(open(os.path.join(d, n)))
            s["mesh"] = os.path.join(data, os.path.basename(s["mesh"]))
            json.dump(s, open(os.path.join(dst, n), "w"), indent=1)
EOF
    export LD_LIBRARY_PATH="$PWD/$B/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
    export PBVR_SHARED="$u/shared" PBVR_INSIDE="$u/scenes"
    find_driver
    local pbvr="$u/bin/pbvr" s="$u/scenes"
    local t0=$SECONDS
    # step NAME CMD...: runs CMD, its output in $out/NAME.txt; records passed or failed (why).
    step() {
        local name="$1"
        shift
        echo "== [$((SECONDS - t0)) s] $name" | tee -a "$out/log.txt"
        local ts=$SECONDS
        "$@" >"$out/$name.txt" 2>&1
        local rc=$?
        if [ $rc -eq 0 ]; then
            echo "- passed: $name ($((SECONDS - ts)) s)" >>"$out/steps.txt"
        else
            local why
            why=$(grep -v '^\s*$' "$out/$name.txt" | tail -n 1 | cut -c1-300)
            echo "- failed: $name (exit $rc after $((SECONDS - ts)) s: $why)" >>"$out/steps.txt"
        fi
        tail -n 2 "$out/$name.txt" | tee -a "$out/log.txt"
    }
    local size=1200x800 frames=20 warm=3 many=50 small=600x400 parts="" views=16
    if [ $quick = 1 ]; then
        # The inside and opaque views draw every candidate on the device (docs/gpu.md: no
        # stratified trees or occlusion culling there yet): 2 ensembles keep lavapipe's run short.
        size=300x200 frames=2 warm=1 many=2 small=300x200 parts="--particles 2000000" views=2
    fi
    # bench NAME ARGS...: a GPU bench whose JSON goes to bench_NAME.json, its counters checked.
    bench() {
        local name="$1"
        shift
        "$pbvr" bench "$@" --json >"$out/bench_$name.json" || return 1
        python3 - "$out/bench_$name.json" <<'EOF'
import json, sys
b = json.load(open(sys.argv[1]))
w, h = b["settings"]["image"]
mx = lambda k: b[k]["max"]
bad = []
if mx("submits") > 2: bad.append(f"submits {mx('submits')} > 2")
if mx("host_waits") > 1: bad.append(f"host_waits {mx('host_waits')} > 1")
if mx("upload_bytes") > 64 * 1024: bad.append(f"upload_bytes {mx('upload_bytes')} > 64 KiB")
if mx("readback_bytes") > w * h * 4 + 4096: bad.append(f"readback_bytes {mx('readback_bytes')} > W*H*4 + 4 KiB")
print(f"{sys.argv[1]}: frame {b['frame_ms']['median']:.2f} ms, readback {b['stages_ms']['readback']['median']:.2f} ms, "
      f"submits {mx('submits')}, waits {mx('host_waits')}, up {mx('upload_bytes')} B, back {mx('readback_bytes')} B")
if bad:
    sys.exit("counters over their bounds: " + "; ".join(bad))
EOF
    }
    compare_modes() {
        local mode
        for mode in paper physical; do
            "$pbvr" render "$s/rfa.json" --mode "$mode" --size "$small" --backend gpu -o "$out/rfa_${mode}_gpu.png" --json >"$out/render_${mode}_gpu.json" || return 1
            "$pbvr" render "$s/rfa.json" --mode "$mode" --size "$small" -o "$out/rfa_${mode}_cpu.png" --json >"$out/render_${mode}_cpu.json" || return 1
            "$pbvr" compare "$out/rfa_${mode}_cpu.png" "$out/rfa_${mode}_gpu.png" --json >"$out/compare_${mode}.json" || return 1
            python3 -c 'import json,sys; m = json.load(open(sys.argv[1])); print(sys.argv[1], m); sys.exit(0 if m["within_2"] >= 0.995 else "GPU vs CPU: within_2 %s < 0.995" % m["within_2"])' "$out/compare_${mode}.json" || return 1
        done
    }
    adapter() { "$pbvr" info --gpu --json >"$out/info.json" && cat "$out/info.json"; }
    cpu_bench() { "$pbvr" bench "$@" --json >"$out/bench_rfa_paper_cpu.json"; }
    step adapter adapter
    step test_golden "$u/bin/test_golden" --test-threads 1
    step test_agreement "$u/bin/test_agreement" --test-threads 1 --nocapture
    step test_every_view "$u/bin/test_every_view" --test-threads 1 --nocapture
    step compare_rfa compare_modes
    step bench_rfa_paper_gpu bench rfa_paper_gpu "$s/rfa.json" --backend gpu --mode paper $parts --size "$size" --frames "$many" --warmup "$warm"
    step bench_rfa_physical_1_gpu bench rfa_physical_1_gpu "$s/rfa.json" --backend gpu --mode physical --ensembles 1 --size "$size" --frames "$frames" --warmup "$warm"
    step bench_rfa_physical_16_gpu bench rfa_physical_16_gpu "$s/rfa.json" --backend gpu --mode physical --ensembles 16 --size "$size" --frames "$frames" --warmup "$warm"
    step bench_fighter_paper_gpu bench fighter_paper_gpu "$s/fighter.json" --backend gpu --mode paper --particles "$([ $quick = 1 ] && echo 4000000 || echo 60000000)" --subpixel-level 3 --size "$size" --frames "$frames" --warmup "$warm"
    step bench_fighter_physical_16_gpu bench fighter_physical_16_gpu "$s/fighter.json" --backend gpu --mode physical --ensembles 16 --size "$size" --frames "$frames" --warmup "$warm"
    step bench_rfa_inside_gpu bench rfa_inside_gpu "$s/rfa_inside.json" --backend gpu --ensembles "$views" --size "$small" --frames "$frames" --warmup "$warm"
    step bench_fighter_opaque_gpu bench fighter_opaque_gpu "$s/fighter_opaque.json" --backend gpu --ensembles "$views" --size "$small" --frames "$frames" --warmup "$warm"
    step bench_rfa_paper_cpu cpu_bench "$s/rfa.json" --backend cpu --mode paper $parts --size "$size" --frames "$([ $quick = 1 ] && echo 2 || echo 5)" --warmup 1 --no-roofline
    python3 - "$out" <<'EOF' >"$out/table.md"
import json, sys, os
out = sys.argv[1]
try:
    info = json.load(open(os.path.join(out, "info.json")))
    print(f"GPU: {info.get('adapter')} ({info.get('backend')}, tier {info.get('tier')}, timestamps {info.get('timestamps')})\n")
except Exception as e:
    print(f"GPU: unknown ({e})\n")
print("| bench | backend | image | ensembles | frame ms (median) | fps | M candidates/s | count+scan ms | splat ms | resolve ms | readback ms | submits | waits | up KiB | back KiB | host ms |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
def med(v, *k):
    for x in k:
        v = v.get(x) if isinstance(v, dict) else None
    return v.get("median") if isinstance(v, dict) else None
def fmt(x, d=2):
    return "n.a." if x is None else f"{x:.{d}f}"
for n in sorted(os.listdir(out)):
    if not (n.startswith("bench_") and n.endswith(".json")):
        continue
    try:
        b = json.load(open(os.path.join(out, n)))
    except Exception:
        continue
    st = b["settings"]
    fm = med(b, "frame_ms")
    print(f"| {n[6:-5]} | {st['backend']} | {st['image'][0]}x{st['image'][1]} | {st['ensembles']} | {fmt(fm)} | {fmt(1000 / fm if fm else None, 1)} | "
          f"{b['candidates_per_s'] / 1e6:.1f} | {fmt(med(b, 'stages_ms', 'count_prefix'))} | {fmt(med(b, 'stages_ms', 'generate_splat'))} | "
          f"{fmt(med(b, 'stages_ms', 'resolve'))} | {fmt(med(b, 'stages_ms', 'readback'))} | {fmt(med(b, 'submits'), 0)} | {fmt(med(b, 'host_waits'), 0)} | "
          f"{fmt((med(b, 'upload_bytes') or 0) / 1024, 1)} | {fmt((med(b, 'readback_bytes') or 0) / 1024, 1)} | {fmt(med(b, 'host_ms'))} |")
EOF
    local passed failed
    passed=$(grep -c '^- passed' "$out/steps.txt")
    failed=$(grep -c '^- failed' "$out/steps.txt")
    {
        echo "# gpu_check.sh run$([ $quick = 1 ] && echo ' --quick'): $((SECONDS - t0)) s"
        echo
        cat "$out/steps.txt"
        echo
        cat "$out/table.md"
        echo
        echo "$passed passed, $failed failed"
    } >"$out/summary.md"
    cat "$out/summary.md"
    [ "$failed" -eq 0 ]
}

case "${1:-}" in
    bundle) bundle ;;
    run) run "${2:-}" ;;
    *)
        echo "usage: bash scripts/gpu_check.sh bundle|run [--quick] (docs/gpu.md)" >&2
        exit 2
        ;;
esac

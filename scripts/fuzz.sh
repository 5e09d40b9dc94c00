#!/usr/bin/env bash
# Coverage-guided fuzzing of the readers, the scene parser, the colour-map presets and
# from_arrays (docs/reliability.md): every target in fuzz/fuzz_targets/ runs for SECONDS
# (default 30) under libFuzzer with AddressSanitizer, -rss_limit_mb=2048 (also the largest
# single allocation) and a per-input timeout, one target at a time, one process each.
#
#   bash scripts/fuzz.sh [SECONDS]
#
# Prints one line per target, `TARGET: N execs, E edges, F findings`, and exits 1 when any
# target has a finding (a crash, a timeout, an out-of-memory or a failed run), 0 otherwise.
# A finding's input is in fuzz/artifacts/TARGET/; shrink it (`cargo +nightly fuzz tmin`),
# fix the cause and keep it under fuzz/regressions/TARGET/, which the ordinary test
# `crates/pbvr-core/tests/fuzz_regressions.rs` reads.
#
# Corpora live in fuzz/corpus/TARGET/ (git-ignored, kept between runs), seeded from
# ../shared/datasets (fixtures, classic/vtk-data files up to 64 KiB), crates/pbvr-core/tests/data,
# ../shared/scenes, fuzz/seeds/TARGET/ and fuzz/regressions/TARGET/. Dictionaries:
# fuzz/dict/TARGET.dict. Environment: FUZZ_TIMEOUT (seconds per input, default 10),
# FUZZ_LOG_DIR (libFuzzer's output per target, default fuzz/target/logs), FUZZ_TARGETS
# (a space-separated subset), FUZZ_ARGS (more libFuzzer flags).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_EACH="${1:-30}"
if ! [[ "$SECONDS_EACH" =~ ^[0-9]+$ ]] || [ "$SECONDS_EACH" -lt 1 ]; then
    echo "scripts/fuzz.sh: SECONDS must be a positive integer, got '$SECONDS_EACH'" >&2
    exit 2
fi
CARGO_FUZZ_VERSION=0.13.2
TIMEOUT="${FUZZ_TIMEOUT:-10}"
LOGS="${FUZZ_LOG_DIR:-fuzz/target/logs}"

if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
fi
if ! cargo +nightly --version >/dev/null 2>&1 && command -v rustup >/dev/null 2>&1; then
    echo "== installing the nightly toolchain (cargo-fuzz's sanitizer builds need it)"
    rustup toolchain install nightly --profile minimal || true
fi
if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "scripts/fuzz.sh: no nightly toolchain (cargo +nightly): install it with 'rustup toolchain install nightly'" >&2
    exit 2
fi
if [ "$(cargo fuzz --version 2>/dev/null | awk '{print $2}')" != "$CARGO_FUZZ_VERSION" ]; then
    echo "== installing cargo-fuzz $CARGO_FUZZ_VERSION"
    cargo install --locked cargo-fuzz --version "$CARGO_FUZZ_VERSION"
fi
# The fuzz crate is a workspace of its own, with its own target folder (fuzz/target): the
# main workspace's CARGO_TARGET_DIR would mix sanitizer builds into the stable ones.
unset CARGO_TARGET_DIR
# The readers' parallel decoders would otherwise start a thread per core in every run.
export RAYON_NUM_THREADS=1

if [ -n "${FUZZ_TARGETS:-}" ]; then
    read -r -a targets <<<"$FUZZ_TARGETS"
    for t in "${targets[@]}"; do
        if [ ! -f "fuzz/fuzz_targets/$t.rs" ]; then
            echo "scripts/fuzz.sh: FUZZ_TARGETS names '$t', which is not in fuzz/fuzz_targets/" >&2
            exit 2
        fi
    done
else
    targets=()
    for f in fuzz/fuzz_targets/*.rs; do targets+=("$(basename "$f" .rs)"); done
fi

echo "== cargo +nightly fuzz build (AddressSanitizer, release with debug assertions)"
t0=$(date +%s)
cargo +nightly fuzz build
echo "== built in $(( $(date +%s) - t0 )) s"

# Seeds: the files each target's reader takes, by extension, from the shared datasets and
# the files the tests read (copied into the corpus once; the corpus keeps what it learns).
seed() {
    local target="$1" dir="fuzz/corpus/$1" f
    mkdir -p "$dir"
    local -a from=()
    case "$target" in
        vtu) from=(../shared/datasets/fixtures/*.vtu ../shared/datasets/fixtures/*.pvtu
                   ../shared/datasets/fixtures/*.pvd ../shared/datasets/classic/vtk-data/*.vtu
                   crates/pbvr-core/tests/data/pyvista/*.vtu) ;;
        legacy) from=(../shared/datasets/fixtures/*.vtk ../shared/datasets/classic/vtk-data/*.vtk
                      crates/pbvr-core/tests/data/pyvista/*.vtk) ;;
        gmsh) from=(../shared/datasets/fixtures/*.msh) ;;
        scene) from=(../shared/scenes/*.json) ;;
    esac
    from+=(fuzz/seeds/"$target"/* fuzz/regressions/"$target"/*)
    for f in "${from[@]}"; do
        # (Unmatched globs stay as they are; files over 64 KiB would slow every run.)
        if [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 65536 ]; then
            cp -n "$f" "$dir/seed-$(basename "$f")" 2>/dev/null || true
        fi
    done
}

mkdir -p "$LOGS"
failed=0
for t in "${targets[@]}"; do
    seed "$t"
    mkdir -p "fuzz/artifacts/$t"
    before=$(find "fuzz/artifacts/$t" -type f | wc -l)
    dict=()
    if [ -f "fuzz/dict/$t.dict" ]; then dict=("-dict=fuzz/dict/$t.dict"); fi
    log="$LOGS/$t.log"
    set +e
    # shellcheck disable=SC2086
    cargo +nightly fuzz run "$t" "fuzz/corpus/$t" -- \
        -max_total_time="$SECONDS_EACH" -rss_limit_mb=2048 -timeout="$TIMEOUT" \
        -print_final_stats=1 "${dict[@]}" ${FUZZ_ARGS:-} >"$log" 2>&1
    rc=$?
    set -e
    after=$(find "fuzz/artifacts/$t" -type f | wc -l)
    findings=$((after - before))
    if [ "$rc" -ne 0 ] && [ "$findings" -eq 0 ]; then
        findings=1 # a run that failed without leaving an input (build error, sanitizer abort)
        echo "scripts/fuzz.sh: $t exited $rc without an artifact; see $log" >&2
    fi
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)
    edges=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)
    echo "$t: ${execs:-0} execs, ${edges:-0} edges, $findings findings"
    if [ "$findings" -gt 0 ]; then
        failed=1
        grep -m3 -E 'panicked at|ERROR: libFuzzer|SUMMARY|Test unit written' "$log" | sed "s/^/  $t: /" || true
    fi
    if [ "${execs:-0}" -eq 0 ]; then
        echo "scripts/fuzz.sh: $t ran no input; see $log" >&2
        failed=1
    fi
done
exit "$failed"

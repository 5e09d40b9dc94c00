#!/usr/bin/env bash
# The project's test command (README "Tests"): installs what the tests need
# when it is missing, then runs formatting, lints and the whole test suite.
# Tests read the shared datasets in ../shared (beside the checkout).
set -euo pipefail
cd "$(dirname "$0")/.."

# rustup installs into ~/.cargo/bin, which a non-login shell may not have on PATH.
if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
fi
if ! command -v cargo >/dev/null 2>&1; then
    echo "scripts/test.sh: cargo not found: install Rust with rustup (https://rustup.rs)" >&2
    exit 1
fi
# rustfmt and clippy come with rustup's default profile; add them if this toolchain lacks them.
for c in rustfmt clippy; do
    if ! cargo "${c/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$c"
    fi
done
# The GPU backend's tests run on lavapipe (Mesa's CPU Vulkan driver) when no GPU is present;
# a missing adapter fails them (never a silent pass), so install the driver when it is missing.
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || ! ldconfig -p 2>/dev/null | grep libvulkan.so.1 >/dev/null; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "== installing mesa-vulkan-drivers libvulkan1 (lavapipe) for the GPU tests"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1
    else
        echo "scripts/test.sh: no Vulkan driver: install mesa-vulkan-drivers libvulkan1 (as root) for the GPU tests" >&2
        exit 1
    fi
fi
# The viewer's tests open a real window: an X server (xvfb-run) when there is no display.
if [ -z "${DISPLAY:-}" ] && ! command -v xvfb-run >/dev/null 2>&1; then
    echo "== installing xvfb (the viewer's window tests)"
    sudo=""
    if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb xauth libxkbcommon-x11-0
fi
# Vulkan only: a missing driver fails instead of falling back to GL.
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
if [ ! -d ../shared/datasets ]; then
    echo "scripts/test.sh: ../shared/datasets not found: the tests compare against its files and facts.json" >&2
    exit 1
fi

# The MPI tests (pbvr render --mpi under mpirun) need Open MPI, and rsmpi's bindgen needs libclang.
if ! command -v mpirun >/dev/null 2>&1 || ! command -v mpicc >/dev/null 2>&1 \
    || ! ls /usr/lib/llvm-*/lib/libclang*.so* /usr/lib/*/libclang*.so* >/dev/null 2>&1; then
    echo "== installing Open MPI and libclang (apt-get)"
    sudo=""
    if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libopenmpi-dev openmpi-bin libclang-dev clang
fi
# pbvr movie's MP4s are made by ffmpeg, and its tests read every movie back with ffprobe.
if ! command -v ffmpeg >/dev/null 2>&1 || ! command -v ffprobe >/dev/null 2>&1; then
    echo "== installing ffmpeg (pbvr movie's MP4 and the movie tests' ffprobe)"
    sudo=""
    if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ffmpeg
fi
# mpirun refuses root and more ranks than cores unless told.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1

# One-shot builds gain nothing from incremental compilation, which doubles the target's size.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets --features pbvr-cli/mpi --locked -- -D warnings
echo "== cargo check (the CLI as the README builds it: default features, no MPI)"
cargo check -p pbvr-cli --all-targets --locked
echo "== cargo test"
cargo test --workspace --features pbvr-cli/mpi --locked
echo "== disk after cargo test: target $(du -sh "${CARGO_TARGET_DIR:-target}" 2>/dev/null | cut -f1), free $(df -h . | awk 'NR==2 {print $4}')"

# The web page (crates/pbvr-web, docs/web.md): built by the README's command, linted for its
# target, then driven in headless Chromium (Debian's, by puppeteer-core from npm).
TARGET="${CARGO_TARGET_DIR:-target}"
echo "== web page: scripts/web.sh"
bash scripts/web.sh
echo "== cargo clippy (wasm32: the page's crates)"
cargo clippy --locked --target wasm32-unknown-unknown -p pbvr-web -p pbvr-viewer -p pbvr-gpu -p pbvr-core -- -D warnings
if ! command -v chromium >/dev/null 2>&1 || ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    echo "== installing chromium and Node.js (the browser tests)"
    sudo=""
    if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq
    pkgs="chromium"
    command -v node >/dev/null 2>&1 || pkgs="$pkgs nodejs"
    command -v npm >/dev/null 2>&1 || pkgs="$pkgs npm"
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs
fi
WEBTEST="$TARGET/web-tests"
mkdir -p "$WEBTEST"
cp crates/pbvr-web/tests/package.json crates/pbvr-web/tests/browser.mjs "$WEBTEST/"
if [ ! -d "$WEBTEST/node_modules/puppeteer-core" ]; then
    (cd "$WEBTEST" && npm install --no-audit --no-fund --silent)
fi
echo "== browser tests (headless Chromium: WebGPU on SwiftShader, the CPU fallback)"
node "$WEBTEST/browser.mjs" "$TARGET/web" ../shared/datasets "$TARGET/debug/pbvr" "$WEBTEST/out"
echo "== disk: target $(du -sh "$TARGET" 2>/dev/null | cut -f1), free $(df -h . | awk 'NR==2 {print $4}')"

# Python bindings (crates/pbvr-py): a git-ignored virtual environment with what the tests
# need (installed only when missing), the extension built once (dev profile, as the
# workspace builds; into the same target folder; with the web module scripts/web.sh built
# above, for the notebook widget) and installed in place, then pytest — the notebook's
# end-to-end test drives JupyterLab with the browser tests' Chromium and puppeteer-core.
# pytest's own exit codes fail the script, 5 (no tests collected) included.
echo "== python bindings"
VENV="${PBVR_VENV:-$TARGET/venv}"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c "import maturin, numpy, pytest, pyvista, meshio, PIL, anywidget, jupyterlab" >/dev/null 2>&1; then
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet maturin numpy pytest pyvista meshio pillow anywidget jupyterlab
fi
VIRTUAL_ENV="$(cd "$VENV" && pwd)" PATH="$(cd "$VENV" && pwd)/bin:$PATH" \
    "$VENV/bin/maturin" develop --locked --quiet -m crates/pbvr-py/Cargo.toml
# The CLI the equal-pixel tests compare with: cargo test built it into the target's debug folder.
if [ ! -x "$TARGET/debug/pbvr" ]; then
    cargo build -p pbvr-cli --locked
fi
set +e
PBVR_NODE_CACHE="$WEBTEST" PBVR_CLI="$TARGET/debug/pbvr" "$VENV/bin/python" -m pytest crates/pbvr-py/tests -q
rc=$?
set -e
if [ "$rc" -ne 0 ]; then
    echo "scripts/test.sh: pytest failed (exit $rc; 5 means no tests were collected)" >&2
    exit "$rc"
fi

# Coverage-guided fuzzing (docs/reliability.md): every target 30 s, so that a reader that
# crashes at once on a mutated fixture fails CI (installs cargo-fuzz and nightly when missing).
echo "== fuzzing: scripts/fuzz.sh 30"
bash scripts/fuzz.sh 30

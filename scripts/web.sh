#!/usr/bin/env bash
# Builds the web page (docs/web.md) into target/web/: index.html, the wasm module and its
# JavaScript glue, nothing fetched from elsewhere. Serve that folder with any static server
# (python3 -m http.server -d target/web). Installs the wasm target and the wasm-bindgen CLI
# of the lockfile's version when they are missing. Prints the module's gzip-compressed size.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
fi
if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
    echo "== installing the wasm32-unknown-unknown target"
    rustup target add wasm32-unknown-unknown
fi
# liblzma's C sources build for wasm32 with clang.
if ! command -v clang >/dev/null 2>&1; then
    echo "scripts/web.sh: clang not found (liblzma's C sources build for wasm32 with it): apt-get install clang" >&2
    exit 1
fi
# wasm-bindgen's CLI must be exactly the version of the crate in Cargo.lock.
WB_VERSION="$(awk '/^name = "wasm-bindgen"$/ {getline; gsub(/version = |"/, ""); print; exit}' Cargo.lock)"
if ! command -v wasm-bindgen >/dev/null 2>&1 || [ "$(wasm-bindgen --version | awk '{print $2}')" != "$WB_VERSION" ]; then
    echo "== installing wasm-bindgen-cli $WB_VERSION"
    # Without TLS (only its test runner downloads): no rustls/aws-lc C build. Its own lockfile
    # first; that lockfile pins webpki-roots 1.0.11, since yanked, so fall back to a fresh
    # resolution of the same CLI version.
    cargo install --locked --no-default-features wasm-bindgen-cli --version "$WB_VERSION" \
        || cargo install --no-default-features wasm-bindgen-cli --version "$WB_VERSION"
fi

TARGET="${CARGO_TARGET_DIR:-target}"
OUT="$TARGET/web"
# The workspace's one profile (dev, optimised; docs/web.md); wasm-bindgen drops the debug info.
echo "== cargo build --target wasm32-unknown-unknown -p pbvr-web"
cargo build --locked --target wasm32-unknown-unknown -p pbvr-web
rm -rf "$OUT"
mkdir -p "$OUT"
wasm-bindgen --target web --no-typescript --out-dir "$OUT" \
    "$TARGET/wasm32-unknown-unknown/debug/pbvr_web.wasm"
cp crates/pbvr-web/web/index.html "$OUT/index.html"
wasm_gz=$(gzip -9 -c "$OUT/pbvr_web_bg.wasm" | wc -c)
js_gz=$(gzip -9 -c "$OUT/pbvr_web.js" | wc -c)
total=$((wasm_gz + js_gz))
printf '== target/web: module %s bytes, glue %s bytes; gzip-compressed %.2f MiB (wasm %s + js %s bytes)\n' \
    "$(wc -c < "$OUT/pbvr_web_bg.wasm")" "$(wc -c < "$OUT/pbvr_web.js")" \
    "$(awk -v t="$total" 'BEGIN {print t / 1048576}')" "$wasm_gz" "$js_gz"
if [ "$total" -gt $((5 * 1048576)) ]; then
    echo "scripts/web.sh: the module and glue are over 5 MiB gzip-compressed" >&2
    exit 1
fi
echo "== serve it: python3 -m http.server -d $OUT 8000   (then open http://127.0.0.1:8000/)"

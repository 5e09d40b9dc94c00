//! Builds the notebook widget's web module into the extension (`pbvr._pbvr._web_module()`,
//! docs/python.md): `scripts/web.sh`'s `pbvr_web.js` and `pbvr_web_bg.wasm`, from
//! `PBVR_WEB_DIR` if set, else the workspace's `target/web` (where `scripts/web.sh` puts
//! them; `scripts/test.sh` runs it before installing the package). With the `widget` feature
//! (on in `pyproject.toml`, so `pip install ./crates/pbvr-py` has it) and no module there,
//! runs `scripts/web.sh` itself into this build's own folder. Without a module the
//! extension builds, and `pbvr.show` says how to get one.

use std::path::{Path, PathBuf};
use std::process::Command;

fn found(dir: &Path) -> Option<(PathBuf, PathBuf)> {
    let (js, wasm) = (dir.join("pbvr_web.js"), dir.join("pbvr_web_bg.wasm"));
    (js.is_file() && wasm.is_file()).then_some((js, wasm))
}

/// Runs `scripts/web.sh` with its output in `target` (a target folder of its own: the outer
/// build holds the workspace's), without the variables cargo set for this build script.
fn build_web(workspace: &Path, target: &Path) -> bool {
    let mut cmd = Command::new("bash");
    cmd.arg(workspace.join("scripts/web.sh")).current_dir(workspace);
    for (k, _) in std::env::vars() {
        if (k.starts_with("CARGO_") && k != "CARGO_HOME") || k == "RUSTFLAGS" || k == "TARGET" || k == "HOST" {
            cmd.env_remove(&k);
        }
    }
    cmd.env("CARGO_TARGET_DIR", target);
    matches!(cmd.status(), Ok(s) if s.success())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=PBVR_WEB_DIR");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let workspace = manifest.join("../..");
    let dir = match std::env::var_os("PBVR_WEB_DIR") {
        Some(d) => PathBuf::from(d),
        None => std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| workspace.join("target"))
            .join("web"),
    };
    let mut module = found(&dir);
    if module.is_none() && std::env::var_os("CARGO_FEATURE_WIDGET").is_some() {
        let own = out.join("web-target");
        println!("cargo:warning=building the notebook widget's web module (scripts/web.sh) into {}", own.display());
        if build_web(&workspace, &own) {
            module = found(&own.join("web"));
        }
    }
    let code = match &module {
        Some((js, wasm)) => {
            for f in [js, wasm] {
                println!("cargo:rerun-if-changed={}", f.display());
            }
            let bytes = std::fs::read(wasm).expect("the module was just found");
            // FNV-1a of the wasm: names this build, so a page that holds it is not sent it again.
            let digest =
                bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
            format!(
                "/// The widget's web module: glue, wasm, digest.\npub const MODULE: Option<(&str, &[u8], &str)> = Some((include_str!({:?}), include_bytes!({:?}), \"{digest:016x}-{}\"));\n",
                js.display().to_string(),
                wasm.display().to_string(),
                bytes.len()
            )
        }
        None => {
            if std::env::var_os("CARGO_FEATURE_WIDGET").is_some() {
                println!("cargo:warning=no web module (scripts/web.sh failed): pbvr.show will say how to get one");
            }
            "/// No web module was built in.\npub const MODULE: Option<(&str, &[u8], &str)> = None;\n".to_string()
        }
    };
    std::fs::write(out.join("web_module.rs"), code).expect("OUT_DIR is writable");
}

//! Helpers of the CLI tests that run `pbvr` as a user does: the shared data, the binary, a
//! fresh temporary folder.
#![allow(dead_code)] // each test file uses its own subset

use std::path::PathBuf;
use std::process::Command;

/// The shared datasets beside the checkout.
pub const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

/// Runs the `pbvr` this package builds.
pub fn pbvr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pbvr")).args(args).output().expect("run pbvr")
}

/// Runs `pbvr` and returns its stdout, failing with its stderr when it fails.
pub fn ok(args: &[&str]) -> String {
    let o = pbvr(args);
    assert!(o.status.success(), "pbvr {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// A new empty folder for test `name` of this process.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbvr-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

//! `pbvr info --json` prints one JSON object with the documented keys; a bad
//! file exits ≠ 0 with a one-line error; `pbvr gen` writes a loadable VTU.

use std::process::Command;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

fn pbvr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pbvr")).args(args).output().expect("run pbvr")
}

#[test]
fn info_json_has_every_key() {
    let f = format!("{DATA}/fixtures/mixed_cells.vtu");
    assert!(std::path::Path::new(&f).is_file(), "test data missing: {f}");
    let o = pbvr(&["info", "--json", &f]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8(o.stdout).unwrap();
    assert_eq!(s.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(s.trim()).unwrap();
    for k in [
        "points",
        "cells_in",
        "tetrahedra",
        "fields",
        "bounds",
        "volume",
        "inverted_fixed",
        "degenerate_dropped",
        "skipped_cells",
        "memory_bytes",
        "load_seconds",
    ] {
        assert!(v.get(k).is_some(), "key {k} missing");
    }
    assert_eq!(v["points"], 12);
    assert_eq!(v["tetrahedra"], 12);
    assert_eq!(v["cells_in"]["hexahedron"], 1);
    assert_eq!(v["cells_in"]["pyramid"], 1);
    assert_eq!(v["bounds"].as_array().unwrap().len(), 6);
    let f0 = &v["fields"][0];
    assert_eq!(f0["name"], "f");
    assert_eq!(f0["location"], "point");
    let pvd = pbvr(&["info", "--json", &format!("{DATA}/fixtures/cube_series.pvd")]);
    let v: serde_json::Value = serde_json::from_slice(&pvd.stdout).unwrap();
    assert_eq!(v["series"].as_array().unwrap().len(), 3);
    assert_eq!(v["series"][1]["time"], 0.5);
}

#[test]
fn repeat_reports_every_load_time() {
    let f = format!("{DATA}/fixtures/cube_tet_legacy51_binary.vtk");
    let o = pbvr(&["info", "--json", "--repeat", "3", &f]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = v["load_seconds_repeat"].as_array().unwrap();
    assert_eq!(t.len(), 3);
    assert!(t.iter().all(|x| x.as_f64().unwrap() > 0.0), "{t:?}");
    assert_eq!(t[0], v["load_seconds"]);
    assert!(pbvr(&["info", "--json", &f]).stdout.windows(6).all(|w| w != b"repeat"), "no repeat key without --repeat");
    let o = pbvr(&["info", "--repeat", "0", &f]);
    assert!(!o.status.success());
}

#[test]
fn bad_file_exits_nonzero_with_one_line() {
    let o = pbvr(&["info", "--json", &format!("{DATA}/fixtures/broken_cell_index_out_of_range.vtu")]);
    assert!(!o.status.success());
    assert!(o.stdout.is_empty());
    let e = String::from_utf8(o.stderr).unwrap();
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(e.contains("out of range"), "{e}");
}

#[test]
fn gen_writes_a_loadable_vtu() {
    let p = std::env::temp_dir().join(format!("pbvr-gen-{}.vtu", std::process::id()));
    let o = pbvr(&["gen", "--cells", "3000", "--field", "linear", "-o", p.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pbvr(&["info", "--json", p.to_str().unwrap()]);
    std::fs::remove_file(&p).ok();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["tetrahedra"].as_u64().unwrap() > 2500);
    assert!((v["volume"].as_f64().unwrap() - 8.0).abs() < 1e-4);
}

//! Every broken fixture gets what facts.json's `expect` says: refused with a
//! message naming its fault, loaded with the fix counted, or loaded with its
//! non-finite values counted. Plus a header that claims 10^12 points.

use pbvr_core::io::load;
use serde_json::Value;
use std::path::PathBuf;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

fn data() -> PathBuf {
    let p = PathBuf::from(DATA);
    assert!(p.join("facts.json").is_file(), "test data missing: {}", p.display());
    p
}

/// A word the refusal message must contain, per fixture (the fault, in our words).
fn keyword(file: &str) -> &'static str {
    let table: &[(&str, &str)] = &[
        ("bad_magic", "bad magic"),
        ("bad_zlib", "zlib"),
        ("cell_index_negative", "out of range"),
        ("cell_index_out_of_range", "out of range"),
        ("garbage_base64", "base64"),
        ("header_count_too_large", "header count larger"),
        ("missing_field", "missing field"),
        ("nan_coordinates", "NaN"),
        ("node_tag_undefined", "node tag 9"),
        ("truncated_appended_raw", "truncated"),
        ("truncated_ascii", "truncated"),
        ("truncated_legacy42_binary", "truncated"),
        ("truncated_msh41_ascii", "truncated"),
        ("wrong_array_length", "wrong array length"),
    ];
    table.iter().find(|(k, _)| file.contains(k)).map(|(_, w)| *w).unwrap_or("<no keyword for this fixture>")
}

#[test]
fn broken_fixtures_get_their_expect() {
    let s = std::fs::read_to_string(data().join("facts.json")).unwrap();
    let facts: Value = serde_json::from_str(&s).unwrap();
    let mut n = 0;
    let mut bad = Vec::new();
    for (path, f) in facts["files"].as_object().unwrap() {
        if f["broken"].as_bool() != Some(true) {
            continue;
        }
        n += 1;
        let r = load(&data().join(path));
        match (f["expect"].as_str().unwrap(), r) {
            ("refuse", Ok(_)) => bad.push(format!("{path}: loaded, should be refused ({})", f["fault"])),
            ("refuse", Err(e)) => {
                let msg = e.to_string();
                let k = keyword(path);
                if !msg.to_lowercase().contains(&k.to_lowercase()) || msg.contains('\n') {
                    bad.push(format!("{path}: message '{msg}' lacks '{k}'"));
                }
            }
            ("fix", Ok(l)) => {
                let fault = f["fault"].as_str().unwrap();
                let as_read = f["as_read"]["tetrahedra_after_split"].as_u64().unwrap() as usize;
                let (fixed, dropped) = (l.report.inverted_fixed, l.report.degenerate_dropped);
                let ok = if fault.contains("inverted") {
                    fixed == 1 && dropped == 0 && l.mesh.tets.len() == as_read
                } else {
                    dropped == 1 && fixed == 0 && l.mesh.tets.len() == as_read - 1
                };
                if !ok || (l.mesh.total_volume - 1.0).abs() > 1e-12 {
                    bad.push(format!("{path}: fixed {fixed}, dropped {dropped}, tets {}", l.mesh.tets.len()));
                }
            }
            ("nonfinite", Ok(l)) => {
                let f = l.mesh.field("f").unwrap();
                if f.nonfinite != 1 || f.min != 0.0 || f.max != 6.0 {
                    bad.push(format!("{path}: nonfinite {} range [{}, {}]", f.nonfinite, f.min, f.max));
                }
            }
            (x, Err(e)) => bad.push(format!("{path}: expect {x}, refused: {e}")),
            (x, Ok(_)) => bad.push(format!("{path}: unknown expect {x}")),
        }
    }
    assert!(n >= 24, "only {n} broken fixtures");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn notch_stress_counts_its_nonfinite_values() {
    let l = load(&data().join("classic/vtk-data/notch_stress.vtk")).unwrap();
    assert_eq!(l.mesh.field("Nodal Stress-normed").unwrap().nonfinite, 9180);
}

/// Headers claiming 10^12 points or cells fail at once, without allocating for them.
#[test]
fn absurd_header_counts_fail_fast() {
    let fx = data().join("fixtures");
    let dir = std::env::temp_dir().join(format!("pbvr-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases: Vec<(&str, &str, &str)> = vec![
        ("cube_tet_ascii.vtu", "NumberOfPoints=\"8\"", "NumberOfPoints=\"1000000000000\""),
        ("cube_tet_appended_raw.vtu", "NumberOfCells=\"6\"", "NumberOfCells=\"1000000000000\""),
        ("cube_tet_binary.vtu", "NumberOfPoints=\"8\"", "NumberOfPoints=\"1000000000000\""),
        ("cube_tet_legacy42_binary.vtk", "POINTS 8", "POINTS 1000000000000"),
        ("cube_tet_legacy42_ascii.vtk", "CELLS 6 30", "CELLS 1000000000000 30"),
        ("cube_tet_legacy51_binary.vtk", "CELLS 7 24", "CELLS 7 1000000000000"),
        ("cube_tet_msh22_ascii.msh", "$Nodes\n8", "$Nodes\n1000000000000"),
        ("cube_tet_msh41_ascii.msh", "$Nodes\n1 8 1 8", "$Nodes\n1 1000000000000 1 8"),
    ];
    for (src, from, to) in cases {
        let b = std::fs::read(fx.join(src)).unwrap();
        let s = replace_first(&b, from.as_bytes(), to.as_bytes());
        assert_ne!(s, b, "{src}: pattern {from} not found");
        let p = dir.join(src);
        std::fs::write(&p, &s).unwrap();
        let t = std::time::Instant::now();
        let r = load(&p);
        assert!(r.is_err(), "{src}: a 10^12 count loaded");
        assert!(t.elapsed().as_secs_f64() < 1.0, "{src}: took {:?}", t.elapsed());
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn replace_first(b: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    match b.windows(from.len()).position(|w| w == from) {
        Some(i) => [&b[..i], to, &b[i + from.len()..]].concat(),
        None => b.to_vec(),
    }
}

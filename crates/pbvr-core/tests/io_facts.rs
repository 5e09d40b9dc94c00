//! Every readable file under ../shared/datasets against facts.json (computed
//! independently with VTK/meshio), plus closed forms on the cube fixtures.

use pbvr_core::io::{load, Loaded};
use pbvr_core::Location;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// File endings whose readers exist (all of them once legacy and Gmsh land).
const READERS: &[&str] = &[".vtu", ".vtk", ".msh"];

fn readable(p: &str) -> bool {
    READERS.iter().any(|e| p.ends_with(e))
}

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

fn data() -> PathBuf {
    let p = PathBuf::from(DATA);
    assert!(
        p.join("facts.json").is_file(),
        "test data missing: {} (../shared must exist next to the repo)",
        p.display()
    );
    p
}

fn facts() -> Value {
    let s = std::fs::read_to_string(data().join("facts.json")).expect("read facts.json");
    serde_json::from_str(&s).expect("parse facts.json")
}

/// meshio cell names (facts.json) → VTK names (our report).
fn vtk_name(meshio: &str) -> &str {
    match meshio {
        "tetra10" => "quadratic_tetra",
        "hexahedron20" => "quadratic_hexahedron",
        "hexahedron27" => "triquadratic_hexahedron",
        "wedge15" => "quadratic_wedge",
        "wedge18" => "biquadratic_quadratic_wedge",
        "pyramid13" => "quadratic_pyramid",
        "pyramid14" => "triquadratic_pyramid",
        "line3" => "quadratic_edge",
        "triangle6" => "quadratic_triangle",
        "quad8" => "quadratic_quad",
        "quad9" => "biquadratic_quad",
        n => n,
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-30) + 1e-12
}

/// Checks one loaded file against its facts entry; returns the mismatches.
fn check(path: &str, l: &Loaded, f: &Value) -> Vec<String> {
    let mut bad = Vec::new();
    let m = &l.mesh;
    let r = &l.report;
    if m.points.len() as u64 != f["points"].as_u64().unwrap_or(0) {
        bad.push(format!("points {} vs {}", m.points.len(), f["points"]));
    }
    if m.tets.len() as u64 != f["tetrahedra_after_split"].as_u64().unwrap_or(0) {
        bad.push(format!("tets {} vs {}", m.tets.len(), f["tetrahedra_after_split"]));
    }
    let cells = f["cells"].as_object().cloned().unwrap_or_default();
    for (k, v) in &cells {
        let ours = r.cells_in.get(vtk_name(k)).copied().unwrap_or(0) as u64;
        if ours != v.as_u64().unwrap_or(0) {
            bad.push(format!("cells {k}: {ours} vs {v}"));
        }
    }
    let volume_cells: usize =
        r.cells_in.iter().filter(|(k, _)| cells.keys().any(|c| vtk_name(c) == k.as_str())).map(|(_, n)| n).sum();
    if volume_cells + r.skipped_cells != r.cells_in.values().sum::<usize>() {
        bad.push(format!("cell types not in facts: {:?}", r.cells_in));
    }
    let b = m.bounds.vtk_bounds();
    for k in 0..6 {
        let want = f["bounds"][k].as_f64().unwrap_or(f64::NAN);
        if !close(b[k], want, 1e-5) {
            bad.push(format!("bounds[{k}] {} vs {want}", b[k]));
        }
    }
    let vol = f["volume"].as_f64().unwrap_or(f64::NAN);
    // Facts integrate each cell's linear corner cell; quadratic tets are split 1→8 with
    // their mid-edge nodes, which differs where edges are curved: looser tolerance there.
    let quadratic_tets = r.cells_in.contains_key("quadratic_tetra");
    let tol = if quadratic_tets {
        2e-2
    } else if path.ends_with("can.vtu") {
        1e-3
    } else {
        1e-6
    };
    if path.ends_with("ball_tet10.vtu") || path.ends_with("ball_tet10_msh41_ascii.msh") {
        // Curved unit ball: the mid-edge nodes lie on the sphere, so the 1→8 split holds
        // more than the corner tets (facts) and less than the ball itself.
        let ball = 4.0 / 3.0 * std::f64::consts::PI;
        if !(m.total_volume > vol && m.total_volume < ball) {
            bad.push(format!("volume {} not in ({vol}, {ball})", m.total_volume));
        }
    } else if !close(m.total_volume, vol, tol) {
        bad.push(format!("volume {} vs {vol} (tol {tol})", m.total_volume));
    }
    for (name, ff) in f["fields"].as_object().cloned().unwrap_or_default() {
        let loc = ff["location"].as_str().unwrap_or("");
        if loc == "field" || name.starts_with("gmsh:") {
            continue; // dataset-level arrays and meshio's gmsh bookkeeping are not mesh fields
        }
        let Some(field) = m.fields.iter().find(|x| x.name == name) else {
            bad.push(format!("field {name} missing (have {:?})", m.fields.iter().map(|x| &x.name).collect::<Vec<_>>()));
            continue;
        };
        let want_loc = if loc == "point" { Location::Point } else { Location::Cell };
        if field.location != want_loc {
            bad.push(format!("field {name} location {:?} vs {loc}", field.location));
        }
        if field.components as u64 != ff["components"].as_u64().unwrap_or(0) {
            bad.push(format!("field {name} components {} vs {}", field.components, ff["components"]));
        }
        for (key, ours) in [("min", field.min), ("max", field.max)] {
            let want = ff[key].as_f64().unwrap_or(f64::NAN);
            if !close(ours, want, 1e-5) {
                bad.push(format!("field {name} {key} {ours} vs {want}"));
            }
        }
        let nf = ff["nonfinite_values"].as_u64().unwrap_or(0);
        if field.nonfinite as u64 != nf {
            bad.push(format!("field {name} nonfinite {} vs {nf}", field.nonfinite));
        }
        if let (Some(lo), Some(hi)) = (ff["magnitude_min"].as_f64(), ff["magnitude_max"].as_f64()) {
            let mag = m.field(&format!("{name}_magnitude")).expect("magnitude");
            if !close(mag.min, lo, 1e-5) || !close(mag.max, hi, 1e-5) {
                bad.push(format!("field {name} |v| [{}, {}] vs [{lo}, {hi}]", mag.min, mag.max));
            }
        }
    }
    bad
}

#[test]
fn every_readable_file_matches_facts() {
    let facts = facts();
    let mut failures = Vec::new();
    let mut checked = 0;
    for (path, f) in facts["files"].as_object().expect("files") {
        if f["broken"].as_bool() != Some(false) || path.ends_with(".bin") || path.ends_with(".pvd") {
            continue; // broken: io_broken.rs; PLOT3D .bin: not a supported format; .pvd: below
        }
        if !readable(path) {
            continue;
        }
        checked += 1;
        match load(&data().join(path)) {
            Ok(l) => {
                let bad = check(path, &l, f);
                if !bad.is_empty() {
                    failures.push(format!("{path}: {}", bad.join("; ")));
                }
            }
            Err(e) => failures.push(format!("{path}: load failed: {e}")),
        }
    }
    assert!(checked >= 20, "only {checked} files checked");
    assert!(
        failures.is_empty(),
        "{} of {checked} files differ from facts.json:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn pvd_series_lists_every_step_and_loads_the_first() {
    let facts = facts();
    let want = facts["files"]["fixtures/cube_series.pvd"]["series"].as_array().expect("series").clone();
    let l = load(&data().join("fixtures/cube_series.pvd")).expect("load pvd");
    let s = l.report.series.expect("series");
    assert_eq!(s.len(), want.len());
    for ((t, file), w) in s.iter().zip(&want) {
        assert_eq!(*t, w["timestep"].as_f64().unwrap());
        assert_eq!(file.file_name().unwrap().to_str().unwrap(), w["file"].as_str().unwrap());
    }
    let f = l.mesh.field("f").unwrap();
    assert_eq!((f.min, f.max), (0.0, 6.0));
}

/// f = x + 2y + 3z at every point of every cube fixture; the same mesh from every encoding.
#[test]
fn cube_fixtures_interpolate_the_linear_field_and_agree() {
    let dir = data().join("fixtures");
    type Geometry = (Vec<[f32; 3]>, Vec<[u32; 4]>);
    let mut reference: Option<Geometry> = None;
    let mut n = 0;
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("fixtures")
        .map(|e| e.expect("entry").path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_str().unwrap();
            n.starts_with("cube_tet") && readable(n)
        })
        .collect();
    names.sort();
    for p in &names {
        let l = load(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let m = &l.mesh;
        let f = m.field("f").unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(f.location, Location::Point);
        for (i, q) in m.points.iter().enumerate() {
            let want = q[0] as f64 + 2.0 * q[1] as f64 + 3.0 * q[2] as f64;
            assert!((f.values[i] as f64 - want).abs() < 1e-6, "{}: f at point {i}", p.display());
        }
        assert!((m.total_volume - 1.0).abs() < 1e-12, "{}", p.display());
        assert_eq!(m.tets.len(), 6, "{}", p.display());
        let key = (m.points.clone(), m.tets.to_vec());
        match &reference {
            None => reference = Some(key),
            Some(r) => assert_eq!(r, &key, "{} differs from the first cube", p.display()),
        }
        n += 1;
    }
    assert!(n >= 10, "only {n} cube fixtures found");
}

#[test]
fn rfa_loads_with_its_three_fields() {
    let l = load(&Path::new(DATA).join("rfa.vtu")).expect("rfa");
    assert_eq!(l.mesh.tets.len(), 54596);
    assert_eq!(l.mesh.fields.len(), 3);
}

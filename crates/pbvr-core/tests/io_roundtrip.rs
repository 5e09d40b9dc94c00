//! Write then read gives the identical mesh (VTU writer ↔ VTU reader), and a
//! quadratic mesh read from VTU and from Gmsh gives the same split.

use pbvr_core::generate::Block;
use pbvr_core::io::{load, write_vtu};
use std::path::PathBuf;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

#[test]
fn generated_block_round_trips_exactly() {
    let mesh = Block::with_cells(5000).unwrap().build(&["marschner_lobb", "linear"]).unwrap();
    let dir = std::env::temp_dir().join(format!("pbvr-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("block.vtu");
    write_vtu(&p, &mesh).unwrap();
    let l = load(&p).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(l.mesh.points, mesh.points);
    assert_eq!(l.mesh.tets, mesh.tets);
    assert_eq!(l.mesh.volumes(), mesh.volumes());
    assert_eq!(l.mesh.fields.len(), mesh.fields.len());
    for (a, b) in l.mesh.fields.iter().zip(&mesh.fields) {
        assert_eq!((&a.name, a.location, a.components), (&b.name, b.location, b.components));
        assert_eq!(a.values, b.values);
    }
    assert_eq!(l.report.inverted_fixed, 0);
    assert_eq!(l.report.degenerate_dropped, 0);
}

#[test]
fn ball_tet10_from_vtu_and_gmsh_agree() {
    let d = PathBuf::from(DATA).join("fixtures");
    assert!(d.is_dir(), "test data missing: {}", d.display());
    let a = load(&d.join("ball_tet10.vtu")).unwrap();
    let b = load(&d.join("ball_tet10_msh41_ascii.msh")).unwrap();
    assert_eq!(a.mesh.tets.len(), b.mesh.tets.len());
    assert!((a.mesh.total_volume - b.mesh.total_volume).abs() < 1e-9 * a.mesh.total_volume);
    assert_eq!(a.mesh.bounds, b.mesh.bounds);
}

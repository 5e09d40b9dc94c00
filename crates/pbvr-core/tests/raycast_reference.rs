//! The reference ray caster against VTK's picture of the shared scene
//! `rfa_small` (../shared/reference/rfa_small.png): PSNR ≥ 45 dB. Needs the
//! shared data folder and fails loudly without it.

use pbvr_core::compare::{compare, Rgb8};
use pbvr_core::{io, raycast, Scene};
use std::path::PathBuf;

fn shared() -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    assert!(
        p.join("scenes/rfa_small.json").is_file(),
        "shared data folder missing: {} (needed by this test)",
        p.display()
    );
    p
}

#[test]
fn rfa_small_matches_the_vtk_reference() {
    let dir = shared();
    let scene = Scene::load(&dir.join("scenes/rfa_small.json")).expect("scene");
    let mesh = io::load(&scene.mesh).expect("mesh").mesh;
    let (pic, stats) = raycast::render(&mesh, &scene).expect("render");
    assert_eq!(stats.step_cap_hits, 0, "{stats:?}");
    let ours = Rgb8 { width: pic.width, height: pic.height, data: pic.to_rgb8() };
    let reference = Rgb8::load(&dir.join("reference/rfa_small.png")).expect("reference png");
    let m = compare(&ours, &reference).expect("compare");
    eprintln!("rfa_small vs VTK: {}", m.to_json());
    assert!(m.psnr >= 45.0, "PSNR {:.2} dB < 45 dB: {}", m.psnr, m.to_json());
    assert!(m.ssim > 0.99, "{}", m.to_json());
}

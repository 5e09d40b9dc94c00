//! The foundation refactor changed no picture: every shared scene, in paper and physical mode,
//! with the atomic and the binned splat, one and four layers, with and without depth
//! enhancement, renders (at 120×80, through the reusable `Frame`) to the PNGs that the
//! pipeline before the refactor wrote (`tests/data/before/`, made with `pbvr render SCENE
//! --size 120x80 --mode M [--layers 4] [--depth-enhancement [--ensembles 2]]`). The only
//! allowed difference is where the integer stochastic rounding of a cell's count (kernels'
//! fixed-point fraction against a full 32-bit hash word) decides differently from the old
//! f64 comparison against a 24-bit uniform: at most 0.1 % of the pixels. Physical mode's deep
//! entries are drawn whole here (`with_strata(false)`, the draw of before and of the GPU); their
//! stratified draw, the default since, is the same density and is checked statistically against
//! it and against the ray caster in `tests/inside.rs`.

use pbvr_core::backend::{CpuBackend, SplatKind};
use pbvr_core::{Camera, Frame, Mesh, Mode, Scene};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

struct Case {
    file: &'static str,
    mode: Mode,
    layers: u32,
    depth: bool,
    ensembles: u32,
}

fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    for (tail, mode, layers, depth, ensembles) in [
        ("paper", Mode::Paper, 1, false, 1),
        ("physical", Mode::Physical, 1, false, 1),
        ("physical_layers4", Mode::Physical, 4, false, 1),
        ("paper_layers4", Mode::Paper, 4, false, 1),
        ("paper_depth", Mode::Paper, 1, true, 1),
        ("physical_depth_e2", Mode::Physical, 1, true, 2),
    ] {
        for scene in ["rfa_small", "rfa", "fighter"] {
            let file: &'static str = Box::leak(format!("{scene}_{tail}").into_boxed_str());
            v.push(Case { file, mode, layers, depth, ensembles });
        }
    }
    v
}

fn scene_of(case: &Case) -> Scene {
    let name = case.file.split('_').take_while(|w| *w != "paper" && *w != "physical").collect::<Vec<_>>().join("_");
    let mut s = Scene::load(&shared().join("scenes").join(format!("{name}.json"))).expect("shared scene");
    let c = s.camera;
    s.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 120, 80).unwrap();
    s.pbvr.mode = Some(case.mode);
    s.pbvr.layers = case.layers;
    s.pbvr.depth_enhancement = case.depth;
    s.pbvr.ensembles = case.ensembles;
    s
}

#[test]
fn pictures_are_those_of_the_code_before() {
    let mut meshes: HashMap<PathBuf, Mesh> = HashMap::new();
    let mut report = Vec::new();
    for case in cases() {
        let scene = scene_of(&case);
        let path = scene.mesh_path().unwrap().to_path_buf();
        let mesh = meshes.entry(path.clone()).or_insert_with(|| pbvr_core::load(&path).expect("mesh").mesh);
        let want = image::open(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/before").join(format!("{}.png", case.file)),
        )
        .expect("fixture png")
        .to_rgb8();
        let kinds: &[SplatKind] =
            if case.layers == 1 { &[SplatKind::Atomic, SplatKind::Binned] } else { &[SplatKind::Atomic] };
        for &kind in kinds {
            let (pic, _) = Frame::new(CpuBackend::new(kind).with_strata(false)).render(mesh, &scene).unwrap();
            let got = pic.to_rgb8();
            assert_eq!(got.len(), want.as_raw().len());
            let differ = got.chunks(3).zip(want.as_raw().chunks(3)).filter(|(a, b)| a != b).count();
            report.push(format!("{} {kind:?}: {differ} of 9600 pixels differ", case.file));
            assert!(differ * 1000 <= 9600, "{} ({kind:?}): {differ} pixels differ from before", case.file);
        }
    }
    println!("{}", report.join("\n"));
}

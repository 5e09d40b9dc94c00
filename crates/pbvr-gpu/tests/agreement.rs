//! GPU against CPU: the same scene and seed drawn by both backends agree to within
//! 2/255 per channel on at least 99.5 % of the pixels, in paper and physical mode, on the
//! shared scenes (reduced size) and on generated meshes with cameras of our own
//! (perspective and orthographic). Differences come only from f32 rounding (FMA, sqrt
//! and division on the device; docs/gpu.md). Also: the GPU prefix sum against the CPU's
//! on 10⁶ counts of several spreads, and the particle counts of both backends.
//! A missing adapter fails with what to install.

use glam::DVec3;
use pbvr_core::backend::CpuBackend;
use pbvr_core::generate::Block;
use pbvr_core::TransferFunction;
use pbvr_core::{Camera, Frame, Mesh, Mode, PbvrSettings, Picture, Projection, Scene};
use pbvr_gpu::{render_scene, GpuBackend, GpuOptions, ParamSpace, Tier};
use std::path::PathBuf;

fn backend(tier: Option<Tier>) -> Frame<GpuBackend> {
    match GpuBackend::new(GpuOptions { tier, ..Default::default() }) {
        Ok(b) => Frame::new(b),
        Err(e) => panic!("GPU tests need a working adapter (CI: lavapipe, WGPU_BACKEND=vulkan): {e}"),
    }
}

/// `../shared` beside the checkout, or `PBVR_SHARED` (scripts/gpu_check.sh on a lent machine).
fn shared() -> PathBuf {
    let dir = match std::env::var_os("PBVR_SHARED") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    };
    assert!(dir.join("scenes").is_dir(), "the shared scenes are expected at {}", dir.display());
    dir
}

/// `scene` resized to `w` × `h` (view angle kept).
fn resized(mut scene: Scene, w: u32, h: u32) -> Scene {
    let c = scene.camera;
    scene.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, w, h).unwrap();
    scene
}

/// Fraction of pixels whose 8-bit channels all lie within `tol` levels, and the largest difference.
fn agreement(a: &Picture, b: &Picture, tol: u8) -> (f64, u8) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (x, y) = (a.to_rgb8(), b.to_rgb8());
    let mut within = 0usize;
    let mut worst = 0u8;
    for (p, q) in x.chunks_exact(3).zip(y.chunks_exact(3)) {
        let d = p.iter().zip(q).map(|(s, t)| s.abs_diff(*t)).max().unwrap();
        worst = worst.max(d);
        within += (d <= tol) as usize;
    }
    (within as f64 / (a.width * a.height) as f64, worst)
}

/// Draws `scene` on both backends and checks the agreement and the particle counts.
fn compare(gpu: &mut Frame<GpuBackend>, mesh: &Mesh, scene: &Scene, what: &str) {
    // The CPU reference without occlusion culling (culled candidates are neither generated nor
    // counted there, while the GPU draws every candidate; the pictures are the same either way)
    // and with every entry drawn whole, as the GPU does (physical mode's stratified deep
    // entries are the same density, another draw: `CpuBackend::with_strata`).
    let (cpu, cs) =
        Frame::new(CpuBackend::default().with_occlusion(false).with_strata(false)).render(mesh, scene).unwrap();
    let (pic, gs, _) = render_scene(gpu, mesh, scene).unwrap_or_else(|e| panic!("{what}: {e}"));
    let (frac, worst) = agreement(&cpu, &pic, 2);
    eprintln!(
        "{what}: {:.4} % within 2/255 (worst {worst}); candidates cpu {} gpu {}, drawn cpu {} gpu {}",
        100.0 * frac,
        cs.candidates,
        gs.candidates,
        cs.drawn,
        gs.drawn
    );
    assert!(cs.drawn > 1000, "{what}: the scene draws particles ({})", cs.drawn);
    assert!(frac >= 0.995, "{what}: only {:.3} % of pixels within 2/255 (worst {worst})", 100.0 * frac);
    // The counts are integer rules: equal, up to a candidate flipped by an ulp near a threshold.
    let near = |a: u64, b: u64| a.abs_diff(b) as f64 <= 1e-4 * a as f64 + 2.0;
    assert!(near(cs.candidates, gs.candidates), "{what}: candidates {} vs {}", cs.candidates, gs.candidates);
    assert!(near(cs.accepted, gs.accepted), "{what}: accepted {} vs {}", cs.accepted, gs.accepted);
    assert!(near(cs.drawn, gs.drawn), "{what}: drawn {} vs {}", cs.drawn, gs.drawn);
}

fn shared_scene(name: &str, w: u32, h: u32) -> (Mesh, Scene) {
    let scene = Scene::load(&shared().join("scenes").join(name)).expect("scene");
    let mesh = pbvr_core::load(scene.mesh.as_deref().expect("the scene names its mesh")).expect("mesh").mesh;
    (mesh, resized(scene, w, h))
}

#[test]
fn rfa_both_modes() {
    let mut gpu = backend(None);
    let (mesh, scene) = shared_scene("rfa.json", 300, 200);
    let mut paper = scene.clone();
    paper.pbvr.mode = Some(Mode::Paper);
    paper.pbvr.particles = Some(2_000_000);
    compare(&mut gpu, &mesh, &paper, "rfa paper 300x200 l=5");
    let mut physical = scene.clone();
    physical.pbvr.mode = Some(Mode::Physical);
    physical.pbvr.subpixel_level = 2;
    physical.pbvr.ensembles = 2;
    compare(&mut gpu, &mesh, &physical, "rfa physical 300x200 l=2 R=2");
    let mut de = paper.clone();
    de.pbvr.depth_enhancement = true;
    de.pbvr.subpixel_level = 3;
    compare(&mut gpu, &mesh, &de, "rfa paper depth enhancement l=3");
}

#[test]
fn fighter_both_modes() {
    let mut gpu = backend(None);
    let (mesh, scene) = shared_scene("fighter.json", 240, 160);
    let mut paper = scene.clone();
    paper.pbvr.mode = Some(Mode::Paper);
    paper.pbvr.particles = Some(3_000_000);
    paper.pbvr.subpixel_level = 2;
    compare(&mut gpu, &mesh, &paper, "fighter paper 240x160 l=2");
    let mut physical = scene;
    physical.pbvr.mode = Some(Mode::Physical);
    physical.pbvr.subpixel_level = 1;
    compare(&mut gpu, &mesh, &physical, "fighter physical 240x160 l=1");
}

fn block_scene(projection: Projection, mode: Mode) -> (Mesh, Scene) {
    let mesh = Block::with_cells(20_000).unwrap().build(&["marschner_lobb"]).unwrap();
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.2, 0.9]), (0.5, [0.9, 0.9, 0.9]), (1.0, [0.9, 0.1, 0.1])],
        vec![(0.0, 0.0), (0.4, 0.1), (1.0, 0.6)],
        0.2,
    )
    .unwrap();
    let cam =
        Camera::new(DVec3::new(2.2, -3.1, 1.6), DVec3::new(0.1, 0.0, 0.0), DVec3::Z, projection, 160, 120).unwrap();
    let pbvr = PbvrSettings {
        mode: Some(mode),
        particles: Some(1_500_000),
        subpixel_level: 3,
        seed: 11,
        ..PbvrSettings::default()
    };
    let scene = Scene {
        mesh: None,
        field: "marschner_lobb".into(),
        camera: cam,
        background: [0.05, 0.05, 0.1],
        transfer_function: tf,
        pbvr,
        derived_fields: Vec::new(),
        color_field: None,
        opacity_field: None,
        shading: Default::default(),
    };
    (mesh, scene)
}

#[test]
fn generated_block_perspective_and_orthographic() {
    let mut gpu = backend(None);
    for (proj, name) in [
        (Projection::Perspective { view_angle: 40.0 }, "perspective"),
        (Projection::Orthographic { parallel_scale: 1.3 }, "orthographic"),
    ] {
        for mode in [Mode::Paper, Mode::Physical] {
            let (mesh, scene) = block_scene(proj, mode);
            compare(&mut gpu, &mesh, &scene, &format!("block {name} {mode:?}"));
        }
    }
}

#[test]
fn portable_tier_agrees_too() {
    // key32: depth quantised to 2^20 steps, colour the nearest of 4096 entries.
    let mut gpu = backend(Some(Tier::Key32));
    let (mesh, mut scene) = shared_scene("rfa.json", 240, 160);
    scene.pbvr.mode = Some(Mode::Paper);
    scene.pbvr.particles = Some(1_000_000);
    scene.pbvr.subpixel_level = 3;
    compare(&mut gpu, &mesh, &scene, "rfa paper key32");
    let (mesh, mut scene) = block_scene(Projection::Perspective { view_angle: 40.0 }, Mode::Physical);
    scene.pbvr.depth_enhancement = true;
    compare(&mut gpu, &mesh, &scene, "block physical key32 depth enhancement");
}

/// Colour by one field and opacity by another (`color_field`): rfa coloured by its damage
/// field where temperature decides the opacity, on both key tiers, both modes (physical mode
/// splits deep cells into pieces, which carry both fields), and a cell colour field on the
/// generated block.
#[test]
fn separate_colour_and_opacity_fields_agree() {
    let (mesh, scene) = shared_scene("rfa.json", 240, 160);
    let damage = mesh.field("damage").unwrap();
    let mut s = scene.clone();
    s.color_field = Some("damage".into());
    s.transfer_function = TransferFunction::new(
        [damage.min, damage.max],
        vec![
            (damage.min, [0.1, 0.3, 0.9]),
            (0.5 * (damage.min + damage.max), [0.9, 0.9, 0.2]),
            (damage.max, [0.9, 0.1, 0.1]),
        ],
        scene.transfer_function.opacity_points.clone(),
        scene.transfer_function.unit_distance,
    )
    .unwrap();
    for tier in [None, Some(Tier::Key32)] {
        let mut gpu = backend(tier);
        for mode in [Mode::Paper, Mode::Physical] {
            let mut t = s.clone();
            t.pbvr.mode = Some(mode);
            t.pbvr.particles = Some(1_000_000);
            t.pbvr.subpixel_level = 2;
            compare(&mut gpu, &mesh, &t, &format!("rfa coloured by damage, {mode:?}, tier {tier:?}"));
        }
    }
    // A cell colour field beside a cell opacity field is drawn; a point one beside a cell one
    // is refused with advice.
    let (mut mesh, mut scene) = block_scene(Projection::Perspective { view_angle: 40.0 }, Mode::Physical);
    let n = mesh.tets.len();
    let cells: Vec<f64> = (0..n).map(|c| (c % 7) as f64 / 6.0).collect();
    let ml = mesh.cell_to_point(&mesh.field("marschner_lobb").unwrap());
    let per_cell: Vec<f64> =
        mesh.tets.iter().map(|t| t.iter().map(|&v| ml.values[v as usize] as f64).sum::<f64>() / 4.0).collect();
    mesh.fields.push(pbvr_core::Field::from_f64("stripes", pbvr_core::Location::Cell, 1, &cells));
    mesh.fields.push(pbvr_core::Field::from_f64("ml_cells", pbvr_core::Location::Cell, 1, &per_cell));
    scene.field = "ml_cells".into();
    scene.color_field = Some("stripes".into());
    let mut gpu = backend(None);
    compare(&mut gpu, &mesh, &scene, "block, cell colour and cell opacity fields");
    scene.field = "marschner_lobb".into();
    let Err(e) = render_scene(&mut gpu, &mesh, &scene) else {
        panic!("a point opacity field with a cell colour field was drawn");
    };
    assert!(e.to_string().contains("--backend cpu"), "{e}");
}

#[test]
fn the_browsers_choice_of_uniform_parameters_draws_the_same() {
    // WebGPU's default allows 8 storage buffers a stage: there the parameters are uniforms
    // and the key is the portable one. The same shaders read the same values, so the
    // pictures are identical to the storage choice's, and agree with the CPU's.
    let open = |params| match GpuBackend::new(GpuOptions {
        tier: Some(Tier::Key32),
        params: Some(params),
        ..Default::default()
    }) {
        Ok(b) => Frame::new(b),
        Err(e) => panic!("GPU tests need a working adapter (CI: lavapipe, WGPU_BACKEND=vulkan): {e}"),
    };
    let mut uniform = open(ParamSpace::Uniform);
    let mut storage = open(ParamSpace::Storage);
    assert_eq!(uniform.backend().gpu.caps.params, ParamSpace::Uniform);
    let (mesh, mut scene) = shared_scene("rfa.json", 200, 140);
    scene.pbvr.particles = Some(800_000);
    for mode in [Mode::Paper, Mode::Physical] {
        scene.pbvr.mode = Some(mode);
        compare(&mut uniform, &mesh, &scene, &format!("rfa {mode:?} key32, uniform parameters"));
        let (a, _, _) = render_scene(&mut uniform, &mesh, &scene).unwrap();
        let (b, _, _) = render_scene(&mut storage, &mesh, &scene).unwrap();
        assert!(a.to_rgb8() == b.to_rgb8(), "{mode:?}: uniform and storage parameters drew different pictures");
    }
}

#[test]
fn prefix_sum_matches_the_cpu() {
    let gpu = backend(None);
    let n = 1_000_000usize;
    // Spreads: constant, sparse (mostly 0), wide (up to 4000), one huge cell among small ones.
    type Spread = (&'static str, Box<dyn Fn(usize) -> u32>);
    let spreads: [Spread; 4] = [
        ("constant", Box::new(|_| 3)),
        ("sparse", Box::new(|i| if pbvr_kernels::hash::pcg4d([i as u32, 1, 2, 3])[0] % 97 < 1 { 5 } else { 0 })),
        ("wide", Box::new(|i| pbvr_kernels::hash::pcg4d([i as u32, 4, 5, 6])[1] % 4000)),
        ("one huge", Box::new(|i| if i == 777_777 { 1 << 30 } else { (i % 7) as u32 })),
    ];
    for (name, f) in spreads {
        let counts: Vec<u32> = (0..n).map(f).collect();
        let got = pbvr_gpu::passes::scan::prefix_sum(&gpu.backend().gpu, &counts).unwrap();
        let mut want = Vec::with_capacity(n + 1);
        let mut acc = 0u32;
        want.push(0);
        for &c in &counts {
            acc += c;
            want.push(acc);
        }
        assert_eq!(got.len(), n + 1, "{name}");
        if let Some(i) = (0..=n).find(|&i| got[i] != want[i]) {
            panic!("{name}: offset {i} is {} on the GPU, {} on the CPU", got[i], want[i]);
        }
    }
    // Lengths around the block sizes.
    for n in [0usize, 1, 1023, 1024, 1025, 262_143, 1_048_577] {
        let counts: Vec<u32> = (0..n).map(|i| (i % 5) as u32).collect();
        let got = pbvr_gpu::passes::scan::prefix_sum(&gpu.backend().gpu, &counts).unwrap();
        let total: u32 = counts.iter().sum();
        assert_eq!(got.last().copied(), Some(total), "n {n}");
    }
}

#[test]
fn chunked_frames_agree() {
    // A 256 KiB binding cap: the subpixel buffer splits into bands and the plan into groups.
    let mut gpu = match GpuBackend::new(GpuOptions { max_binding: Some(256 << 10), ..Default::default() }) {
        Ok(b) => Frame::new(b),
        Err(e) => panic!("GPU tests need a working adapter (CI: lavapipe, WGPU_BACKEND=vulkan): {e}"),
    };
    let (mesh, mut scene) = shared_scene("rfa.json", 160, 120);
    scene.pbvr.mode = Some(Mode::Paper);
    scene.pbvr.particles = Some(1_000_000);
    scene.pbvr.subpixel_level = 3;
    let (_, _, st) = render_scene(&mut gpu, &mesh, &scene).unwrap();
    assert!(st.bands > 1 && st.groups > 1, "chunked: {} bands, {} groups", st.bands, st.groups);
    compare(&mut gpu, &mesh, &scene, "rfa paper chunked");
    // A row of subpixels larger than the cap is refused with the limit named.
    let wide = resized(scene, 4000, 10);
    let err = render_scene(&mut gpu, &mesh, &wide).expect_err("refused").to_string();
    assert!(err.contains("max_storage_buffer_binding_size") && err.contains("x over"), "{err}");
}

#[test]
fn colour_only_edit_resolves_again_like_the_cpu() {
    // Backend::resolve_last through Frame::recolor_into: new colours, the same particles.
    let mut gpu = backend(None);
    let mut cpu = Frame::new(pbvr_core::backend::CpuBackend::new(pbvr_core::backend::SplatKind::Atomic));
    let (mesh, mut scene) = shared_scene("rfa.json", 200, 150);
    scene.pbvr.mode = Some(Mode::Paper);
    scene.pbvr.particles = Some(1_000_000);
    scene.pbvr.subpixel_level = 2;
    let (a, _) = gpu.render(&mesh, &scene).unwrap();
    let (b, _) = cpu.render(&mesh, &scene).unwrap();
    assert_eq!(agreement(&a, &b, 2).0, 1.0, "before the edit");
    let mut edited = scene.clone();
    for p in edited.transfer_function.rgb_points.iter_mut() {
        p.1 = [p.1[2], p.1[0], p.1[1]];
    }
    edited.background = [0.2, 0.1, 0.0];
    let mut pg = Picture::filled(1, 1, [0.0; 3]);
    let mut pc = Picture::filled(1, 1, [0.0; 3]);
    gpu.recolor_into(&mesh, &edited, &mut pg).unwrap();
    cpu.recolor_into(&mesh, &edited, &mut pc).unwrap();
    let (frac, worst) = agreement(&pg, &pc, 2);
    assert!(frac >= 0.995, "recoloured: {:.3} % within 2/255 (worst {worst})", 100.0 * frac);
    assert!(agreement(&pg, &a, 2).0 < 0.9, "the edit changed the picture");
}

/// Shading (the scene's `shading` block) draws the CPU's picture on both tiers: rfa in paper
/// and physical mode (physical splits deep cells into pieces, which carry the gradients), an
/// oblique light one-sided and the default headlight two-sided; cell data (gradients at each
/// cell's vertices) with smooth and flat normals on the block; moving the light is a
/// recolour on the device as on the CPU; and what the GPU cannot shade is refused with advice.
#[test]
fn shaded_scenes_agree() {
    use pbvr_core::scene::shading::{Light, NormalsKind, Shading};
    let (rfa, scene) = shared_scene("rfa.json", 240, 160);
    let mesh = &rfa;
    let lights = [
        Shading { specular: 0.4, light: Light::Direction([0.4, 0.5, -0.75]), two_sided: false, ..Shading::on() },
        Shading::on(),
    ];
    for tier in [None, Some(Tier::Key32)] {
        let mut gpu = backend(tier);
        for (mode, sh) in [Mode::Paper, Mode::Physical].into_iter().zip(lights) {
            let mut t = scene.clone();
            t.shading = sh;
            t.pbvr.mode = Some(mode);
            t.pbvr.particles = Some(1_000_000);
            t.pbvr.subpixel_level = 2;
            compare(&mut gpu, mesh, &t, &format!("rfa shaded, {mode:?}, tier {tier:?}"));
        }
    }
    let (mut mesh, mut block) = block_scene(Projection::Perspective { view_angle: 40.0 }, Mode::Physical);
    let ml = mesh.cell_to_point(&mesh.field("marschner_lobb").unwrap());
    let per_cell: Vec<f64> =
        mesh.tets.iter().map(|t| t.iter().map(|&v| ml.values[v as usize] as f64).sum::<f64>() / 4.0).collect();
    mesh.fields.push(pbvr_core::Field::from_f64("ml_cells", pbvr_core::Location::Cell, 1, &per_cell));
    block.field = "ml_cells".into();
    for tier in [None, Some(Tier::Key32)] {
        let mut gpu = backend(tier);
        for normals in [NormalsKind::Smooth, NormalsKind::Flat] {
            block.shading = Shading { normals, ..Shading::on() };
            compare(&mut gpu, &mesh, &block, &format!("block cell data shaded {normals:?}, tier {tier:?}"));
        }
    }
    // The light moved: a recolour of the last particles, on both backends.
    let mut gpu = backend(None);
    let mut cpu = Frame::new(CpuBackend::default().with_occlusion(false).with_strata(false));
    let mut t = scene.clone();
    t.shading = Shading::on();
    t.pbvr.mode = Some(Mode::Paper);
    t.pbvr.particles = Some(1_000_000);
    t.pbvr.subpixel_level = 2;
    let (a, _) = gpu.render(&rfa, &t).unwrap();
    cpu.render(&rfa, &t).unwrap();
    t.shading.light = Light::Direction([-0.6, 0.2, -0.77]);
    let (mut pg, mut pc) = (Picture::filled(1, 1, [0.0; 3]), Picture::filled(1, 1, [0.0; 3]));
    gpu.recolor_into(&rfa, &t, &mut pg).unwrap();
    cpu.recolor_into(&rfa, &t, &mut pc).unwrap();
    let (frac, worst) = agreement(&pg, &pc, 2);
    assert!(frac >= 0.995, "relit: {:.3} % within 2/255 (worst {worst})", 100.0 * frac);
    assert!(agreement(&pg, &a, 2).0 < 0.9, "moving the light changed the picture");
    // Flat normals of a point field: refused with advice.
    t.shading.normals = NormalsKind::Flat;
    let Err(e) = render_scene(&mut gpu, &rfa, &t) else { panic!("flat normals of a point field were drawn") };
    assert!(e.to_string().contains("--backend cpu"), "{e}");
}

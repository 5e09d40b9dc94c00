//! Colour by one field and opacity by another (`color_field`, `opacity_field`): a constant
//! colour field with a grey map draws today's single-field picture with a constant grey map
//! (particles, both modes, and the ray caster); an opacity field that maps to 0 everywhere
//! draws the background and one that maps high does not; the separate-field ray caster
//! against the closed form of a linear colour field through a homogeneous slab; physical
//! mode converges to it; the scene's keys round trip and name their errors.

mod common;
use common::{block_with, scene};
use glam::DVec3;
use pbvr_core::derive::apply;
use pbvr_core::generate::Block;
use pbvr_core::scene::{defaults, SceneSpec};
use pbvr_core::{raycast, render, Camera, Field, Location, Mesh, Mode, PbvrSettings, Picture, Projection, Scene};
use pbvr_core::{RenderOptions, TransferFunction};
use std::path::Path;

fn rfa() -> Mesh {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets/rfa.vtu");
    pbvr_core::load(&p).unwrap().mesh
}

fn grey(range: [f64; 2], opacity: Vec<(f64, f64)>, ud: f64) -> TransferFunction {
    TransferFunction::new(range, vec![(range[0], [0.6; 3]), (range[1], [0.6; 3])], opacity, ud).unwrap()
}

fn same(a: &Picture, b: &Picture) -> bool {
    a.pixels == b.pixels
}

#[test]
fn a_constant_colour_field_draws_the_single_field_picture() {
    let mut mesh = rfa();
    apply(&mut mesh, &vec![("one".into(), "temperature * 0 + 1".into())]).unwrap();
    let spec =
        SceneSpec::parse(r#"{"field": "temperature", "image": {"width": 80, "height": 60}}"#, Path::new(".")).unwrap();
    let (base, _) = spec.complete(&mesh, mesh.tets.len(), None).unwrap();
    let opacity = vec![(37.0, 0.0), (60.0, 0.2), (100.0, 0.8)];
    for (mode, particles) in [(Mode::Paper, Some(300_000)), (Mode::Physical, None)] {
        let pbvr = PbvrSettings { mode: Some(mode), particles, ensembles: 2, seed: 4, ..Default::default() };
        // Today's scene: one field, a constant grey map over its range.
        let mut single = base.clone();
        single.pbvr = pbvr.clone();
        single.transfer_function = grey([37.0, 100.0], opacity.clone(), 3.0);
        // Colour by the constant field (grey over its own range), opacity by temperature.
        let mut split = single.clone();
        split.color_field = Some("one".into());
        split.transfer_function = grey([0.5, 1.5], opacity.clone(), 3.0);
        split.transfer_function.opacity_range = Some([37.0, 100.0]);
        let (a, _) = render(&mesh, &single, &RenderOptions::default()).unwrap();
        let (b, _) = render(&mesh, &split, &RenderOptions::default()).unwrap();
        assert!(a.pixels.iter().any(|p| p[0] > 0.05), "{mode:?}: empty picture");
        assert!(same(&a, &b), "{mode:?}: the constant colour field changed the picture");
    }
    let (a, _) = raycast::render(&mesh, &{
        let mut s = base.clone();
        s.transfer_function = grey([37.0, 100.0], opacity.clone(), 3.0);
        s
    })
    .unwrap();
    let (b, _) = raycast::render(&mesh, &{
        let mut s = base.clone();
        s.color_field = Some("one".into());
        s.transfer_function = grey([0.5, 1.5], opacity.clone(), 3.0);
        s
    })
    .unwrap();
    let diff = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0f32, f32::max);
    assert!(diff < 1e-6, "ray caster: the constant colour field changed the picture by {diff}");
}

#[test]
fn the_opacity_field_decides_where_particles_are() {
    let mut mesh = rfa();
    apply(&mut mesh, &vec![("zero".into(), "damage * 0".into()), ("full".into(), "damage * 0 + 1".into())]).unwrap();
    let spec = SceneSpec::parse(
        r#"{"field": "temperature", "image": {"width": 64, "height": 48, "background": [0.2, 0.3, 0.4]},
            "pbvr": {"particles": 200000}}"#,
        Path::new("."),
    )
    .unwrap();
    let (base, _) = spec.complete(&mesh, mesh.tets.len(), None).unwrap();
    for mode in [Mode::Paper, Mode::Physical] {
        let mut s = base.clone();
        s.pbvr.mode = Some(mode);
        // Opacity 0 at 0, 0.9 at 1: "zero" maps to 0 everywhere, "full" to 0.9.
        s.transfer_function.opacity_points = vec![(0.0, 0.0), (1.0, 0.9)];
        s.opacity_field = Some("zero".into());
        match render(&mesh, &s, &RenderOptions::default()) {
            Ok((p, st)) => {
                assert_eq!((mode, st.drawn), (Mode::Physical, 0));
                let bg = p.pixels.iter().all(|c| (c[0] - 0.2).abs() < 1e-6 && (c[2] - 0.4).abs() < 1e-6);
                assert!(bg, "{mode:?}: not the background");
            }
            // Paper mode refuses a scene with nothing to draw, saying why.
            Err(e) => assert!(mode == Mode::Paper && e.to_string().contains("transparent"), "{mode:?}: {e}"),
        }
        s.opacity_field = Some("full".into());
        let (p, st) = render(&mesh, &s, &RenderOptions::default()).unwrap();
        assert!(st.drawn > 1000, "{mode:?}: {} drawn", st.drawn);
        let changed = p.pixels.iter().filter(|c| (c[0] - 0.2).abs() > 0.05 || (c[2] - 0.4).abs() > 0.05).count();
        assert!(changed > p.pixels.len() / 10, "{mode:?}: only {changed} pixels differ from the background");
    }
}

/// A slab z ∈ [0, L], opacity field constant (τ = −ln(1 − a)/ud), colour field c = z/L with
/// a grey ramp 0 → 1; an orthographic camera on +z looking down: along the ray c = 1 − t/L
/// and C = ∫₀ᴸ (1 − t/L) τ e^(−τt) dt = 1 − (1 − e^(−τL))/(τL), over a black background.
#[test]
fn a_linear_colour_field_through_a_homogeneous_slab() {
    let (l, a, ud) = (0.8f64, 0.5f64, 0.4f64);
    let m = block_with(Block { dims: [4, 4, 4], lo: [-1.0, -1.0, 0.0], hi: [1.0, 1.0, l] }, |_| 0.5);
    let c: Vec<f64> = m.points.iter().map(|p| p[2] as f64 / l).collect();
    let mut fields = m.fields.clone();
    fields.push(Field::from_f64("c", Location::Point, 1, &c));
    let mesh = Mesh::new(m.points.clone(), m.tets.clone(), fields).unwrap();
    let tf = TransferFunction::new([0.0, 1.0], vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])], vec![(0.0, a), (1.0, a)], ud)
        .unwrap();
    let cam = Camera::new(
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::Y,
        Projection::Orthographic { parallel_scale: 0.5 },
        32,
        32,
    )
    .unwrap();
    let mut s: Scene = scene(cam, tf, PbvrSettings { ensembles: 16, seed: 2, subpixel_level: 2, ..Default::default() });
    s.color_field = Some("c".into());
    let tau = -(1.0 - a).ln() / ud;
    let want = 1.0 - (1.0 - (-tau * l).exp()) / (tau * l);
    let (rc, _) = raycast::render(&mesh, &s).unwrap();
    for p in &rc.pixels {
        assert!((p[0] as f64 - want).abs() < 1e-5, "ray caster {} against the closed form {want}", p[0]);
    }
    // Opacity by the colour field instead (its points are constant): the same opacity, so the
    // same picture; colour by "f" (constant 0.5) instead: the grey of 0.5 times the coverage.
    let (rc2, _) = raycast::render(&mesh, &{
        let mut t = s.clone();
        t.color_field = None;
        t.field = "f".into();
        t
    })
    .unwrap();
    let cover = 1.0 - (-tau * l).exp();
    assert!(rc2.pixels.iter().all(|p| (p[0] as f64 - 0.5 * cover).abs() < 1e-5));
    // Physical mode converges to it: the mean over the picture within a few standard errors.
    let (pic, st) = render(&mesh, &s, &RenderOptions::default()).unwrap();
    assert_eq!(st.mode, Mode::Physical);
    let mean = pic.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / pic.pixels.len() as f64;
    assert!((mean - want).abs() < 0.01, "physical mode mean {mean} against {want}");
}

#[test]
fn the_keys_round_trip_and_name_their_errors() {
    let mut mesh = rfa();
    apply(&mut mesh, &vec![]).unwrap();
    let spec = SceneSpec::parse(
        r#"{"field": "temperature", "color_field": "damage", "transfer_function": {"opacity_points": [40, 0, 90, 0.5]}}"#,
        Path::new("."),
    )
    .unwrap();
    let (s, taken) = spec.complete(&mesh, mesh.tets.len(), None).unwrap();
    // range from the colour field, opacity_range from the opacity field (temperature).
    let damage = mesh.field("damage").unwrap();
    assert_eq!(s.transfer_function.range, [damage.min, damage.max]);
    assert_eq!(s.transfer_function.opacity_range, Some([37.0, 100.0]));
    assert!(taken.iter().any(|t| t.contains("opacity_range")), "{taken:?}");
    let text = defaults::to_json_text(&s, "rfa.vtu");
    let back = SceneSpec::parse(&text, Path::new(".")).unwrap();
    let (s2, none) = back.complete(&mesh, mesh.tets.len(), None).unwrap();
    assert_eq!((&s2.field, &s2.color_field, &s2.opacity_field), (&s.field, &s.color_field, &s.opacity_field));
    let (t, t2) = (&s.transfer_function, &s2.transfer_function);
    // (JSON text keeps 17 significant digits: the colour points may move by an ulp.)
    assert_eq!((t2.range, t2.opacity_range, &t2.opacity_points), (t.range, t.opacity_range, &t.opacity_points));
    assert_eq!(t2.rgb_points.len(), t.rgb_points.len());
    assert!(none.is_empty(), "{none:?}");
    for (json, key) in [
        (r#"{"color_field": "nope"}"#, "'color_field'"),
        (r#"{"opacity_field": "nope"}"#, "'opacity_field'"),
        (r#"{"color_field": 3}"#, "'color_field'"),
        (r#"{"transfer_function": {"opacity_range": [2, 1]}}"#, "'transfer_function.opacity_range'"),
    ] {
        let e =
            SceneSpec::parse(json, Path::new(".")).and_then(|sp| sp.complete(&mesh, mesh.tets.len(), None).map(|_| ()));
        let e = e.unwrap_err().to_string();
        assert!(e.contains(key), "{json}: {e}");
    }
}

/// Paper mode's kept particles carry the colour field: frames placed from the kept record
/// equal generated ones, view after view, and a change of colour field records again (its
/// picture is the fresh one, not the old field's colours).
#[test]
fn kept_particles_carry_the_colour_field() {
    use pbvr_core::backend::CpuBackend;
    use pbvr_core::Frame;
    let mut mesh = rfa();
    apply(&mut mesh, &vec![("cool".into(), "100 - temperature".into())]).unwrap();
    let spec = SceneSpec::parse(
        r#"{"field": "temperature", "color_field": "damage", "image": {"width": 96, "height": 64},
            "pbvr": {"particles": 300000}}"#,
        Path::new("."),
    )
    .unwrap();
    let (scene, _) = spec.complete(&mesh, mesh.tets.len(), None).unwrap();
    let mut kept = Frame::new(CpuBackend::default());
    kept.reuse_paper_plan = true;
    let mut fresh = Frame::new(CpuBackend::default().with_kept_particles(false));
    fresh.reuse_paper_plan = true;
    for (k, colour) in ["damage", "damage", "cool", "damage"].into_iter().enumerate() {
        let mut s = scene.clone();
        s.color_field = Some(colour.into());
        s.camera = pbvr_core::bench::rotate(&scene.camera, 25.0 * k as f64).unwrap();
        let (a, _) = kept.render(&mesh, &s).unwrap();
        let (b, _) = fresh.render(&mesh, &s).unwrap();
        assert!(same(&a, &b), "frame {k} ({colour}): kept particles differ from generated ones");
    }
    assert!(kept.backend().kept_bytes() > 0, "the kept path was not taken");
}

/// Lowest PSNR accepted at 16 ensembles for rfa_small coloured by its damage field at 120 × 80
/// (measured 26.3 / 32.2 / 38.0 dB at 1 / 4 / 16 ensembles; the one-field scene: 36.3 dB at 16).
const PSNR_BOUND_16: f64 = 35.0;

/// Physical mode with a separate colour field converges to the ray caster of the same scene
/// on a real mesh: rfa_small coloured by `damage`, opacity by temperature; PSNR rises 1 < 4 < 16
/// ensembles and clears [`PSNR_BOUND_16`].
#[test]
fn physical_mode_converges_with_a_separate_colour_field() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes/rfa_small.json");
    let mut s = Scene::load(&dir).unwrap();
    let mesh = pbvr_core::load(s.mesh_path().unwrap()).unwrap().mesh;
    let c = s.camera;
    s.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 120, 80).unwrap();
    s.pbvr.mode = Some(Mode::Physical);
    s.pbvr.particles = None;
    s.color_field = Some("damage".into());
    let d = mesh.field("damage").unwrap();
    let t = &s.transfer_function;
    s.transfer_function = TransferFunction::new(
        [d.min, d.max],
        vec![(d.min, [0.1, 0.3, 0.9]), (0.5 * (d.min + d.max), [0.95, 0.9, 0.3]), (d.max, [0.9, 0.1, 0.1])],
        t.opacity_points.clone(),
        t.unit_distance,
    )
    .unwrap();
    let rgb8 = |p: &Picture| pbvr_core::compare::Rgb8 { width: p.width, height: p.height, data: p.to_rgb8() };
    let reference = rgb8(&raycast::render(&mesh, &s).unwrap().0);
    let p: Vec<f64> = [1u32, 4, 16]
        .iter()
        .map(|&e| {
            let mut t = s.clone();
            t.pbvr.ensembles = e;
            let pic = render(&mesh, &t, &RenderOptions::default()).unwrap().0;
            pbvr_core::compare::compare(&rgb8(&pic), &reference).unwrap().psnr
        })
        .collect();
    eprintln!("separate colour field: PSNR at 1, 4, 16 ensembles {p:.2?} dB");
    assert!(p[0] < p[1] && p[1] < p[2], "PSNR must rise with ensembles: {p:?}");
    assert!(p[2] > PSNR_BOUND_16, "PSNR at 16 ensembles {:.2} dB below {PSNR_BOUND_16} dB", p[2]);
}

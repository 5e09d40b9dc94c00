//! The viewer's engine without a window, on the shared rfa scene: frames change as the camera
//! moves, ensembles accumulate at rest and the noise falls, and the saved scene renders with
//! `pbvr_core::render` (what `pbvr render` runs) to the shown picture.

use pbvr_core::backend::CpuBackend;
use pbvr_core::{Picture, Scene};
use pbvr_viewer::camera_ops::azimuth;
use pbvr_viewer::session::{Session, Volume};
use std::path::Path;
use std::sync::Arc;

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/scenes");

fn session(target_ms: f64) -> Session {
    let path = Path::new(SCENES).join("rfa_small.json");
    assert!(path.is_file(), "test data missing: {} (the tests read ../shared)", path.display());
    let scene = Scene::load(&path).unwrap();
    let mesh = pbvr_core::load(scene.mesh_path().unwrap()).unwrap().mesh;
    let v = Volume { mesh: Arc::new(mesh), path: scene.mesh.clone(), time: 0.0 };
    Session::new(vec![v], scene, Box::new(CpuBackend::default()), target_ms).unwrap()
}

fn rms(a: &Picture, b: &Picture) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let s: f64 =
        a.pixels.iter().zip(&b.pixels).map(|(p, q)| (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>()).sum();
    (s / (3 * a.pixels.len()) as f64).sqrt()
}

#[test]
fn frames_differ_as_the_camera_moves() {
    let mut s = session(50.0);
    s.step(true).unwrap();
    let a = s.picture().clone();
    s.scene.camera = azimuth(&s.scene.camera, 20.0);
    s.step(true).unwrap();
    let b = s.picture().clone();
    assert!(rms(&a, &b) > 1e-3, "the picture did not change: rms {}", rms(&a, &b));
    assert!(a.pixels.iter().any(|p| p.iter().any(|c| *c > 0.05)), "the picture is empty");
}

#[test]
fn ensembles_accumulate_at_rest_and_noise_falls() {
    let mut s = session(50.0);
    s.max_ensembles = 8;
    let first = s.step(true).unwrap();
    assert_eq!(first.ensembles, 1);
    let mut pics = vec![s.picture().clone()];
    for n in 2..=8 {
        let i = s.step(false).unwrap();
        assert!(i.drew && i.rest);
        assert_eq!(i.ensembles, n);
        pics.push(s.picture().clone());
    }
    // At the limit nothing more is drawn.
    let i = s.step(false).unwrap();
    assert!(!i.drew && i.ensembles == 8);
    // The reference: the same frame with 64 ensembles, rendered independently.
    let mut reference = s.rest_scene();
    reference.pbvr.ensembles = 64;
    let (r, _) = pbvr_core::render(s.mesh(), &reference, &Default::default()).unwrap();
    let e1 = rms(&pics[0], &r);
    let e8 = rms(&pics[7], &r);
    // Independent ensembles: the error falls about as 1/√n (√8 ≈ 2.8; allow for the reference's own noise).
    assert!(e8 < 0.6 * e1, "rms error to the 64-ensemble reference: 1 ensemble {e1:.4}, 8 ensembles {e8:.4}");
    // Any interaction restarts from the budgeted image.
    s.touch();
    assert_eq!(s.step(false).unwrap().ensembles, 1);
}

#[test]
fn saved_scene_renders_to_the_shown_picture() {
    let mut s = session(50.0);
    s.max_ensembles = 5;
    s.scene.camera = azimuth(&s.scene.camera, 30.0);
    s.step(true).unwrap();
    for _ in 0..4 {
        s.step(false).unwrap();
    }
    assert_eq!(s.ensembles(), 5);
    let dir = std::env::temp_dir().join(format!("pbvr-viewer-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rest.json");
    s.save_scene(&path).unwrap();
    let saved = Scene::load(&path).unwrap();
    assert_eq!(saved.pbvr.ensembles, 5);
    let (r, _) = pbvr_core::render(s.mesh(), &saved, &Default::default()).unwrap();
    let (a, b) = (s.picture().to_rgb8(), r.to_rgb8());
    assert_eq!(a.len(), b.len());
    // Same seed, same particles: only f32 rounding of the running sum can differ (≤ 1 level).
    let max = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert!(max <= 1 && differ * 1000 <= a.len(), "max diff {max}, {differ} of {} channels differ", a.len());
    // And it is not trivially equal to a different view.
    let mut other = saved.clone();
    other.camera = azimuth(&other.camera, 10.0);
    let (o, _) = pbvr_core::render(s.mesh(), &other, &Default::default()).unwrap();
    assert!(o.to_rgb8() != a);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn colour_only_edits_recolour_without_new_particles() {
    let mut s = session(50.0);
    s.step(true).unwrap();
    let before = s.picture().clone();
    let tf = s.scene.transfer_function.clone();
    let p = pbvr_core::scene::presets::lookup("Grayscale").unwrap();
    s.scene.transfer_function =
        pbvr_core::TransferFunction::new(tf.range, p.scaled_to(tf.range), tf.opacity_points.clone(), tf.unit_distance)
            .unwrap();
    assert!(s.recolor(), "a colour-only edit of a one-ensemble picture re-resolves");
    let after = s.picture().clone();
    assert!(rms(&before, &after) > 1e-3);
    // The recoloured picture is what a fresh render of the edited scene gives.
    let (r, _) = pbvr_core::render(s.mesh(), &s.rest_scene(), &Default::default()).unwrap();
    assert_eq!(r.to_rgb8(), after.to_rgb8());
}

#[test]
fn bad_input_is_an_error() {
    let s = session(50.0);
    let mesh = Arc::clone(s.mesh());
    let mut scene = s.scene.clone();
    scene.field = "no_such_field".into();
    let v = Volume { mesh, path: None, time: 0.0 };
    assert!(Session::new(vec![v.clone()], scene, Box::new(CpuBackend::default()), 50.0).is_err());
    assert!(Session::new(vec![v], s.scene.clone(), Box::new(CpuBackend::default()), -1.0).is_err());
    assert!(Session::new(vec![], s.scene.clone(), Box::new(CpuBackend::default()), 50.0).is_err());
}

/// Volumes of a `.pvd` series switch in one step: the picture after a switch is a fresh
/// render of that member (the kept plan cache follows the mesh), and differs between members.
#[test]
fn volumes_switch_to_their_own_picture() {
    use pbvr_core::scene::SceneSpec;
    let pvd = Path::new(SCENES).join("../datasets/fixtures/cube_series.pvd");
    assert!(pvd.is_file(), "test data missing: {}", pvd.display());
    let series = pbvr_core::load(&pvd).unwrap().report.series.expect("a .pvd is a series");
    assert_eq!(series.len(), 3);
    let volumes: Vec<Volume> = series
        .iter()
        .map(|(t, p)| Volume { mesh: Arc::new(pbvr_core::load(p).unwrap().mesh), path: Some(p.clone()), time: *t })
        .collect();
    let mut spec = SceneSpec::bare(&series[0].1);
    spec.pbvr.particles = Some(400_000);
    let (mut scene, _) = spec.complete(&volumes[0].mesh, 6, Some((96, 72))).unwrap();
    // One range over the series so that members compare under one transfer function.
    scene.transfer_function = pbvr_core::TransferFunction::new(
        [0.0, 6.0],
        scene.transfer_function.rgb_points.clone(),
        vec![(0.0, 0.0), (6.0, 0.8)],
        0.2,
    )
    .unwrap();
    let mut s = Session::new(volumes.clone(), scene, Box::new(CpuBackend::default()), 1e3).unwrap();
    let mut pics = Vec::new();
    for i in [0usize, 1, 2, 0] {
        s.show_volume(i).unwrap();
        let info = s.step(false).unwrap();
        assert_eq!(info.ensembles, 1, "a switch restarts the refinement");
        let (fresh, _) = pbvr_core::render(&volumes[i].mesh, &s.rest_scene(), &Default::default()).unwrap();
        assert!(fresh == *s.picture(), "volume {i}: the shown picture is not that member's render");
        pics.push(s.picture().clone());
    }
    assert!(pics[0] != pics[1] && pics[1] != pics[2], "the members drew the same picture");
    assert!(pics[0] == pics[3], "back to the first member: its picture again");
    assert!(s.show_volume(3).is_err(), "no fourth member");
}

/// A derived field typed in the viewer: added to the volume, drawn, saved in the scene (which
/// renders the shown picture with pbvr_core, deriving the field itself); a bad expression
/// changes nothing and says where it is wrong.
#[test]
fn a_derived_field_is_drawn_and_saved() {
    let mut s = session(1e3);
    let bad = s.set_derived_fields(vec![("q".into(), "temperature * ".into())]).unwrap_err();
    assert!(format!("{bad:#}").contains("derived_fields.q: at character 15"), "{bad:#}");
    assert!(s.scene.derived_fields.is_empty() && s.mesh().fields.iter().all(|f| f.name != "q"));
    s.set_derived_fields(vec![("cool".into(), "137 - temperature".into())]).unwrap();
    let f = s.mesh().field("cool").unwrap();
    assert_eq!(f.expression.as_deref(), Some("137 - temperature"));
    s.scene.field = "cool".into();
    s.step(true).unwrap();
    let shown = s.picture().clone();
    assert!(shown.pixels.iter().any(|p| p.iter().any(|c| *c > 0.02)), "the picture is empty");
    let text = s.scene_text().unwrap();
    let spec = pbvr_core::scene::SceneSpec::parse(&text, Path::new(".")).unwrap();
    assert_eq!(spec.derived_fields, vec![("cool".to_string(), "137 - temperature".to_string())]);
    let mut mesh = pbvr_core::load(s.rest_scene().mesh_path().unwrap()).unwrap().mesh;
    pbvr_core::derive::apply(&mut mesh, &spec.derived_fields).unwrap();
    let (scene, _) = spec.complete(&mesh, mesh.tets.len(), None).unwrap();
    let mut one = scene.clone();
    one.pbvr.ensembles = 1;
    let (pic, _) = pbvr_core::render(&mesh, &one, &Default::default()).unwrap();
    assert!(rms(&pic, &shown) < 1e-6, "the saved scene does not render the shown picture: rms {}", rms(&pic, &shown));
}

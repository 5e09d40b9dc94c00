//! Views from inside the mesh and opaque views (frustum-clipped sampling and occlusion
//! culling), checked against independent facts: the closed-form coverage of a homogeneous
//! slab seen from a camera inside it (cells crossing the near plane and every side of the
//! frustum), the exact ray caster on a view from inside a block, and the picture with
//! occlusion culling off (bit for bit, nearest-only and layered, both splats, both modes).

mod common;
use common::{block_with, flat_tf, mean_red, scene, slab_coverage};
use glam::DVec3;
use pbvr_core::backend::{CpuBackend, SplatKind};
use pbvr_core::generate::Block;
use pbvr_core::{render, Camera, Frame, Mode, PbvrSettings, Projection, RenderOptions, Scene, TransferFunction};

/// Slab |z| ≤ d/2 (6 × 6 wide, cells 1 × 1 × 0.5), the camera inside it at height `zc`
/// looking down: a ray at angle θ crosses (zc + d/2 − z_near)/cos θ of it after the near plane
/// (z_near = 1e-3 × the farthest depth of the mesh's box, docs/rendering.md), so a window covers
/// the mean over its subpixel rays of 1 − (1 − a)^(that / ud).
#[test]
fn slab_coverage_from_inside_matches_the_integral() {
    let (d, a, ud, zc) = (0.5, 0.3, 0.25, 0.1);
    let mesh = block_with(Block { dims: [6, 6, 1], lo: [-3.0, -3.0, -0.25], hi: [3.0, 3.0, 0.25] }, |_| 0.5);
    let (w, h, win) = (48u32, 48u32, 8u32);
    let far = (zc + d / 2.0) * (1.0 + 1e-6);
    let length = zc + d / 2.0 - 1e-3 * far;
    for proj in [Projection::Perspective { view_angle: 60.0 }, Projection::Orthographic { parallel_scale: 0.5 }] {
        let cam = Camera::new(DVec3::new(0.13, 0.07, zc), DVec3::new(0.13, 0.07, -1.0), DVec3::Y, proj, w, h).unwrap();
        for level in [1u32, 3] {
            let ensembles = 32;
            let pb = PbvrSettings { subpixel_level: level, ensembles, seed: 5, ..Default::default() };
            let (pic, st) = render(&mesh, &scene(cam, flat_tf(a, ud), pb), &RenderOptions::default()).unwrap();
            assert!(st.cells_split > 0, "{proj:?}: the cells around the eye are split");
            assert!(st.visible_volume_fraction < 0.6, "{proj:?}: most of the mesh is off screen: {st:?}");
            for (x0, y0) in [(0, 0), (w - win, 0), (0, h - win), (w - win, h - win), (w / 2 - win / 2, h / 2 - win / 2)]
            {
                let n = win * level;
                let expect = slab_coverage(&cam, (x0, y0, win), level, a, length, ud);
                let got = mean_red(&pic, x0, y0, win);
                let m = (n * n * ensembles) as f64;
                let tol = 4.5 * (expect * (1.0 - expect) / m).sqrt() + 0.003;
                assert!(
                    (got - expect).abs() < tol,
                    "{proj:?} l={level} window ({x0},{y0}): coverage {got:.4}, expected {expect:.4} ± {tol:.4}"
                );
            }
        }
    }
}

/// A block with the `gaussians` field and the camera at `position` looking at `focal`.
fn gaussians_inside(
    position: DVec3,
    focal: DVec3,
    view_angle: f64,
    opacity: f64,
    pbvr: PbvrSettings,
) -> (pbvr_core::Mesh, Scene) {
    let mesh = Block::with_cells(6000).unwrap().build(&["gaussians"]).unwrap();
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.2, 0.9]), (0.5, [0.9, 0.9, 0.9]), (1.0, [0.9, 0.1, 0.1])],
        vec![(0.0, 0.2 * opacity), (0.3, 0.5 * opacity), (1.0, opacity)],
        0.1,
    )
    .unwrap();
    let cam = Camera::new(position, focal, DVec3::Z, Projection::Perspective { view_angle }, 40, 30).unwrap();
    let mut s = scene(cam, tf, pbvr);
    s.field = "gaussians".into();
    (mesh, s)
}

/// Just outside a block, so close that it overflows the view (cells cross the near plane and
/// all four sides; the ray caster cuts the mesh at 0.35 of the focal distance when the camera is
/// inside the box, so the inside case is the slab's closed form above), 16 ensembles at l = 2
/// agree with the exact ray caster: per 10 × 10 window, the mean difference of each channel is within 4.5 σ of the particle noise (each
/// subpixel a Bernoulli draw of variance ≤ 1/4) plus 0.01 for the tables and the ray caster's
/// one ray per pixel centre.
#[test]
fn inside_view_agrees_with_the_ray_caster() {
    let (level, ensembles) = (2u32, 16u32);
    let pb = PbvrSettings { subpixel_level: level, ensembles, seed: 3, ..Default::default() };
    let (mesh, scene) = gaussians_inside(DVec3::new(0.2, -1.05, 0.1), DVec3::new(0.3, 1.0, 0.2), 70.0, 0.3, pb);
    assert!(mesh.bounds.min[1] > -1.05 && mesh.bounds.min[1] < -0.9, "the camera is just outside the block");
    let (pic, st) = render(&mesh, &scene, &RenderOptions::default()).unwrap();
    assert!(st.cells_split > 0 && st.candidates_clipped > 0.0, "cells across the frustum are split: {st:?}");
    let (reference, _) = pbvr_core::raycast::render(&mesh, &scene).unwrap();
    windows_agree(&pic, &reference, level, ensembles, 1.0, "particles vs ray caster");
}

/// Per 10 × 10 window, the mean of each channel of `a` lies within 4.5 σ of `b`'s plus 0.01 for
/// the tables and the ray caster's one ray per pixel centre, σ being the particle noise of a
/// window of `a` (each subpixel a Bernoulli draw of variance ≤ 1/4) times `noise` (√2 when `b`
/// is a particle picture too).
fn windows_agree(a: &pbvr_core::Picture, b: &pbvr_core::Picture, level: u32, ensembles: u32, noise: f64, what: &str) {
    let win = 10u32;
    let sigma = noise * 0.5 / ((win * win * level * level * ensembles) as f64).sqrt();
    for y0 in (0..a.height - win + 1).step_by(win as usize) {
        for x0 in (0..a.width - win + 1).step_by(win as usize) {
            for c in 0..3 {
                let mean = |p: &pbvr_core::Picture| {
                    let mut s = 0.0;
                    for y in y0..y0 + win {
                        for x in x0..x0 + win {
                            s += p.at(x, y)[c] as f64;
                        }
                    }
                    s / (win * win) as f64
                };
                let (got, want) = (mean(a), mean(b));
                assert!(
                    (got - want).abs() < 4.5 * sigma + 0.01,
                    "{what}: window ({x0},{y0}) channel {c}: {got:.4} vs {want:.4}"
                );
            }
        }
    }
}

/// An opaque view (0.95 per unit distance 0.1 over the whole range: the block is 60 unit
/// distances deep) of a coarse block's face, close up, so that a few cells fill the view: they
/// are many candidates deep, so they are drawn as stratified bisection trees whose hidden parts
/// are skipped — under a third of the candidates of drawing each cell whole — while the picture still
/// agrees with the exact ray caster (and with the whole-cell draw).
#[test]
fn opaque_view_of_deep_cells_agrees_with_the_ray_caster() {
    let (level, ensembles) = (3u32, 16u32);
    let mesh = block_with(Block { dims: [4, 4, 4], lo: [-1.0; 3], hi: [1.0; 3] }, |p| 0.5 + 0.3 * p[0] + 0.15 * p[2]);
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.2, 0.9]), (0.5, [0.9, 0.9, 0.9]), (1.0, [0.9, 0.1, 0.1])],
        vec![(0.0, 0.95), (1.0, 0.95)],
        0.1,
    )
    .unwrap();
    let cam = Camera::new(
        DVec3::new(0.1, -1.6, 0.15),
        DVec3::new(0.2, 0.0, 0.1),
        DVec3::Z,
        Projection::Perspective { view_angle: 35.0 },
        40,
        30,
    )
    .unwrap();
    let pb =
        PbvrSettings { subpixel_level: level, ensembles, seed: 4, mode: Some(Mode::Physical), ..Default::default() };
    let scene = scene(cam, tf, pb);
    let (pic, st) = Frame::new(CpuBackend::default()).render(&mesh, &scene).unwrap();
    let (off, st_off) = Frame::new(CpuBackend::default().with_occlusion(false)).render(&mesh, &scene).unwrap();
    assert!(st.candidates_culled > 0, "an opaque view culls: {st:?}");
    assert!(pic.pixels == off.pixels, "culling changed the picture");
    let all = |s: &pbvr_core::RenderStats| s.candidates + s.candidates_culled + s.candidates_off_screen;
    assert_eq!(all(&st), all(&st_off));
    let (whole, st_whole) = Frame::new(CpuBackend::default().with_strata(false)).render(&mesh, &scene).unwrap();
    assert!(
        st.candidates * 3 < st_whole.candidates,
        "the trees skip the hidden parts of deep cells: {} candidates vs {} drawing cells whole",
        st.candidates,
        st_whole.candidates
    );
    let (reference, _) = pbvr_core::raycast::render(&mesh, &scene).unwrap();
    windows_agree(&pic, &reference, level, ensembles, 1.0, "stratified vs ray caster");
    windows_agree(&whole, &reference, level, ensembles, 1.0, "whole cells vs ray caster");
    windows_agree(&pic, &whole, level, ensembles, 2f64.sqrt(), "stratified vs whole cells");
}

/// On the shared scenes in physical mode (reduced size), drawing deep entries as stratified
/// trees changes the picture only by noise of the same density: window means agree with the
/// whole-entry draw (the GPU's) within the noise of two particle pictures.
#[test]
fn stratified_draw_matches_the_whole_draw_on_the_shared_scenes() {
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes");
    for name in ["rfa.json", "fighter.json"] {
        let mut scene = Scene::load(&shared.join(name)).expect("shared scene");
        let c = scene.camera;
        scene.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 120, 80).unwrap();
        scene.pbvr.mode = Some(Mode::Physical);
        scene.pbvr.ensembles = 8;
        let level = scene.pbvr.subpixel_level;
        let mesh = pbvr_core::load(scene.mesh_path().unwrap()).unwrap().mesh;
        let (a, _) = Frame::new(CpuBackend::default()).render(&mesh, &scene).unwrap();
        let (b, _) = Frame::new(CpuBackend::default().with_strata(false)).render(&mesh, &scene).unwrap();
        windows_agree(&a, &b, level, 8, 2f64.sqrt(), name);
    }
}

/// Occlusion culling skips only particles that could not win: the picture is the same bit for
/// bit with it off, from outside and inside, opaque and translucent, one and four layers, the
/// atomic and the binned splat, physical and paper mode (that it culls in an opaque view is
/// `opaque_view_of_deep_cells_agrees_with_the_ray_caster`'s part).
#[test]
fn occlusion_culling_changes_no_picture() {
    let views = [
        (DVec3::new(3.0, -2.5, 2.0), DVec3::ZERO, 35.0),
        (DVec3::new(0.1, -0.2, 0.05), DVec3::new(0.6, 0.7, 0.3), 70.0),
    ];
    for (position, focal, angle) in views {
        for opacity in [0.95, 0.3] {
            for (mode, layers, kind) in [
                (Mode::Physical, 1, SplatKind::Atomic),
                (Mode::Physical, 1, SplatKind::Binned),
                (Mode::Physical, 4, SplatKind::Atomic),
                (Mode::Paper, 1, SplatKind::Atomic),
                (Mode::Paper, 3, SplatKind::Atomic),
            ] {
                let pb = PbvrSettings {
                    subpixel_level: 2,
                    mode: Some(mode),
                    particles: (mode == Mode::Paper).then_some(400_000),
                    layers,
                    seed: 9,
                    ..Default::default()
                };
                let (mesh, scene) = gaussians_inside(position, focal, angle, opacity, pb);
                let (on, st_on) = Frame::new(CpuBackend::new(kind)).render(&mesh, &scene).unwrap();
                let (off, st_off) =
                    Frame::new(CpuBackend::new(kind).with_occlusion(false)).render(&mesh, &scene).unwrap();
                let what = format!("{position} a={opacity} {mode:?} K={layers} {kind:?}");
                assert_eq!(st_off.candidates_culled, 0, "{what}");
                assert!(on.pixels == off.pixels, "{what}: culling changed the picture");
                // Every candidate is generated, culled, or (deep entries) skipped off screen once;
                // culling can only move candidates from generated to culled.
                let all = |s: &pbvr_core::RenderStats| s.candidates + s.candidates_culled + s.candidates_off_screen;
                assert_eq!(all(&st_on), all(&st_off), "{what}");
                assert!(st_on.candidates_off_screen <= st_off.candidates_off_screen, "{what}");
            }
        }
    }
}

/// An opaque block filling the view, seen obliquely (its front at many depths), drawn in ten
/// depth buckets: every tile is covered before the last few, which then lie behind the farthest
/// covered depth and are skipped whole. The picture is the same bit for bit with culling off
/// (nearest-only and two layers, both splats), and most candidates are culled. (That a skipped
/// bucket holds only hidden entries is `sample::tests::a_bucket_behind_covered_tiles_is_hidden_
/// entry_by_entry`.)
#[test]
fn a_covered_view_skips_what_lies_behind_and_changes_no_picture() {
    let mesh = block_with(Block { dims: [8, 8, 8], lo: [-1.0; 3], hi: [1.0; 3] }, |p| 0.5 + 0.25 * p[0] - 0.2 * p[1]);
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.2, 0.9]), (0.5, [0.9, 0.9, 0.9]), (1.0, [0.9, 0.1, 0.1])],
        vec![(0.0, 0.95), (1.0, 0.95)],
        0.3,
    )
    .unwrap();
    let cam = Camera::new(
        DVec3::new(-1.3, -1.5, 1.2),
        DVec3::new(-0.6, -0.6, 0.5),
        DVec3::Z,
        Projection::Perspective { view_angle: 30.0 },
        160,
        120,
    )
    .unwrap();
    for (layers, kind) in [(1, SplatKind::Atomic), (1, SplatKind::Binned), (2, SplatKind::Atomic)] {
        let pb = PbvrSettings {
            subpixel_level: 3,
            ensembles: 1,
            layers,
            seed: 6,
            mode: Some(Mode::Physical),
            ..Default::default()
        };
        let scene = scene(cam, tf.clone(), pb);
        let (on, st_on) = Frame::new(CpuBackend::new(kind)).render(&mesh, &scene).unwrap();
        let (off, st_off) = Frame::new(CpuBackend::new(kind).with_occlusion(false)).render(&mesh, &scene).unwrap();
        let what = format!("K={layers} {kind:?}");
        assert!(on.pixels == off.pixels, "{what}: culling changed the picture");
        assert!(
            st_on.candidates_culled > 4 * st_on.candidates,
            "{what}: most of the opaque block is culled: {st_on:?}"
        );
        let all = |s: &pbvr_core::RenderStats| s.candidates + s.candidates_culled + s.candidates_off_screen;
        assert_eq!(all(&st_on), all(&st_off), "{what}");
    }
}

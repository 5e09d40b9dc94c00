//! Shading (the scene's `shading` block) against independent computations:
//! - a linear field s = a·x + b·y + c·z has one normal everywhere, so the shaded picture is
//!   the unshaded one times the closed-form factor ambient + diffuse·(n·l)⁺ plus the
//!   specular term times the pixel's opacity (a white-map render), per pixel, for a
//!   headlight and oblique lights, one- and two-sided, smooth and flat normals alike;
//! - moving the light is a recolour (no new particles), and kept particles carry normals;
//! - physical mode converges to the shaded ray caster as closely as unshaded (rfa_small and a
//!   generated mesh of Gaussian blobs).

mod common;
use common::{block_with, scene};
use glam::DVec3;
use pbvr_core::backend::CpuBackend;
use pbvr_core::generate::Block;
use pbvr_core::scene::shading::{Light, NormalsKind, Shading};
use pbvr_core::{raycast, render, Camera, Frame, Mesh, Mode, PbvrSettings, Picture, Projection, Scene};
use pbvr_core::{RenderOptions, TransferFunction};
use std::path::Path;

/// The field's gradient (a, b, c).
const GRAD: [f64; 3] = [-0.6, 0.3, -0.45];

fn linear_scene(projection: Projection) -> (Mesh, Scene) {
    let m = block_with(Block { dims: [6, 6, 6], lo: [-1.0; 3], hi: [1.0; 3] }, |p| {
        GRAD[0] * p[0] + GRAD[1] * p[1] + GRAD[2] * p[2]
    });
    let r = [-1.4, 1.4];
    let tf = TransferFunction::new(
        r,
        vec![(r[0], [0.2, 0.5, 0.9]), (0.0, [0.5, 0.8, 0.3]), (r[1], [0.9, 0.4, 0.1])],
        vec![(r[0], 0.25), (r[1], 0.25)],
        0.5,
    )
    .unwrap();
    let cam = Camera::new(DVec3::new(3.0, 2.2, 1.6), DVec3::ZERO, DVec3::Z, projection, 64, 48).unwrap();
    let p = PbvrSettings { particles: Some(200_000), subpixel_level: 3, ..Default::default() };
    (m, scene(cam, tf, p))
}

/// Eye-space `d` (x right, y up, z towards the viewer) in world space, computed from the
/// camera's definition (not pbvr's frame).
fn eye_to_world(c: &Camera, d: [f64; 3]) -> DVec3 {
    let f = (c.focal_point - c.position).normalize();
    let right = f.cross(c.view_up).normalize();
    let up = right.cross(f);
    right * d[0] + up * d[1] - f * d[2]
}

/// The closed-form factors (diffuse, specular) of a constant normal for an orthographic
/// camera (v towards the camera everywhere).
fn factors(c: &Camera, sh: &Shading) -> (f64, f64) {
    let n = -DVec3::from(GRAD).normalize();
    let from = match sh.light {
        Light::Headlight => [0.0, 0.0, -1.0],
        Light::Direction(d) => d,
    };
    let l = -eye_to_world(c, from).normalize();
    let v = (c.position - c.focal_point).normalize();
    let h = (l + v).normalize();
    let (nl, nh) = (n.dot(l), n.dot(h));
    let (nl, nh) = if sh.two_sided {
        (nl.abs(), nh.abs())
    } else if nl > 0.0 {
        (nl, nh.max(0.0))
    } else {
        (0.0, 0.0)
    };
    (sh.ambient + sh.diffuse * nl, sh.specular * nh.powf(sh.specular_power))
}

fn white(tf: &TransferFunction) -> TransferFunction {
    let r = tf.range;
    TransferFunction::new(r, vec![(r[0], [1.0; 3]), (r[1], [1.0; 3])], tf.opacity_points.clone(), tf.unit_distance)
        .unwrap()
}

/// Largest channel difference between `got` and `want(plain, alpha)` per pixel.
fn worst(got: &Picture, plain: &Picture, alpha: &Picture, want: impl Fn(f32, f32) -> f32) -> f32 {
    let mut w = 0.0f32;
    for ((g, p), a) in got.pixels.iter().zip(&plain.pixels).zip(&alpha.pixels) {
        for k in 0..3 {
            w = w.max((g[k] - want(p[k], a[k]).clamp(0.0, 1.0)).abs());
        }
    }
    w
}

#[test]
fn a_linear_field_is_lit_by_the_closed_form() {
    let (mesh, base) = linear_scene(Projection::Orthographic { parallel_scale: 1.6 });
    let opts = RenderOptions::default();
    let plain = render(&mesh, &base, &opts).unwrap().0;
    let mut w = base.clone();
    w.transfer_function = white(&base.transfer_function);
    let alpha = render(&mesh, &w, &opts).unwrap().0;
    assert!(alpha.pixels.iter().filter(|p| p[0] > 0.2).count() > 1000, "the block covers the picture");
    let (mut seen_ambient_only, mut seen_highlight) = (false, false);
    // A light whose highlight faces the camera: towards it is l = 2(n·v)n − v, the mirror of v.
    let c = &base.camera;
    let n = -DVec3::from(GRAD).normalize();
    let v = (c.position - c.focal_point).normalize();
    let from = -(2.0 * n.dot(v) * n - v);
    let f = (c.focal_point - c.position).normalize();
    let right = f.cross(c.view_up).normalize();
    let up = right.cross(f);
    let mirror = Light::Direction([from.dot(right), from.dot(up), -from.dot(f)]);
    for light in [Light::Headlight, Light::Direction([0.5, 0.3, -0.8]), Light::Direction([-0.7, -0.2, 0.6]), mirror] {
        for two_sided in [false, true] {
            for specular in [0.0, 0.2] {
                for normals in [NormalsKind::Smooth, NormalsKind::Flat] {
                    let sh = Shading { enabled: true, light, two_sided, specular, normals, ..Shading::default() };
                    let mut s = base.clone();
                    s.shading = sh;
                    let got = render(&mesh, &s, &opts).unwrap().0;
                    let (d, sp) = factors(&s.camera, &sh);
                    seen_ambient_only |= d == sh.ambient;
                    seen_highlight |= !two_sided && d > 0.4 && sp > 0.15;
                    let e = worst(&got, &plain, &alpha, |p, a| p * d as f32 + sp as f32 * a);
                    eprintln!("{light:?} two-sided {two_sided} specular {specular} {normals:?}: {:.2}/255", e * 255.0);
                    assert!(
                        e <= 2.0 / 255.0,
                        "{light:?} two-sided {two_sided} specular {specular} {normals:?}: {:.2}/255 off the closed form \
                         (factors {d:.4}, {sp:.4})",
                        e * 255.0
                    );
                }
            }
        }
    }
    assert!(seen_ambient_only, "one light lies behind the normal (one-sided: ambient only)");
    assert!(seen_highlight, "one light faces the normal with its highlight towards the camera");
}

/// For a perspective camera the diffuse factor is the same everywhere (the specular one is
/// not: v changes across the picture), so with specular 0 the closed form holds per pixel.
#[test]
fn a_perspective_view_of_a_linear_field_without_specular() {
    let (mesh, base) = linear_scene(Projection::Perspective { view_angle: 40.0 });
    let opts = RenderOptions::default();
    let plain = render(&mesh, &base, &opts).unwrap().0;
    for light in [Light::Headlight, Light::Direction([0.3, -0.6, -0.7])] {
        let sh = Shading { enabled: true, light, specular: 0.0, two_sided: false, ..Shading::default() };
        let mut s = base.clone();
        s.shading = sh;
        let got = render(&mesh, &s, &opts).unwrap().0;
        let (d, _) = factors(&s.camera, &sh);
        let e = worst(&got, &plain, &plain, |p, _| p * d as f32);
        assert!(e <= 2.0 / 255.0, "{light:?}: {:.2}/255 off the closed form", e * 255.0);
    }
}

/// Moving the light or changing the coefficients re-resolves the last particles: the recolour
/// equals a fresh render bit for bit; kept particles (paper mode's records) carry normals, so
/// frames placed from them equal generated ones.
#[test]
fn the_light_is_a_recolour_and_kept_particles_carry_normals() {
    let (mesh, mut base) = linear_scene(Projection::Perspective { view_angle: 40.0 });
    base.shading = Shading::on();
    let mut f = Frame::new(CpuBackend::default());
    f.render(&mesh, &base).unwrap();
    let mut moved = base.clone();
    moved.shading.light = Light::Direction([0.2, 0.9, -0.4]);
    moved.shading.specular = 0.6;
    let mut again = Picture::filled(1, 1, [0.0; 3]);
    f.recolor_into(&mesh, &moved, &mut again).unwrap();
    let fresh = render(&mesh, &moved, &RenderOptions::default()).unwrap().0;
    assert!(again.pixels == fresh.pixels, "a recolour with a moved light is the fresh picture");
    let mut flat = base.clone();
    flat.shading.normals = NormalsKind::Flat;
    assert!(f.recolor_into(&mesh, &flat, &mut again).is_err(), "other normals need new particles");

    // On a field whose smooth and flat normals differ (records of one must not serve the other).
    let (mesh, mut base) = common::gaussians_scene(PbvrSettings { particles: Some(300_000), ..Default::default() });
    base.shading = Shading::on();
    let mut kept = Frame::new(CpuBackend::default());
    kept.reuse_paper_plan = true;
    let mut generated = Frame::new(CpuBackend::default().with_kept_particles(false));
    generated.reuse_paper_plan = true;
    for (k, normals) in
        [NormalsKind::Smooth, NormalsKind::Smooth, NormalsKind::Flat, NormalsKind::Smooth].iter().enumerate()
    {
        let mut s = base.clone();
        s.shading.normals = *normals;
        s.camera = pbvr_core::bench::rotate(&base.camera, 30.0 * k as f64).unwrap();
        let (a, _) = kept.render(&mesh, &s).unwrap();
        let (b, _) = generated.render(&mesh, &s).unwrap();
        assert!(a.pixels == b.pixels, "frame {k} ({normals:?}): kept particles differ from generated ones");
    }
    assert!(kept.backend().kept_bytes() > 0, "the kept path was not taken");
}

fn psnr(a: &Picture, b: &Picture) -> f64 {
    let rgb8 = |p: &Picture| pbvr_core::compare::Rgb8 { width: p.width, height: p.height, data: p.to_rgb8() };
    pbvr_core::compare::compare(&rgb8(a), &rgb8(b)).unwrap().psnr
}

/// PSNR of physical mode at 16 ensembles against the ray caster, unshaded and shaded.
fn converge(mesh: &Mesh, s: &Scene) -> (f64, f64) {
    let mut out = [0.0; 2];
    for (i, on) in [false, true].into_iter().enumerate() {
        let mut t = s.clone();
        t.pbvr.mode = Some(Mode::Physical);
        t.pbvr.particles = None;
        t.pbvr.ensembles = 16;
        t.shading.enabled = on;
        let reference = raycast::render(mesh, &t).unwrap().0;
        let pic = render(mesh, &t, &RenderOptions::default()).unwrap().0;
        out[i] = psnr(&pic, &reference);
    }
    (out[0], out[1])
}

#[test]
fn physical_mode_converges_to_the_shaded_ray_caster() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes/rfa_small.json");
    let mut s = Scene::load(&dir).unwrap();
    let mesh = pbvr_core::load(s.mesh_path().unwrap()).unwrap().mesh;
    let c = s.camera;
    s.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 120, 80).unwrap();
    s.shading = Shading { specular: 0.4, light: Light::Direction([0.4, 0.4, -0.8]), ..Shading::on() };
    let (plain, shaded) = converge(&mesh, &s);
    eprintln!("rfa_small 120x80, 16 ensembles: unshaded {plain:.2} dB, shaded {shaded:.2} dB");
    assert!(shaded > plain - 2.0, "shaded {shaded:.2} dB against unshaded {plain:.2} dB");
    // The comparison sees the lighting: against a reference lit from elsewhere it falls.
    let mut t = s.clone();
    t.pbvr.mode = Some(Mode::Physical);
    t.pbvr.particles = None;
    t.pbvr.ensembles = 16;
    let pic = render(&mesh, &t, &RenderOptions::default()).unwrap().0;
    t.shading.light = Light::Direction([-0.4, -0.4, -0.8]);
    let elsewhere = psnr(&pic, &raycast::render(&mesh, &t).unwrap().0);
    eprintln!("against a reference lit from elsewhere: {elsewhere:.2} dB");
    assert!(elsewhere < shaded - 3.0, "{elsewhere:.2} dB against another light, {shaded:.2} dB against its own");

    let (mesh, mut g) = common::gaussians_scene(PbvrSettings::default());
    let c = g.camera;
    g.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 96, 64).unwrap();
    for normals in [NormalsKind::Smooth, NormalsKind::Flat] {
        g.shading = Shading { normals, two_sided: false, ..Shading::on() };
        let (plain, shaded) = converge(&mesh, &g);
        eprintln!("gaussians 96x64 {normals:?}, 16 ensembles: unshaded {plain:.2} dB, shaded {shaded:.2} dB");
        assert!(shaded > plain - 2.0, "{normals:?}: shaded {shaded:.2} dB against unshaded {plain:.2} dB");
    }
}

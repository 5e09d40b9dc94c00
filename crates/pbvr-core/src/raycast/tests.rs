//! Closed-form and brute-force checks of the reference renderer.

use super::*;
use crate::generate::Block;
use crate::mesh::Field;
use std::path::Path;

fn scene(camera: &str, w: u32, h: u32, bg: [f64; 3], tf: &str) -> Scene {
    let text = format!(
        r#"{{"mesh": "none.vtu", "field": "f", "camera": {camera},
        "image": {{"width": {w}, "height": {h}, "background": [{}, {}, {}]}},
        "transfer_function": {tf}}}"#,
        bg[0], bg[1], bg[2]
    );
    Scene::parse(&text, Path::new(".")).unwrap()
}

const CONST_TF: &str = r#"{"range": [0, 1], "rgb_points": [0, 0.2, 0.6, 0.9, 1, 0.2, 0.6, 0.9],
    "opacity_points": [0, 0.3, 1, 0.3], "unit_distance": 0.5}"#;
const BG: [f64; 3] = [0.1, 0.3, 0.05];

fn tau_const() -> f64 {
    -(0.7f64).ln() / 0.5
}

fn slab_color(len: f64) -> [f64; 3] {
    let t = (-tau_const() * len).exp();
    let c = [0.2, 0.6, 0.9];
    [0, 1, 2].map(|k| c[k] * (1.0 - t) + t * BG[k])
}

/// A block with a constant field `f` = 0.5.
fn const_block(dims: [usize; 3], lo: [f64; 3], hi: [f64; 3]) -> Mesh {
    let m = Block { dims, lo, hi }.build(&["linear"]).unwrap();
    let f = Field::from_f64("f", Location::Point, 1, &vec![0.5; m.points.len()]);
    Mesh::new(m.points, m.tets, vec![f]).unwrap()
}

/// Joins meshes (no shared points).
fn union(parts: &[Mesh]) -> Mesh {
    let (mut pts, mut tets, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for m in parts {
        let off = pts.len() as u32;
        pts.extend_from_slice(&m.points);
        tets.extend(m.tets.iter().map(|t| t.map(|v| v + off)));
        vals.extend(m.fields[0].values.iter().map(|&v| v as f64));
    }
    let f = Field::from_f64("f", Location::Point, 1, &vals);
    Mesh::new(pts, tets, vec![f]).unwrap()
}

fn close(a: [f32; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] as f64 - b[k]).abs() <= tol)
}

#[test]
fn homogeneous_slab_head_on_and_oblique() {
    // slab 0 <= z <= 0.8, wide enough that every ray below crosses its full thickness
    let d = 0.8;
    let mesh = const_block([3, 3, 2], [-50.0, -50.0, 0.0], [50.0, 50.0, d]);
    let ortho =
        r#"{"position": [0.3, 0.2, 5], "focal_point": [0.3, 0.2, 0], "view_up": [0, 1, 0], "parallel_scale": 2}"#;
    let (pic, st) = render(&mesh, &scene(ortho, 7, 5, BG, CONST_TF)).unwrap();
    assert_eq!(st.step_cap_hits, 0);
    for p in &pic.pixels {
        assert!(close(*p, slab_color(d), 1e-6), "{p:?} vs {:?}", slab_color(d));
    }
    // perspective, oblique: the corner pixel's ray crosses d / |cos|
    let persp = r#"{"position": [0.3, 0.2, 3], "focal_point": [1.3, 0.9, 0], "view_up": [0, 1, 0], "view_angle": 60}"#;
    let sc = scene(persp, 40, 30, BG, CONST_TF);
    let (pic, _) = render(&mesh, &sc).unwrap();
    for &(i, j) in &[(0u32, 0u32), (39, 29), (0, 29), (17, 11)] {
        let (_, dir) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
        let len = d / dir.z.abs();
        assert!(
            close(pic.at(i, j), slab_color(len), 1e-6),
            "pixel {i},{j}: {:?} vs {:?}",
            pic.at(i, j),
            slab_color(len)
        );
    }
}

#[test]
fn rays_through_vertices_and_along_edges_do_not_leak() {
    let mesh = const_block([4, 4, 4], [0.0; 3], [4.0; 3]);
    // pixel centres land exactly on grid vertices x, y in {0..4}
    let ortho = r#"{"position": [2, 2, 9], "focal_point": [2, 2, 0], "view_up": [0, 1, 0], "parallel_scale": 2.5}"#;
    let (pic, st) = render(&mesh, &scene(ortho, 5, 5, BG, CONST_TF)).unwrap();
    assert_eq!(st.step_cap_hits, 0);
    for j in 1..4 {
        for i in 1..4 {
            assert!(close(pic.at(i, j), slab_color(4.0), 1e-6), "{i},{j}: {:?}", pic.at(i, j));
        }
    }
    // the centre ray runs along the cubes' main diagonals, edges of every Kuhn tetrahedron
    let diag = r#"{"position": [-3, -3, -3], "focal_point": [2, 2, 2], "view_up": [0, 0, 1], "parallel_scale": 1}"#;
    let (pic, st) = render(&mesh, &scene(diag, 5, 5, BG, CONST_TF)).unwrap();
    assert_eq!(st.step_cap_hits, 0);
    let len = 4.0 * 3f64.sqrt();
    assert!(close(pic.at(2, 2), slab_color(len), 1e-5), "{:?} vs {:?}", pic.at(2, 2), slab_color(len));
}

#[test]
fn gap_between_two_blocks_multiplies_transmittance() {
    let a = const_block([2, 2, 1], [-5.0, -5.0, 0.0], [5.0, 5.0, 0.3]);
    let b = const_block([2, 2, 3], [-5.0, -5.0, 1.0], [5.0, 5.0, 1.5]);
    let mesh = union(&[a, b]);
    let ortho =
        r#"{"position": [0.1, 0.2, 5], "focal_point": [0.1, 0.2, 0], "view_up": [0, 1, 0], "parallel_scale": 1}"#;
    let (pic, st) = render(&mesh, &scene(ortho, 6, 4, BG, CONST_TF)).unwrap();
    let want = slab_color(0.8);
    for p in &pic.pixels {
        assert!(close(*p, want, 1e-6), "{p:?} vs {want:?}");
    }
    assert_eq!(st.entries, 24 * 2);
}

#[test]
fn non_convex_mesh_rays_leave_and_reenter() {
    // U shape: 3 x 2 x 1 unit cubes with the middle top cube (1, 1, 0) removed
    let m = Block { dims: [3, 2, 1], lo: [0.0; 3], hi: [3.0, 2.0, 1.0] }.build(&["linear"]).unwrap();
    let cube = 1 + 3; // i + nx * j
    let tets: Vec<[u32; 4]> = m.tets.iter().enumerate().filter(|(t, _)| t / 6 != cube).map(|(_, t)| t).collect();
    let f = Field::from_f64("f", Location::Point, 1, &vec![0.5; m.points.len()]);
    let mesh = Mesh::new(m.points, tets, vec![f]).unwrap();
    let ortho = r#"{"position": [-4, 1.03, 0.47], "focal_point": [0, 1.03, 0.47], "view_up": [0, 0, 1], "parallel_scale": 1.3}"#;
    let sc = scene(ortho, 13, 9, BG, CONST_TF);
    let (pic, _) = render(&mesh, &sc).unwrap();
    let mut checked = 0;
    for j in 0..9 {
        for i in 0..13 {
            let (o, _) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
            let (y, z) = (o.y, o.z);
            let len = if !(0.0..=1.0).contains(&z) || !(0.0..=2.0).contains(&y) {
                0.0
            } else if y < 1.0 {
                3.0
            } else {
                2.0
            };
            if (y - 1.0).abs() < 1e-3
                || y.abs() < 1e-3
                || (y - 2.0).abs() < 1e-3
                || z.abs() < 1e-3
                || (z - 1.0).abs() < 1e-3
            {
                continue;
            }
            let want = if len == 0.0 { BG } else { slab_color(len) };
            assert!(close(pic.at(i, j), want, 1e-6), "{i},{j} y={y} z={z}: {:?} vs {want:?}", pic.at(i, j));
            checked += 1;
        }
    }
    assert!(checked > 60);
}

/// Brute force along one ray through a single tetrahedron: fine midpoint steps,
/// scalar from barycentric coordinates, colour and extinction straight from the
/// transfer function.
fn brute_tet(mesh: &Mesh, sc: &Scene, o: DVec3, d: DVec3) -> [f64; 3] {
    let v = mesh.tets.get(0).map(|i| DVec3::from(mesh.point(i)));
    let vals = mesh.tets.get(0).map(|i| mesh.fields[0].values[i as usize] as f64);
    let m = glam::DMat3::from_cols(v[1] - v[0], v[2] - v[0], v[3] - v[0]).inverse();
    let tf = &sc.transfer_function;
    let (n, t_max) = (400_000, 20.0);
    let h = t_max / n as f64;
    let (mut c, mut depth) = ([0.0; 3], 0.0f64);
    for i in 0..n {
        let p = o + d * ((i as f64 + 0.5) * h);
        let l = m * (p - v[0]);
        let l0 = 1.0 - l.x - l.y - l.z;
        if l0 < 0.0 || l.x < 0.0 || l.y < 0.0 || l.z < 0.0 {
            continue;
        }
        let s = l0 * vals[0] + l.x * vals[1] + l.y * vals[2] + l.z * vals[3];
        let tau = tf.extinction(s);
        let col = tf.color(s);
        let w = (-depth).exp() * -(-tau * h).exp_m1();
        for k in 0..3 {
            c[k] += col[k] * w;
        }
        depth += tau * h;
    }
    let t = (-depth).exp();
    [0, 1, 2].map(|k| c[k] + t * sc.background[k])
}

#[test]
fn linear_ramp_through_one_tetrahedron() {
    let points = vec![[0.0, 0.0, 0.0], [3.0, 0.2, 0.1], [0.4, 2.5, -0.3], [0.2, 0.3, 2.8]];
    let f = Field::from_f64("f", Location::Point, 1, &[0.0, 10.0, 4.0, 7.0]);
    let mesh = Mesh::new(points, vec![[0, 1, 2, 3]], vec![f]).unwrap();
    let tf = r#"{"range": [0, 10], "rgb_points": [0, 0, 0, 1, 3, 0, 1, 0, 10, 1, 0.2, 0],
        "opacity_points": [0, 0.05, 2, 0.6, 5, 0.0, 8, 0.9, 10, 0.4], "unit_distance": 0.7}"#;
    let cam = r#"{"position": [4, -5, 3], "focal_point": [0.9, 0.7, 0.6], "view_up": [0, 0, 1], "view_angle": 35}"#;
    let sc = scene(cam, 9, 7, BG, tf);
    let (pic, st) = render(&mesh, &sc).unwrap();
    assert!(st.rays_hit > 10, "{st:?}");
    let mut worst: f64 = 0.0;
    for j in 0..7 {
        for i in 0..9 {
            let (o, d) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
            let want = brute_tet(&mesh, &sc, o, d);
            for k in 0..3 {
                worst = worst.max((pic.at(i, j)[k] as f64 - want[k]).abs());
            }
        }
    }
    eprintln!("tet worst {worst:e}");
    // the brute force is accurate to ~1e-5 (midpoint on a 5e-5 step, edges of the tetrahedron)
    assert!(worst < 5e-5, "worst {worst:e}");
}

#[test]
fn nonfinite_values_refused_or_transparent() {
    let mut mesh = const_block([2, 2, 2], [0.0; 3], [1.0; 3]);
    let mut vals: Vec<f64> = mesh.fields[0].values.iter().map(|&v| v as f64).collect();
    vals[0] = f64::NAN;
    mesh.fields[0] = Field::from_f64("f", Location::Point, 1, &vals);
    let cam = r#"{"position": [0.5, 0.5, 4], "focal_point": [0.5, 0.5, 0], "view_up": [0, 1, 0], "parallel_scale": 1}"#;
    let mut sc = scene(cam, 4, 4, BG, CONST_TF);
    let e = render(&mesh, &sc).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
    sc.pbvr.nonfinite_transparent = true;
    let (pic, _) = render(&mesh, &sc).unwrap();
    assert!(pic.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
}

/// Length of the ray `o + t d`, t ≥ 0, inside the box [lo, hi] (slabs, exact in f64).
fn in_box(o: DVec3, d: DVec3, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k] == 0.0 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return 0.0;
            }
            continue;
        }
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t1 - t0).max(0.0)
}

/// A homogeneous block seen from inside: every pixel is the closed form of the ray's length from
/// the eye to the block's surface, for a perspective eye strictly inside a cell, on a grid vertex
/// (24 cells around it: the direction picks one per ray), on a cell face, and for an orthographic
/// camera whose image plane cuts the block (rays walked from behind the plane). No near cut.
#[test]
fn camera_inside_a_block_integrates_from_the_eye() {
    let (lo, hi) = ([-1.0; 3], [1.0; 3]);
    let mesh = const_block([4, 4, 4], lo, hi);
    let cams = [
        (
            r#"{"position": [0.13, -0.21, 0.37], "focal_point": [0.6, 0.9, -0.4], "view_up": [0, 0, 1], "view_angle": 70}"#,
            true,
        ),
        (r#"{"position": [0, 0, 0], "focal_point": [0.3, 1, 0.2], "view_up": [0, 0, 1], "view_angle": 80}"#, true),
        (
            r#"{"position": [0.5, 0.1, 0.33], "focal_point": [-1, 0.4, 0.1], "view_up": [0, 0, 1], "view_angle": 60}"#,
            true,
        ),
        (
            r#"{"position": [0.1, 0.2, 0.3], "focal_point": [0.4, 1.3, 0.1], "view_up": [0, 0, 1], "parallel_scale": 1.4}"#,
            false,
        ),
    ];
    for (cam, perspective) in cams {
        let sc = scene(cam, 24, 18, BG, CONST_TF);
        let (pic, st) = render(&mesh, &sc).unwrap();
        assert_eq!((st.step_cap_hits, st.near_cut_dropped), (0, 0), "{cam}");
        if perspective {
            assert!(st.eye_cells >= 1 && st.rays_from_eye == 24 * 18, "{cam}: {st:?}");
        } else {
            assert!(st.rays_from_behind == 24 * 18 && st.steps_behind > 0, "{cam}: {st:?}");
        }
        let mut worst: f64 = 0.0;
        for j in 0..18 {
            for i in 0..24 {
                let (o, d) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
                let want = slab_color(in_box(o, d, lo, hi));
                worst = worst.max((0..3).map(|k| (pic.at(i, j)[k] as f64 - want[k]).abs()).fold(0.0, f64::max));
            }
        }
        assert!(worst < 1e-6, "{cam}: worst {worst:e}");
    }
    // The near cut, when asked for, still drops the cells before its plane.
    let opts = Options { near_cut: 0.35, ..Default::default() };
    let sc = scene(cams[0].0, 8, 8, BG, CONST_TF);
    let (_, st) = render_with(&mesh, &sc, &opts, &|_| {}).unwrap();
    assert!(st.near_cut_dropped > 0 && st.tetrahedra + st.near_cut_dropped == mesh.tets.len() && st.eye_cells == 0);
}

/// A block with a hollow inside (its middle 2 × 2 × 2 cubes removed), the camera in the hollow:
/// the rays start at the hollow's walls (no cell holds the eye) and cross the shell, whose length
/// is the block's minus the hollow's; an orthographic view through the hollow leaves it and
/// re-enters the shell behind as well as in front of the image plane.
#[test]
fn camera_in_a_hole_sees_the_shell() {
    let (lo, hi) = ([-2.0; 3], [2.0; 3]);
    let m = Block { dims: [4, 4, 4], lo, hi }.build(&["linear"]).unwrap();
    let hollow = |c: usize| {
        let (i, j, k) = (c % 4, (c / 4) % 4, c / 16);
        (1..3).contains(&i) && (1..3).contains(&j) && (1..3).contains(&k)
    };
    let tets: Vec<[u32; 4]> = m.tets.iter().enumerate().filter(|(t, _)| !hollow(t / 6)).map(|(_, t)| t).collect();
    assert_eq!(tets.len(), (64 - 8) * 6);
    let f = Field::from_f64("f", Location::Point, 1, &vec![0.5; m.points.len()]);
    let mesh = Mesh::new(m.points, tets, vec![f]).unwrap();
    let (hlo, hhi) = ([-1.0; 3], [1.0; 3]);
    let cams = [
        (r#"{"position": [0.2, -0.3, 0.1], "focal_point": [1, 2, 0.5], "view_up": [0, 0, 1], "view_angle": 90}"#, true),
        (
            r#"{"position": [0.2, -0.3, 0.1], "focal_point": [1, 2, 0.5], "view_up": [0, 0, 1], "parallel_scale": 2.5}"#,
            false,
        ),
    ];
    for (cam, perspective) in cams {
        let sc = scene(cam, 30, 20, BG, CONST_TF);
        let (pic, st) = render(&mesh, &sc).unwrap();
        assert_eq!(st.step_cap_hits, 0);
        assert_eq!(st.eye_cells, 0, "the eye is in the hole");
        let mut checked = 0;
        for j in 0..20 {
            for i in 0..30 {
                let (o, d) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
                // Solid = block minus hollow; along a line both are intervals.
                let len = in_box(o, d, lo, hi) - in_box(o, d, hlo, hhi);
                let want = slab_color(len);
                let err = (0..3).map(|k| (pic.at(i, j)[k] as f64 - want[k]).abs()).fold(0.0, f64::max);
                assert!(err < 1e-6, "{cam} ({i},{j}): {:?} vs {want:?}", pic.at(i, j));
                checked += 1;
            }
        }
        assert_eq!(checked, 600, "{perspective}");
    }
}

/// A scalar linear across many tetrahedra (s = x + 2y + 3z on a tetrahedralized
/// block) under constant opacity and a colour ramp: closed form per ray. A
/// per-cell constant integrator (VTK's homogeneous one, which holds each cell at
/// its entry scalar) misses this by ~5 levels; see docs/raycast.md.
#[test]
fn colour_ramp_across_many_cells_is_closed_form() {
    let m = Block { dims: [7, 6, 5], lo: [-1.0; 3], hi: [1.0; 3] }.build(&["linear"]).unwrap();
    let vals: Vec<f64> = m.points.iter().map(|p| p[0] as f64 + 2.0 * p[1] as f64 + 3.0 * p[2] as f64).collect();
    let mesh = Mesh::new(m.points, m.tets, vec![Field::from_f64("f", Location::Point, 1, &vals)]).unwrap();
    let (c0, c1) = ([0.0, 0.2, 1.0], [1.0, 0.8, 0.0]);
    let tf = r#"{"range": [-6, 6], "rgb_points": [-6, 0.0, 0.2, 1.0, 6, 1.0, 0.8, 0.0],
        "opacity_points": [-6, 0.3, 6, 0.3], "unit_distance": 1.0}"#;
    let cam = r#"{"position": [0, 0, 10], "focal_point": [0, 0, 0], "view_up": [0, 1, 0], "parallel_scale": 1.3}"#;
    let (w, h) = (24, 16);
    let sc = scene(cam, w, h, BG, tf);
    let (pic, _) = render(&mesh, &sc).unwrap();
    let tau = -(0.7f64).ln();
    let len = 2.0;
    let mut checked = 0;
    for j in 0..h {
        for i in 0..w {
            let (o, _) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
            if o.x.abs() > 0.95 || o.y.abs() > 0.95 {
                continue;
            }
            // front (z = 1) to back (z = -1): colour linear in depth t
            let col = |s: f64| [0, 1, 2].map(|k| c0[k] + (c1[k] - c0[k]) * (s + 6.0) / 12.0);
            let (cf, cb) = (col(o.x + 2.0 * o.y + 3.0), col(o.x + 2.0 * o.y - 3.0));
            let t = (-tau * len).exp();
            let want = [0, 1, 2].map(|k| {
                let g = (cb[k] - cf[k]) / len;
                cf[k] * (1.0 - t) + g * (1.0 - t * (1.0 + tau * len)) / tau + t * BG[k]
            });
            assert!(close(pic.at(i, j), want, 2e-5), "({i},{j}) {:?} vs {want:?}", pic.at(i, j));
            checked += 1;
        }
    }
    assert!(checked > 50, "{checked}");
}

/// Two blocks touching along the plane z = 0.5 with their own copies of the
/// points there (a seam, as post.vtk's duplicated points at y = 0): a ray that
/// leaves the first through a boundary face enters the second at the same t,
/// which rounding may put just below the exit t. No part of the integral may be lost.
#[test]
fn coincident_boundary_faces_at_a_seam_lose_nothing() {
    let a = const_block([5, 4, 1], [-3.0, -3.0, 0.0], [3.0, 3.0, 0.5]);
    let b = const_block([3, 5, 2], [-3.0, -3.0, 0.5], [3.0, 3.0, 1.3]);
    let mesh = union(&[a, b]);
    let persp =
        r#"{"position": [0.37, -0.21, 4.1], "focal_point": [0.1, 0.3, 0], "view_up": [0, 1, 0], "view_angle": 50}"#;
    let (w, h) = (60, 40);
    let sc = scene(persp, w, h, BG, CONST_TF);
    let (pic, st) = render(&mesh, &sc).unwrap();
    assert_eq!(st.step_cap_hits, 0);
    let (mut checked, mut bad) = (0, Vec::new());
    for j in 0..h {
        for i in 0..w {
            let (o, d) = sc.camera.ray(i as f64 + 0.5, j as f64 + 0.5);
            let inside = |z: f64| {
                let p = o + d * ((z - o.z) / d.z);
                p.x.abs() < 2.99 && p.y.abs() < 2.99
            };
            if !(inside(0.0) && inside(1.3)) {
                continue;
            }
            let want = slab_color(1.3 / d.z.abs());
            if !close(pic.at(i, j), want, 1e-6) {
                bad.push((i, j, pic.at(i, j), want));
            }
            checked += 1;
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {checked} rays lose part of the slab, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(3)]
    );
    assert!(checked > 1000, "{checked}");
}

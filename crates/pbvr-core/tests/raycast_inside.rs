//! The exact ray caster seen from inside the mesh, against an independent integration computed
//! here: along each pixel-centre ray from the eye (t = 0, docs/scene.md), the parts inside the
//! solid come from the block's and the hole's boxes in closed form, and are sampled every
//! 5·10⁻⁴ (midpoint rule, exact exponential per step); each sample is located in its cube and
//! among that cube's six Kuhn tetrahedra by barycentric coordinates, which interpolate the
//! vertex values (a nonlinear field, so the interpolant depends on the cell found), and the
//! colour and extinction come straight from the transfer function (no tables). Nothing of the
//! ray caster (adjacency, BVH, walk, piecewise integration) is used. Also physical mode's
//! particles converge to the same integration without bias as ensembles grow.

use glam::{DMat3, DVec3};
use pbvr_core::backend::CpuBackend;
use pbvr_core::generate::Block;
use pbvr_core::TransferFunction;
use pbvr_core::{Camera, Field, Frame, Location, Mesh, Mode, PbvrSettings, Picture, Projection, Scene};

/// Cubes per side of the block [-1, 1]³ (6 tetrahedra each).
const N: usize = 14;
/// The hole of [`holed`]: cubes with every index in HOLE.
const HOLE: std::ops::Range<usize> = 5..9;
/// Sampling step of the reference.
const STEP: f64 = 5e-4;

fn block() -> Block {
    Block { dims: [N; 3], lo: [-1.0; 3], hi: [1.0; 3] }
}

/// The block with the `gaussians` field (at the vertices) renamed `f`.
fn full() -> Mesh {
    let m = block().build(&["gaussians"]).unwrap();
    let f = m.fields[0].clone();
    let vals: Vec<f64> = f.values.iter().map(|&v| v as f64).collect();
    Mesh::new(m.points, m.tets, vec![Field::from_f64("f", Location::Point, 1, &vals)]).unwrap()
}

/// The block without the cubes of the hole (the same vertex values).
fn holed() -> Mesh {
    let m = full();
    let in_hole = |c: usize| [c % N, (c / N) % N, c / (N * N)].iter().all(|i| HOLE.contains(i));
    let tets: Vec<[u32; 4]> = m.tets.iter().enumerate().filter(|(t, _)| !in_hole(t / 6)).map(|(_, t)| t).collect();
    Mesh::new(m.points.clone(), tets, m.fields.clone()).unwrap()
}

/// The hole's box in world coordinates.
fn hole_box() -> ([f64; 3], [f64; 3]) {
    let w = 2.0 / N as f64;
    ([-1.0 + HOLE.start as f64 * w; 3], [-1.0 + HOLE.end as f64 * w; 3])
}

/// Opacity nowhere zero, colour ramps: the whole block is visible from inside.
fn tf() -> TransferFunction {
    TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.3, 0.9]), (0.4, [0.2, 0.8, 0.5]), (0.7, [0.95, 0.85, 0.3]), (1.0, [0.9, 0.15, 0.1])],
        vec![(0.0, 0.04), (0.3, 0.12), (0.6, 0.05), (1.0, 0.3)],
        0.1,
    )
    .unwrap()
}

fn scene(camera: Camera, pbvr: PbvrSettings) -> Scene {
    Scene {
        mesh: None,
        field: "f".into(),
        camera,
        background: [0.05, 0.05, 0.1],
        transfer_function: tf(),
        pbvr,
        derived_fields: Vec::new(),
        color_field: None,
        opacity_field: None,
        shading: Default::default(),
    }
}

/// Point location in the full block: each tetrahedron's inverse barycentric map.
struct Locate {
    mesh: Mesh,
    inv: Vec<(DVec3, DMat3)>,
}

impl Locate {
    fn new() -> Locate {
        let mesh = full();
        let inv = mesh
            .tets
            .iter()
            .map(|t| {
                let p = t.map(|v| DVec3::from(mesh.point(v)));
                (p[0], DMat3::from_cols(p[1] - p[0], p[2] - p[0], p[3] - p[0]).inverse())
            })
            .collect();
        Locate { mesh, inv }
    }

    /// The interpolated field at `q` (inside the block): the cube holding it (or, where rounding
    /// puts `q` a hair outside that cube's cells, one of its neighbours), then the one of its six
    /// tetrahedra whose smallest barycentric coordinate is largest.
    fn field(&self, q: DVec3) -> f64 {
        let c = q.to_array().map(|x| (((x + 1.0) / 2.0 * N as f64).floor() as i64).clamp(0, N as i64 - 1));
        let (mut best, mut score, mut tet) = ([0.0; 4], f64::NEG_INFINITY, 0usize);
        for r in [0i64, 1] {
            if score > -1e-9 {
                break;
            }
            for dz in -r..=r {
                for dy in -r..=r {
                    for dx in -r..=r {
                        let [x, y, z] = [c[0] + dx, c[1] + dy, c[2] + dz];
                        if [x, y, z].iter().any(|&i| i < 0 || i >= N as i64) {
                            continue;
                        }
                        let cube = (x + N as i64 * (y + N as i64 * z)) as usize;
                        for t in 6 * cube..6 * cube + 6 {
                            let (p0, m) = self.inv[t];
                            let l = m * (q - p0);
                            let b = [1.0 - l.x - l.y - l.z, l.x, l.y, l.z];
                            let s = b.iter().copied().fold(f64::INFINITY, f64::min);
                            if s > score {
                                (best, score, tet) = (b, s, t);
                            }
                        }
                    }
                }
            }
        }
        assert!(score > -1e-9, "{q} not in the block's tetrahedra");
        let vals = &self.mesh.fields[0].values;
        (0..4).map(|k| best[k] * vals[self.mesh.tets.get(tet)[k] as usize] as f64).sum()
    }
}

/// The t-interval (t ≥ 0) of the ray in the box [lo, hi], if any.
fn interval(o: DVec3, d: DVec3, lo: [f64; 3], hi: [f64; 3]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t1 > t0).then_some((t0, t1))
}

/// The reference picture of `sc` (pixel-centre rays), the hole removed from the solid when `hole`.
fn reference(loc: &Locate, sc: &Scene, hole: bool) -> Vec<[f64; 3]> {
    let cam = sc.camera;
    let tf = &sc.transfer_function;
    let (hlo, hhi) = hole_box();
    let mut out = Vec::new();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let (o, d) = cam.ray(i as f64 + 0.5, j as f64 + 0.5);
            let mut parts = Vec::new();
            if let Some((a, b)) = interval(o, d, [-1.0; 3], [1.0; 3]) {
                match interval(o, d, hlo, hhi).filter(|_| hole) {
                    Some((ha, hb)) => {
                        parts.push((a, ha.max(a)));
                        parts.push((hb.min(b), b));
                    }
                    None => parts.push((a, b)),
                }
            }
            let (mut c, mut depth) = ([0.0f64; 3], 0.0f64);
            for (a, b) in parts {
                // Empty or NaN spans are skipped.
                if b.partial_cmp(&a) != Some(std::cmp::Ordering::Greater) {
                    continue;
                }
                let n = ((b - a) / STEP).ceil() as usize;
                let h = (b - a) / n as f64;
                for k in 0..n {
                    let s = loc.field(o + d * (a + (k as f64 + 0.5) * h));
                    let (tau, col) = (tf.extinction(s), tf.color(s));
                    let w = (-depth).exp() * -(-tau * h).exp_m1();
                    for ch in 0..3 {
                        c[ch] += col[ch] * w;
                    }
                    depth += tau * h;
                }
            }
            let t = (-depth).exp();
            out.push([0, 1, 2].map(|ch| c[ch] + t * sc.background[ch]));
        }
    }
    out
}

/// PSNR (peak 1) of a picture against the reference.
fn psnr(p: &Picture, r: &[[f64; 3]]) -> f64 {
    let mse =
        p.pixels.iter().zip(r).map(|(a, b)| (0..3).map(|k| (a[k] as f64 - b[k]).powi(2)).sum::<f64>()).sum::<f64>()
            / (3 * r.len()) as f64;
    -10.0 * mse.log10()
}

fn perspective(pos: [f64; 3], focal: [f64; 3], angle: f64, w: u32, h: u32) -> Camera {
    let p = Projection::Perspective { view_angle: angle };
    Camera::new(DVec3::from(pos), DVec3::from(focal), DVec3::Z, p, w, h).unwrap()
}

fn orthographic(pos: [f64; 3], focal: [f64; 3], scale: f64, w: u32, h: u32) -> Camera {
    let p = Projection::Orthographic { parallel_scale: scale };
    Camera::new(DVec3::from(pos), DVec3::from(focal), DVec3::Z, p, w, h).unwrap()
}

/// The ray caster from inside the block (perspective: strictly inside a cell and on a grid
/// vertex; orthographic: the image plane through the block) and from inside the hole of the
/// holed block (perspective and orthographic) matches the reference to ≥ 50 dB.
#[test]
fn ray_caster_from_inside_matches_the_dense_integration() {
    let loc = Locate::new();
    let holed = holed();
    assert!(holed.tets.len() < loc.mesh.tets.len());
    let vertex = -1.0 + 6.0 * 2.0 / N as f64; // a grid coordinate
    let views = [
        ("inside", perspective([0.11, -0.23, 0.07], [0.7, 0.9, -0.3], 70.0, 40, 30), false),
        ("on a vertex", perspective([vertex, vertex, vertex], [0.2, 1.0, 0.6], 80.0, 40, 30), false),
        ("orthographic inside", orthographic([0.1, 0.2, -0.15], [0.6, -0.4, 0.5], 1.2, 40, 30), false),
        ("in the hole", perspective([0.02, -0.03, 0.04], [1.0, 0.3, 0.2], 90.0, 40, 30), true),
        ("orthographic in the hole", orthographic([0.02, -0.03, 0.04], [1.0, 0.3, 0.2], 1.1, 40, 30), true),
    ];
    for (what, cam, hole) in views {
        let sc = scene(cam, PbvrSettings::default());
        let mesh = if hole { &holed } else { &loc.mesh };
        let (pic, st) = pbvr_core::raycast::render(mesh, &sc).unwrap();
        assert_eq!((st.step_cap_hits, st.near_cut_dropped), (0, 0), "{what}");
        match (cam.projection, hole) {
            (Projection::Perspective { .. }, false) => assert!(st.rays_from_eye == 1200, "{what}: {st:?}"),
            (Projection::Perspective { .. }, true) => assert_eq!(st.eye_cells, 0, "{what}"),
            _ => assert!(st.steps_behind > 0, "{what}: walked behind the image plane {st:?}"),
        }
        let db = psnr(&pic, &reference(&loc, &sc, hole));
        eprintln!("{what}: {db:.1} dB");
        assert!(db >= 50.0, "{what}: ray caster vs dense integration {db:.1} dB");
    }
}

/// Physical mode from inside the block converges to the same integration: ≥ 39 dB at 64
/// ensembles and ≥ 45 dB at 256 (its noise falls as 1/√ensembles; a bias, such as a near cut or
/// a lost cell around the eye, would stop it).
#[test]
fn physical_mode_from_inside_converges_to_the_dense_integration() {
    let loc = Locate::new();
    let cam = perspective([0.11, -0.23, 0.07], [0.7, 0.9, -0.3], 70.0, 40, 30);
    let pb = |ensembles| PbvrSettings {
        mode: Some(Mode::Physical),
        subpixel_level: 4,
        ensembles,
        seed: 7,
        ..Default::default()
    };
    let want = reference(&loc, &scene(cam, pb(1)), false);
    let mut frame = Frame::new(CpuBackend::default());
    let mut last = 0.0;
    for (ensembles, floor) in [(16, 0.0), (64, 39.0), (256, 45.0)] {
        let (pic, _) = frame.render(&loc.mesh, &scene(cam, pb(ensembles))).unwrap();
        let db = psnr(&pic, &want);
        eprintln!("physical, {ensembles} ensembles: {db:.1} dB");
        assert!(db >= floor && db > last + 3.0, "{ensembles} ensembles: {db:.1} dB (previous {last:.1})");
        last = db;
    }
}

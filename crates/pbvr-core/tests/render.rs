//! Render-level tests against independent facts: the emission–absorption
//! integral of homogeneous and graded slabs (physical mode), Eq. 1 counts
//! (paper mode), nearest-wins occlusion, and determinism.

mod common;
use common::{block_with, flat_tf, gaussians_scene, mean_red, scene, slab_coverage};
use glam::DVec3;
use pbvr_core::backend::{CpuBackend, Plan, Scalars, View};
use pbvr_core::generate::Block;
use pbvr_core::{render, Camera, Field, Frame, Location, Mesh, Mode, PbvrSettings, Picture, Projection, RenderOptions};
use pbvr_core::{Scene, TransferFunction};

/// Slab |z| ≤ d/2, 6 × 6 wide, seen head-on from +z: coverage 1 − (1 − a)^(L/ud), L = d / cos θ.
#[test]
fn physical_slab_coverage_matches_the_integral() {
    let (d, a, ud) = (0.5, 0.3, 0.25);
    let mesh = block_with(Block { dims: [6, 6, 1], lo: [-3.0, -3.0, -0.25], hi: [3.0, 3.0, 0.25] }, |_| 0.5);
    let (w, h) = (64u32, 64u32);
    let win = 8u32;
    for proj in [Projection::Orthographic { parallel_scale: 1.0 }, Projection::Perspective { view_angle: 60.0 }] {
        let cam = Camera::new(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, proj, w, h).unwrap();
        for level in 1..=5u32 {
            let ensembles = 64;
            let pb = PbvrSettings { subpixel_level: level, ensembles, seed: 11, ..Default::default() };
            let (pic, st) = render(&mesh, &scene(cam, flat_tf(a, ud), pb), &RenderOptions::default()).unwrap();
            assert_eq!(st.mode, Mode::Physical);
            for (x0, y0) in [(0, 0), (w - win, 0), (0, h - win), (w - win, h - win), (w / 2 - win / 2, h / 2 - win / 2)]
            {
                // Expected: mean over the window's subpixel centres of 1 − (1 − a)^(d / (cos θ · ud)).
                let (expect, n) = (slab_coverage(&cam, (x0, y0, win), level, a, d, ud), win * level);
                let got = mean_red(&pic, x0, y0, win);
                // Subpixels are (nearly) independent Bernoulli trials: 4.5 σ plus 0.003 for f32/table rounding.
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

/// Scalar = depth fraction through a slab, grey colour c(s) = s, constant τ:
/// C = ∫₀ᵈ c(t) τ e^(−τ t) dt (t from the front face). Checks colours ride with the nearest particle.
#[test]
fn physical_graded_slab_converges_to_the_colour_integral() {
    let (d, a, ud) = (1.0, 0.5, 0.4);
    let mesh = block_with(Block { dims: [4, 4, 4], lo: [-2.0, -2.0, -0.5], hi: [2.0, 2.0, 0.5] }, |p| 0.5 - p[2]);
    let tf = TransferFunction::new([0.0, 1.0], vec![(0.0, [0.0; 3]), (1.0, [1.0; 3])], vec![(0.0, a), (1.0, a)], ud)
        .unwrap();
    let cam = Camera::new(
        DVec3::new(0.0, 0.0, 4.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Orthographic { parallel_scale: 1.0 },
        32,
        32,
    )
    .unwrap();
    let pb = PbvrSettings { subpixel_level: 4, ensembles: 16, ..Default::default() };
    let (pic, _) = render(&mesh, &scene(cam, tf, pb), &RenderOptions::default()).unwrap();
    let tau = -(1.0f64 - a).ln() / ud;
    let steps = 100_000;
    let mut c = 0.0;
    for i in 0..steps {
        let t = (i as f64 + 0.5) / steps as f64 * d;
        c += (t / d) * tau * (-tau * t).exp() * d / steps as f64;
    }
    let got = mean_red(&pic, 0, 0, 32);
    assert!((got - c).abs() < 0.004, "graded slab: {got:.4} vs integral {c:.4}");
}

/// Eq. 1: expected counts are V_cell / V_grid · p_max; rounded counts average to them (binomial bound).
#[test]
fn paper_counts_follow_volume_fractions() {
    // Distorted block: unequal volumes.
    let m = Block { dims: [4, 4, 4], lo: [-1.0; 3], hi: [1.0; 3] }.build(&["linear"]).unwrap();
    let pts: Vec<[f32; 3]> =
        m.points.iter().map(|p| [p[0] + 0.15 * (3.0 * p[1]).sin(), p[1] + 0.1 * (2.0 * p[2]).cos(), p[2]]).collect();
    let vals = vec![0.5; pts.len()];
    let mesh = Mesh::new(pts, m.tets, vec![Field::from_f64("f", Location::Point, 1, &vals)]).unwrap();
    let field = mesh.field("f").unwrap();
    let mut cam = Camera::new(
        DVec3::new(0.0, 0.0, 6.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Perspective { view_angle: 40.0 },
        64,
        64,
    )
    .unwrap();
    cam.fit_clipping(&mesh.bounds);
    let view = View::new(&cam, 2);
    let pmax = 10_007u64;
    let tf = flat_tf(0.5, 1.0);
    let plan = Plan::new(&mesh, Scalars::of(&field, false).unwrap(), &tf, &view, Mode::Paper, pmax, 1e-3).unwrap();
    assert_eq!(plan.cells.len(), mesh.tets.len());
    assert!((plan.expected_total - pmax as f64).abs() < 1e-6 * pmax as f64);
    let runs = 400u32;
    let mut sums = vec![0u64; plan.cells.len()];
    for e in 0..runs {
        let o = plan.offsets(5, e);
        assert!(o.last().unwrap().abs_diff(pmax) <= plan.cells.len() as u64);
        for (i, s) in sums.iter_mut().enumerate() {
            *s += o[i + 1] - o[i];
        }
    }
    let mut chi2 = 0.0;
    for (i, &s) in sums.iter().enumerate() {
        let c = plan.cells[i] as usize;
        let e = mesh.volume(c) as f64 / mesh.total_volume * pmax as f64;
        assert!((plan.expected[i] - e).abs() < 1e-6 * e);
        let frac = e - e.floor();
        let var = (runs as f64 * frac * (1.0 - frac)).max(1e-12);
        let dev = s as f64 - runs as f64 * e;
        assert!(dev.abs() <= 5.0 * var.sqrt() + 1e-6, "cell {c}: {s} vs {}", runs as f64 * e);
        chi2 += dev * dev / var;
    }
    let k = sums.len() as f64;
    // χ² with k degrees of freedom: mean k, sd √(2k).
    assert!((chi2 - k).abs() < 5.0 * (2.0 * k).sqrt(), "chi2 {chi2} over {k} cells");
}

/// Paper mode's V_grid is the volume empty-space skipping keeps: with the left half of a block
/// transparent, all p_max particles go to the opaque cells, none to the rest.
#[test]
fn paper_budget_goes_to_the_visible_volume() {
    let mesh =
        block_with(Block { dims: [4, 2, 2], lo: [-1.0; 3], hi: [1.0; 3] }, |p| if p[0] > 0.0 { 1.0 } else { 0.0 });
    let field = mesh.field("f").unwrap();
    let mut cam = Camera::new(
        DVec3::new(0.0, 0.0, 6.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Perspective { view_angle: 50.0 },
        32,
        32,
    )
    .unwrap();
    cam.fit_clipping(&mesh.bounds);
    let view = View::new(&cam, 1);
    // Opaque only at s = 1: cells touching x <= 0 have mean opacity < 1/2, those with x >= 0 have 1/2.
    let tf = TransferFunction::new([0.0, 1.0], vec![(0.0, [1.0; 3])], vec![(0.0, 0.0), (0.999, 0.0), (1.0, 0.5)], 1.0)
        .unwrap();
    let pmax = 9_000u64;
    let plan = Plan::new(&mesh, Scalars::of(&field, false).unwrap(), &tf, &view, Mode::Paper, pmax, 0.25).unwrap();
    let kept: f64 = plan.cells.iter().map(|&c| mesh.volume(c as usize) as f64).sum();
    // Independently: the cells whose 4 vertices all have f = 1 (x > 0); any vertex at f = 0 gives
    // a mean opacity over [0, 1] far below the threshold.
    let opaque: f64 = (0..mesh.tets.len())
        .filter(|&c| mesh.tets.get(c).iter().all(|&i| mesh.points[i as usize][0] > 0.0))
        .map(|c| mesh.volume(c) as f64)
        .sum();
    assert!(opaque > 0.0 && opaque < 0.5 * mesh.total_volume);
    assert!((kept - opaque).abs() < 1e-6, "kept volume {kept}, expected {opaque}");
    assert!((plan.expected_total - pmax as f64).abs() < 1e-6 * pmax as f64, "{}", plan.expected_total);
    for (i, &c) in plan.cells.iter().enumerate() {
        let e = mesh.volume(c as usize) as f64 / kept * pmax as f64;
        assert!((plan.expected[i] - e).abs() < 1e-6 * e);
    }
}

/// Two opaque slabs: the near one hides the far one whatever order the cells come in.
#[test]
fn nearest_particle_wins() {
    let mut near = Block { dims: [2, 2, 1], lo: [-2.0, -2.0, 0.5], hi: [2.0, 2.0, 1.0] }.build(&["linear"]).unwrap();
    let far = Block { dims: [2, 2, 1], lo: [-2.0, -2.0, -1.0], hi: [2.0, 2.0, -0.5] }.build(&["linear"]).unwrap();
    // Far slab first in the cell order, scalar 0 (blue); near slab scalar 1 (red).
    let n0 = far.points.len() as u32;
    let mut points = far.points.clone();
    points.append(&mut near.points);
    let mut tets = far.tets.to_vec();
    tets.extend(near.tets.iter().map(|t| t.map(|i| i + n0)));
    let vals: Vec<f64> = (0..points.len()).map(|i| if (i as u32) < n0 { 0.0 } else { 1.0 }).collect();
    let mesh = Mesh::new(points, tets, vec![Field::from_f64("f", Location::Point, 1, &vals)]).unwrap();
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.0, 0.0, 1.0]), (1.0, [1.0, 0.0, 0.0])],
        vec![(0.0, 0.999), (1.0, 0.999)],
        0.01,
    )
    .unwrap();
    let cam = Camera::new(
        DVec3::new(0.0, 0.0, 5.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Orthographic { parallel_scale: 1.0 },
        16,
        16,
    )
    .unwrap();
    let (pic, _) = render(
        &mesh,
        &scene(cam, tf, PbvrSettings { subpixel_level: 2, ..Default::default() }),
        &RenderOptions::default(),
    )
    .unwrap();
    for p in &pic.pixels {
        assert!(p[0] > 0.999 && p[2] < 1e-3, "{p:?}");
    }
}

fn gaussians(mode: Option<Mode>, seed: u32) -> (Mesh, Scene) {
    let pb = PbvrSettings {
        particles: Some(200_000),
        mode,
        seed,
        ensembles: 2,
        subpixel_level: 3,
        depth_enhancement: seed == 7,
        ..Default::default()
    };
    gaussians_scene(pb)
}

#[test]
fn deterministic_across_threads_and_runs_and_seed_dependent() {
    for mode in [Some(Mode::Paper), Some(Mode::Physical)] {
        for seed in [1, 7] {
            let (mesh, s) = gaussians(mode, seed);
            let one = render(&mesh, &s, &RenderOptions { threads: Some(1) }).unwrap().0;
            let two = render(&mesh, &s, &RenderOptions { threads: Some(2) }).unwrap().0;
            let again = render(&mesh, &s, &RenderOptions { threads: Some(2) }).unwrap().0;
            assert!(one == two && two == again, "{mode:?}: threads or runs changed the image");
            let (_, mut other) = gaussians(mode, seed);
            other.pbvr.seed = seed + 100;
            let diff = render(&mesh, &other, &RenderOptions { threads: Some(2) }).unwrap().0;
            assert!(one != diff, "{mode:?}: another seed gave the same image");
            assert!(one.pixels.iter().any(|p| p[0] > 0.05), "{mode:?}: image is empty");
        }
    }
}

/// A colour-only change: resolving the same splats with the new colour table equals rendering anew.
#[test]
fn colour_change_needs_no_new_particles() {
    let (mesh, mut s) = gaussians(Some(Mode::Physical), 1);
    s.pbvr.ensembles = 1;
    let mut frame = Frame::new(CpuBackend::default());
    let (first, st) = frame.render(&mesh, &s).unwrap();
    assert!(st.drawn > 0);
    let mut tf2 = s.transfer_function.clone();
    tf2.rgb_points = vec![(0.0, [1.0, 1.0, 0.0]), (1.0, [0.0, 1.0, 1.0])];
    s.transfer_function = tf2;
    let mut recoloured = Picture::filled(48, 32, [0.0; 3]);
    frame.recolor_into(&mesh, &s, &mut recoloured).unwrap();
    let fresh = render(&mesh, &s, &RenderOptions::default()).unwrap().0;
    assert_eq!(recoloured, fresh);
    assert_ne!(first, fresh, "the colour change did change the picture");
    // An opacity change needs new particles: refused.
    s.transfer_function.opacity_points[0].1 = 0.3;
    assert!(frame.recolor_into(&mesh, &s, &mut recoloured).is_err());
}

#[test]
fn absurd_requests_are_refused() {
    let (mesh, mut s) = gaussians(Some(Mode::Paper), 1);
    s.pbvr.particles = Some(1 << 40);
    let e = render(&mesh, &s, &RenderOptions::default()).unwrap_err().to_string();
    assert!(e.contains("particles"), "{e}");
    s.pbvr.particles = Some(0);
    assert!(render(&mesh, &s, &RenderOptions::default()).is_err());
    let (mesh, mut s) = gaussians(Some(Mode::Physical), 1);
    s.transfer_function.unit_distance = 1e-9;
    let e = render(&mesh, &s, &RenderOptions::default()).unwrap_err().to_string();
    assert!(e.contains("candidates"), "{e}");
    let (mut mesh, s) = gaussians(Some(Mode::Physical), 1);
    mesh.fields[0].values[3] = f32::NAN;
    mesh.fields[0].nonfinite = 1;
    let e = render(&mesh, &s, &RenderOptions::default()).unwrap_err().to_string();
    assert!(e.contains("gaussians") && e.contains("1 non-finite"), "{e}");
    let mut s2 = s.clone();
    s2.pbvr.nonfinite_transparent = true;
    assert!(render(&mesh, &s2, &RenderOptions::default()).is_ok());
    assert!(render(&mesh, &s, &RenderOptions { threads: Some(0) }).is_err());
}

/// One reused frame (paper: the unculled cached plan; physical: the view planned from the
/// cache) gives the same pictures, bit for bit, as fresh renders for every view, in both modes,
/// and notices when the opacity changes under it.
#[test]
fn cached_plan_gives_the_fresh_picture_for_every_view() {
    for mode in [Mode::Paper, Mode::Physical] {
        let (mesh, s0) = gaussians(Some(mode), 1);
        let mut frame = Frame::new(CpuBackend::default());
        frame.reuse_paper_plan = true;
        // The second view is off-axis and narrow (camera outside the mesh, so the physical
        // density stays bounded), so that some cells are off-screen.
        let close = Camera::new(
            DVec3::new(2.6, -1.8, 1.4),
            DVec3::new(0.5, 0.5, 0.0),
            DVec3::Z,
            Projection::Perspective { view_angle: 20.0 },
            48,
            32,
        )
        .unwrap();
        for (k, cam) in [s0.camera, close].into_iter().enumerate() {
            let mut s = s0.clone();
            s.camera = cam;
            let (fresh, st) = render(&mesh, &s, &RenderOptions::default()).unwrap();
            if k == 1 {
                assert!(st.cells_culled > 0, "{mode:?}: the close view culls nothing");
            }
            let (cached, cst) = frame.render(&mesh, &s).unwrap();
            assert!(fresh.pixels.iter().any(|p| p[0] > 0.02), "{mode:?} view {k}: image is empty");
            assert_eq!(cached, fresh, "{mode:?} view {k}: cached plan changed the picture");
            if mode == Mode::Paper {
                assert_eq!(cst.cells_culled, 0, "the reused paper plan does no per-view culling");
            }
        }
        // Other opacity settings: the frame rebuilds its cache (same picture as a fresh render).
        let mut other = s0.clone();
        other.pbvr.skip_threshold = 0.5;
        other.transfer_function.opacity_points[2].1 = 0.9;
        let fresh = render(&mesh, &other, &RenderOptions::default()).unwrap().0;
        assert_eq!(frame.render(&mesh, &other).unwrap().0, fresh, "{mode:?}: stale cache used");
    }
}

/// Paper mode's kept particles (recorded by the first frame of a cached plan, only placed by the
/// later ones) give the pictures of generating every candidate, bit for bit: views turning
/// around the mesh and one from inside it (particles before the near plane and off screen),
/// two ensembles, one and four layers, both splats; and the backend does keep them.
#[test]
fn kept_particles_give_the_generated_pictures() {
    use pbvr_core::backend::SplatKind;
    let (mesh, s0) = gaussians(Some(Mode::Paper), 3);
    let inside = Camera::new(
        DVec3::new(0.1, -0.2, 0.05),
        DVec3::new(0.5, 1.0, 0.3),
        DVec3::Z,
        Projection::Perspective { view_angle: 70.0 },
        48,
        32,
    )
    .unwrap();
    for (layers, kind) in [(1, SplatKind::Atomic), (1, SplatKind::Binned), (4, SplatKind::Atomic)] {
        let mut keep = Frame::new(CpuBackend::new(kind));
        // Without culling, the generated draw counts every candidate as the kept one does.
        let mut fresh = Frame::new(CpuBackend::new(kind).with_kept_particles(false).with_occlusion(false));
        keep.reuse_paper_plan = true;
        fresh.reuse_paper_plan = true;
        let mut s = s0.clone();
        s.pbvr.layers = layers;
        s.pbvr.ensembles = 2;
        for k in 0..4 {
            s.camera = if k == 3 { inside } else { pbvr_core::bench::rotate(&s0.camera, 40.0 * k as f64).unwrap() };
            let (a, sa) = keep.render(&mesh, &s).unwrap();
            let (b, sb) = fresh.render(&mesh, &s).unwrap();
            assert!(b.pixels.iter().any(|p| p[0] > 0.02), "view {k}: image is empty");
            assert!(a.pixels == b.pixels, "layers {layers} {kind:?} view {k}: kept particles changed the picture");
            assert_eq!((sa.candidates, sa.accepted, sa.drawn), (sb.candidates, sb.accepted, sb.drawn), "view {k}");
            assert!(keep.backend().kept_bytes() > 0 && fresh.backend().kept_bytes() == 0);
        }
    }
}

/// One `Frame` kept across edits — camera, image size, subpixel level, field switch, colour-only
/// and opacity edits, layers, ensembles, mode, splat kind — gives after every edit the picture
/// a fresh render of the edited scene gives: what it keeps (plan cache, tables, derived field,
/// buffers) is rebuilt exactly when its inputs change.
#[test]
fn a_reused_frame_follows_every_edit() {
    use pbvr_core::backend::SplatKind;
    let (_, base) = gaussians(Some(Mode::Physical), 1);
    let mesh = Block::with_cells(3000).unwrap().build(&["gaussians", "linear"]).unwrap();
    type Edit = (&'static str, Box<dyn Fn(&mut Scene)>);
    let mut edits: Vec<Edit> = vec![
        ("as given", Box::new(|_| {})),
        ("camera", Box::new(|s| s.camera.position.x += 0.7)),
        (
            "size",
            Box::new(|s| {
                s.camera =
                    Camera::new(s.camera.position, s.camera.focal_point, s.camera.view_up, s.camera.projection, 40, 30)
                        .unwrap()
            }),
        ),
        ("subpixel level", Box::new(|s| s.pbvr.subpixel_level = 2)),
        ("colour only", Box::new(|s| s.transfer_function.rgb_points[1].1 = [0.2, 0.8, 0.3])),
        ("opacity", Box::new(|s| s.transfer_function.opacity_points[2].1 = 0.8)),
        (
            "field",
            Box::new(|s| {
                s.field = "linear".into();
                s.transfer_function.range = [-6.0, 6.0];
                s.transfer_function.opacity_points = vec![(-6.0, 0.0), (6.0, 0.3)];
            }),
        ),
        ("layers", Box::new(|s| s.pbvr.layers = 3)),
        ("ensembles", Box::new(|s| s.pbvr.ensembles = 3)),
        ("one layer again", Box::new(|s| s.pbvr.layers = 1)),
        ("paper mode", Box::new(|s| s.pbvr.mode = Some(Mode::Paper))),
        // p_max alone: the kept plan rescales its counts in place (PlanCache::set_paper_particles).
        ("p_max", Box::new(|s| s.pbvr.particles = Some(123_457))),
        ("p_max again", Box::new(|s| s.pbvr.particles = Some(40_001))),
        ("back to the first field", Box::new(|s| s.field = "gaussians".into())),
    ];
    for kind in [SplatKind::Atomic, SplatKind::Binned] {
        for reuse in [false, true] {
            let mut frame = Frame::new(CpuBackend::new(kind));
            frame.reuse_paper_plan = reuse;
            let mut s = base.clone();
            for (what, edit) in edits.iter_mut() {
                edit(&mut s);
                let fresh = render(&mesh, &s, &RenderOptions::default()).unwrap().0;
                let kept = frame.render(&mesh, &s).unwrap().0;
                assert!(fresh.pixels.iter().any(|p| p[0] > 0.01), "{what}: empty picture");
                assert!(kept == fresh, "{kind:?}, reuse {reuse}: after the {what} edit the kept frame differs");
            }
        }
    }
}

/// Progressive refinement: ensembles drawn one at a time with `accumulate_into` and averaged
/// give the picture of one render with that many ensembles (both modes, up to f32 rounding of
/// the order of summation), and a picture of the wrong size is refused, not written past.
#[test]
fn accumulated_ensembles_equal_a_multi_ensemble_render() {
    let mesh = Block::with_cells(3000).unwrap().build(&["gaussians"]).unwrap();
    for mode in [Mode::Physical, Mode::Paper] {
        let (_, mut s) = gaussians(Some(mode), 1);
        let n = 5u32;
        let mut frame = Frame::new(CpuBackend::default());
        let mut acc = Picture::filled(s.camera.width, s.camera.height, [0.0; 3]);
        for e in 0..n {
            let st = frame.accumulate_into(&mesh, &s, e, 1.0, Default::default(), &mut acc).unwrap();
            assert_eq!(st.ensembles, 1, "{mode:?}: one ensemble per accumulation");
        }
        s.pbvr.ensembles = n;
        let whole = render(&mesh, &s, &RenderOptions::default()).unwrap().0;
        let mut max_diff = 0.0f32;
        for (a, w) in acc.pixels.iter().zip(&whole.pixels) {
            for c in 0..3 {
                max_diff = max_diff.max((a[c] / n as f32 - w[c]).abs());
            }
        }
        assert!(whole.pixels.iter().any(|p| p[0] > 0.01), "{mode:?}: empty picture");
        assert!(max_diff < 1e-5, "{mode:?}: accumulated picture differs by {max_diff}");
        // Ensemble 0 alone differs from ensemble 1 alone (independent streams).
        let mut a0 = Picture::filled(s.camera.width, s.camera.height, [0.0; 3]);
        let mut a1 = a0.clone();
        frame.accumulate_into(&mesh, &s, 0, 1.0, Default::default(), &mut a0).unwrap();
        frame.accumulate_into(&mesh, &s, 1, 1.0, Default::default(), &mut a1).unwrap();
        assert!(a0 != a1, "{mode:?}: ensembles 0 and 1 drew the same particles");
        let mut small = Picture::filled(3, 2, [0.0; 3]);
        assert!(frame.accumulate_into(&mesh, &s, 0, 1.0, Default::default(), &mut small).is_err());
    }
}

//! Sort-last compositing without MPI: the pieces of a mesh are drawn one by one in this
//! process (each with the global V_grid and bounds, as a rank would), their subpixel keys
//! merged with `merge_into`, and the merged keys resolved; the picture must equal the
//! single-process render of the whole mesh exactly. Also: a `.pvtu` written by
//! `write_pvtu` loads and renders exactly as the original. Reads ../shared (rfa).

use pbvr_core::backend::{Backend, Capabilities, CpuBackend, Draw, DrawStats, Output, Prepared};
use pbvr_core::{Camera, Frame, Mesh, Mode, Scene};
use pbvr_mpi::merge::merge_into;
use pbvr_mpi::partition;
use std::path::{Path, PathBuf};

fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

/// Keeps each ensemble's keys instead of resolving.
struct Collect {
    cpu: CpuBackend,
    keys: Vec<Vec<u64>>,
}

/// Resolves given keys (one buffer per ensemble) in place of what it draws.
struct Inject {
    cpu: CpuBackend,
    keys: Vec<Vec<u64>>,
}

impl Backend for Collect {
    fn capabilities(&self) -> Capabilities {
        self.cpu.capabilities()
    }
    fn draw(&mut self, f: &Prepared<'_>, d: &Draw, _out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        let mut total = DrawStats::default();
        for e in d.ensembles.clone() {
            total.add(&self.cpu.splat_only(f, e)?);
            self.keys.push(self.cpu.keys_mut().unwrap().0.to_vec());
        }
        Ok(total)
    }
    fn resolve_last(&mut self, f: &Prepared<'_>, w: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        self.cpu.resolve_last(f, w, out)
    }
    fn read_picture(&mut self, s: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        self.cpu.read_picture(s, out)
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

impl Backend for Inject {
    fn capabilities(&self) -> Capabilities {
        self.cpu.capabilities()
    }
    fn draw(&mut self, f: &Prepared<'_>, d: &Draw, out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        let Output::Host(acc) = out else { panic!("the test reads into host memory") };
        acc.fill([0.0; 3]);
        let mut total = DrawStats::default();
        for e in d.ensembles.clone() {
            total.add(&self.cpu.splat_only(f, e)?);
            self.cpu.keys_mut().unwrap().0.copy_from_slice(&self.keys[e as usize]);
            self.cpu.resolve_into(f, d.weight, acc)?;
        }
        Ok(total)
    }
    fn resolve_last(&mut self, f: &Prepared<'_>, w: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        self.cpu.resolve_last(f, w, out)
    }
    fn read_picture(&mut self, s: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        self.cpu.read_picture(s, out)
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

fn rfa_scene(mode: Mode) -> Scene {
    let mut s = Scene::load(&shared().join("scenes/rfa.json")).expect("shared scene");
    let c = s.camera;
    s.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, 240, 160).unwrap();
    s.pbvr.mode = Some(mode);
    s.pbvr.particles = Some(1_500_000);
    s.pbvr.subpixel_level = 3;
    s.pbvr.ensembles = 2;
    s
}

/// The picture of `pieces` composited in this process.
fn composited(pieces: &[Mesh], scene: &Scene) -> Vec<[f32; 3]> {
    let v: f64 = pieces.iter().map(|p| pbvr_core::scene_visible_volume(p, scene).unwrap()).sum();
    let mut merged: Option<Vec<Vec<u64>>> = None;
    for p in pieces {
        let mut f = Frame::new(Collect { cpu: CpuBackend::default(), keys: Vec::new() });
        f.set_visible_volume(Some(v));
        f.render(p, scene).unwrap();
        let keys = std::mem::take(&mut f.backend_mut().keys);
        match &mut merged {
            None => merged = Some(keys),
            Some(m) => {
                for (a, b) in m.iter_mut().zip(&keys) {
                    merge_into(a, b, 1);
                }
            }
        }
    }
    let mut f = Frame::new(Inject { cpu: CpuBackend::default(), keys: merged.unwrap() });
    f.render(&pieces[0], scene).unwrap().0.pixels
}

#[test]
fn pieces_composite_to_the_single_process_picture() {
    let mesh = pbvr_core::load(&shared().join("datasets/rfa.vtu")).unwrap().mesh;
    for mode in [Mode::Paper, Mode::Physical] {
        let scene = rfa_scene(mode);
        let (single, _) = Frame::new(CpuBackend::default()).render(&mesh, &scene).unwrap();
        assert!(single.pixels.iter().any(|p| p[0] > 0.05), "{mode:?}: the picture is not empty");
        for k in [1usize, 2, 3, 4] {
            let pieces = partition::pieces(&mesh, k).unwrap();
            let pic = composited(&pieces, &scene);
            let differ = pic.iter().zip(&single.pixels).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{mode:?}, {k} pieces: {differ} pixels differ");
        }
        // The check can fail: with local indices as the hash's cell words (and local bounds)
        // the pieces draw other particles.
        let pieces = partition::pieces(&mesh, 2).unwrap();
        let mut wrong = pieces.clone();
        for p in &mut wrong {
            p.bounds = pbvr_core::Aabb::EMPTY;
            for q in &p.points {
                p.bounds.include(q.map(|x| x as f64));
            }
            p.cell_ids = None;
        }
        let pic = composited(&wrong, &scene);
        assert!(
            pic.iter().zip(&single.pixels).any(|(a, b)| a != b),
            "{mode:?}: without global ids the picture differs"
        );
    }
}

#[test]
fn a_partitioned_pvtu_loads_and_renders_as_the_original() {
    let mesh = pbvr_core::load(&shared().join("datasets/rfa.vtu")).unwrap().mesh;
    let dir = std::env::temp_dir().join(format!("pbvr-mpi-pvtu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("rfa.pvtu");
    let pieces = partition::pieces(&mesh, 4).unwrap();
    let paths = partition::write_pvtu(&out, &pieces).unwrap();
    assert_eq!(paths.len(), 4);
    let back = pbvr_core::load(&out).unwrap().mesh;
    assert_eq!(back.tets.len(), mesh.tets.len());
    assert_eq!(back.bounds, mesh.bounds);
    let ids = back.cell_ids.as_ref().expect("global ids read back");
    let mut seen = vec![false; mesh.tets.len()];
    for &i in ids {
        seen[i as usize] = true;
    }
    assert!(seen.iter().all(|&s| s));
    assert!(back.field(pbvr_core::CELL_ID_FIELD).is_err(), "the id array is not a field");
    // One piece alone, as a rank reads it.
    let one = pbvr_core::io::load_pvtu_pieces(&out, 2..3).unwrap().mesh;
    assert_eq!(one.tets.len(), pieces[2].tets.len());
    assert_eq!(one.cell_ids, pieces[2].cell_ids);
    for mode in [Mode::Paper, Mode::Physical] {
        let scene = rfa_scene(mode);
        let (a, _) = Frame::new(CpuBackend::default()).render(&mesh, &scene).unwrap();
        let (b, _) = Frame::new(CpuBackend::default()).render(&back, &scene).unwrap();
        assert!(a.pixels == b.pixels, "{mode:?}: the .pvtu renders differently");
    }
    std::fs::remove_dir_all(&dir).ok();
}

//! Random scenes over a few tiny meshes, for the frame soak tests (pbvr-core's
//! `tests/frame_soak.rs` on the CPU, pbvr-gpu's `tests/frame_soak.rs` on the GPU, which
//! includes this file by its path): random cameras, image sizes, subpixel levels, layers,
//! ensembles, modes, transfer functions and fields, the largest of each at frame 0 so that
//! buffers reach their final size at once. Also the process's resident memory.

use glam::DVec3;
use pbvr_core::backend::Backend;
use pbvr_core::generate::Block;
use pbvr_core::{Camera, Frame, Mesh, Mode, PbvrSettings, Picture, Projection, Scene, TransferFunction};

/// Frames before the baseline is taken.
pub const WARM: usize = 1000;

/// Draws `scene` of `mesh` into `pic`: it must succeed, at the scene's size.
pub fn draw<B: Backend>(frame: &mut Frame<B>, mesh: &Mesh, scene: &Scene, pic: &mut Picture, what: &str) {
    if let Err(e) = frame.render_into(mesh, scene, Default::default(), pic) {
        panic!("{what} failed: {e}\n{scene:?}");
    }
    assert_eq!((pic.width, pic.height), (scene.camera.width, scene.camera.height), "{what}");
}

/// One arena and fixed thresholds: freed buffers go back to the system, so the resident
/// memory follows the bytes held. Call it first in the test, before other threads start.
pub fn steady_allocator() {
    // SAFETY: mallopt only sets glibc's allocator parameters; called before any other thread
    // of the test allocates.
    let ok = unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 1) == 1
            && libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 10) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, 64 << 10) == 1
    };
    assert!(ok, "mallopt refused the soak's allocator settings");
}

/// Bytes in MiB.
pub fn mib(b: u64) -> f64 {
    b as f64 / 1048576.0
}

/// Resident bytes of this process (`/proc/self/statm`).
pub fn resident() -> u64 {
    let s = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm");
    s.split_whitespace().nth(1).and_then(|p| p.parse::<u64>().ok()).expect("statm") * 4096
}

/// Frames to run: `PBVR_SOAK_FRAMES`, else `default`; refused below `least` (the
/// measurements need the warm-up and some frames after it).
pub fn frames(default: usize, least: usize) -> usize {
    let n = match std::env::var("PBVR_SOAK_FRAMES") {
        Ok(s) => s.parse().unwrap_or_else(|_| panic!("PBVR_SOAK_FRAMES={s}: not a frame count")),
        Err(_) => default,
    };
    assert!(n >= least, "PBVR_SOAK_FRAMES={n}: at least {least} (the warm-up and some frames after it)");
    n
}

/// The meshes and the random stream the scenes are drawn from.
pub struct Scenes {
    state: u64,
    /// Most layers a scene asks for (3, or a backend's own limit below that).
    max_layers: u32,
    /// Every camera sees the whole mesh (see [`Scenes::for_gpu`]).
    whole_in_view: bool,
    /// Blocks of a few dozen to a few thousand tetrahedra with analytic fields (`linear`,
    /// `gaussians`).
    pub meshes: Vec<Mesh>,
}

impl Scenes {
    /// Three block meshes and a stream seeded with `seed`, scenes of up to 3 layers.
    pub fn new(seed: u64) -> Scenes {
        Scenes::build(seed, 3, false)
    }

    /// [`Scenes::new`] for the GPU backend: at most `max_layers` layers (its
    /// `Capabilities::max_layers`: it draws one), every camera a perspective one far enough
    /// to see the whole mesh, and paper mode only (the GPU draws no cell split against the
    /// view frustum, which physical mode does). The random draws are
    /// the same as [`Scenes::new`]'s; only those scenes are changed.
    pub fn for_gpu(seed: u64, max_layers: u32) -> Scenes {
        Scenes::build(seed, max_layers, true)
    }

    fn build(seed: u64, max_layers: u32, whole_in_view: bool) -> Scenes {
        let meshes = [40, 300, 1500]
            .iter()
            .map(|&n| Block::with_cells(n).unwrap().build(&["linear", "gaussians"]).unwrap())
            .collect();
        Scenes { state: seed | 1, max_layers: max_layers.clamp(1, 3), whole_in_view, meshes }
    }

    fn next_u64(&mut self) -> u64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        self.state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// The mesh (its index in [`Scenes::meshes`]) and scene of frame `frame`: the largest
    /// mesh, size, level, layers and ensembles at frame 0, random afterwards.
    pub fn next(&mut self, frame: usize) -> (usize, Scene) {
        let first = frame == 0;
        let mi = if first { self.meshes.len() - 1 } else { self.below(self.meshes.len()) };
        let (b, field) = (self.meshes[mi].bounds, if self.below(2) == 0 { "linear" } else { "gaussians" });
        let (lo, hi) = {
            let f = self.meshes[mi].field(field).unwrap();
            (f.min, f.max.max(f.min + 1e-6))
        };
        let c = DVec3::from(b.center());
        let r = 0.5 * b.diagonal();
        let (az, el) = (self.unit() * std::f64::consts::TAU, (self.unit() - 0.5) * 2.5);
        let mut dist = r * (1.5 + 3.0 * self.unit());
        let (w, h) = if first { (96, 72) } else { (8 + self.below(88) as u32, 8 + self.below(64) as u32) };
        let mut projection = if self.below(4) == 0 {
            Projection::Orthographic { parallel_scale: r * (0.5 + self.unit()) }
        } else {
            Projection::Perspective { view_angle: 15.0 + 50.0 * self.unit() }
        };
        if self.whole_in_view {
            // The mesh's bounding sphere inside the view, with a margin, and far enough that no
            // cell spans more than `clip::DEPTH_RATIO` (1.5) of view depths (a cell is at most
            // 2r deep, its near depth at least dist - r: dist >= 5r): no cell is split against
            // the view frustum, which the GPU does not draw.
            dist = dist.max(5.5 * r);
            let narrow = (h as f64 / w as f64).max(1.0);
            // Perspective only: orthographic views of these meshes still had cells split in
            // physical mode on the GPU.
            let angle = match projection {
                Projection::Perspective { view_angle } => view_angle,
                Projection::Orthographic { .. } => 30.0,
            };
            projection = Projection::Perspective { view_angle: angle };
            let half = (0.5 * angle.to_radians()).tan() / narrow;
            dist = dist.max(1.2 * r * (1.0 + half * half).sqrt() / half);
        }
        let eye = c + dist * DVec3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
        let camera = Camera::new(eye, c, DVec3::Z, projection, w, h).unwrap();
        let k = 2 + self.below(4);
        let x = |i: usize| lo + (hi - lo) * i as f64 / (k - 1) as f64;
        let rgb = (0..k).map(|i| (x(i), [self.unit(), self.unit(), self.unit()])).collect();
        let op = (0..k).map(|i| (x(i), self.unit())).collect();
        let tf = TransferFunction::new([lo, hi], rgb, op, r * (0.02 + 0.3 * self.unit())).unwrap();
        // (Paper mode only on the GPU: physical mode splits cells against the view frustum,
        // which the GPU does not draw, even for these views of the whole mesh.)
        let paper = self.below(2) == 0 || self.whole_in_view;
        let pbvr = PbvrSettings {
            particles: paper.then(|| if first { 60_000 } else { 2_000 + self.below(40_000) as u64 }),
            subpixel_level: if first { 3 } else { 1 + self.below(3) as u32 },
            seed: self.next_u64() as u32,
            ensembles: if first { 2 } else { 1 + self.below(2) as u32 },
            layers: if first { self.max_layers } else { 1 + self.below(self.max_layers as usize) as u32 },
            depth_enhancement: self.below(3) == 0,
            mode: Some(if paper { Mode::Paper } else { Mode::Physical }),
            ..PbvrSettings::default()
        };
        let background = [self.unit(), 0.0, 0.1];
        (
            mi,
            Scene {
                mesh: None,
                field: field.into(),
                camera,
                background,
                transfer_function: tf,
                pbvr,
                derived_fields: Vec::new(),
                color_field: None,
                opacity_field: None,
                shading: Default::default(),
            },
        )
    }
}

//! Helpers shared by the test files: generated slab meshes, scenes
//! around a camera, flat transfer functions and window means of a picture; a small
//! deterministic random generator for the reader tests; a counting allocator ([`alloc`])
//! and the soak's random scenes ([`soak`]).
#![allow(dead_code)] // each test file uses its own subset

pub mod alloc;
pub mod soak;

use glam::DVec3;
use pbvr_core::generate::Block;
use pbvr_core::Picture;
use pbvr_core::TransferFunction;
use pbvr_core::{Camera, Projection};
use pbvr_core::{Field, Location, Mesh};
use pbvr_core::{PbvrSettings, Scene};

/// A block mesh whose field `f` is given by a function of the position.
pub fn block_with(b: Block, f: impl Fn([f64; 3]) -> f64) -> Mesh {
    let m = b.build(&["linear"]).unwrap();
    let vals: Vec<f64> = m.points.iter().map(|p| f(p.map(|c| c as f64))).collect();
    Mesh::new(m.points, m.tets, vec![Field::from_f64("f", Location::Point, 1, &vals)]).unwrap()
}

/// A scene of field `f` on a generated mesh, black background.
pub fn scene(camera: Camera, tf: TransferFunction, pbvr: PbvrSettings) -> Scene {
    Scene {
        mesh: None,
        field: "f".into(),
        camera,
        background: [0.0; 3],
        transfer_function: tf,
        pbvr,
        derived_fields: Vec::new(),
        color_field: None,
        opacity_field: None,
        shading: Default::default(),
    }
}

/// White, constant opacity `a` per `ud`.
pub fn flat_tf(a: f64, ud: f64) -> TransferFunction {
    TransferFunction::new([0.0, 1.0], vec![(0.0, [1.0; 3]), (1.0, [1.0; 3])], vec![(0.0, a), (1.0, a)], ud).unwrap()
}

/// Mean red channel over the `n × n` window at (`x0`, `y0`).
pub fn mean_red(p: &Picture, x0: u32, y0: u32, n: u32) -> f64 {
    let mut s = 0.0;
    for y in y0..y0 + n {
        for x in x0..x0 + n {
            s += p.at(x, y)[0] as f64;
        }
    }
    s / (n * n) as f64
}

/// A small generated block with the `gaussians` field, a three-colour transfer function and a
/// perspective 48 × 32 camera, drawn with the knobs `pbvr`.
pub fn gaussians_scene(pbvr: PbvrSettings) -> (Mesh, Scene) {
    let mesh = Block::with_cells(3000).unwrap().build(&["gaussians"]).unwrap();
    let tf = TransferFunction::new(
        [0.0, 1.0],
        vec![(0.0, [0.1, 0.2, 0.9]), (0.5, [0.9, 0.9, 0.9]), (1.0, [0.9, 0.1, 0.1])],
        vec![(0.0, 0.0), (0.3, 0.05), (1.0, 0.5)],
        0.1,
    )
    .unwrap();
    let cam = Camera::new(
        DVec3::new(3.0, -2.0, 2.0),
        DVec3::ZERO,
        DVec3::Z,
        Projection::Perspective { view_angle: 35.0 },
        48,
        32,
    )
    .unwrap();
    let mut s = scene(cam, tf, pbvr);
    s.field = "gaussians".into();
    (mesh, s)
}

/// The closed-form coverage of a homogeneous slab (thickness `d`, opacity `a` per `ud`, normal to
/// z) averaged over the subpixel centres of the `win × win` pixel window at (`x0`, `y0`), level
/// `level`: 1 − (1 − a)^(d / (cos θ · ud)) per subpixel ray.
pub fn slab_coverage(cam: &Camera, (x0, y0, win): (u32, u32, u32), level: u32, a: f64, d: f64, ud: f64) -> f64 {
    let n = win * level;
    let mut expect = 0.0;
    for sy in 0..n {
        for sx in 0..n {
            let px = x0 as f64 + (sx as f64 + 0.5) / level as f64;
            let py = y0 as f64 + (sy as f64 + 0.5) / level as f64;
            let cos = -cam.ray(px, py).1.z;
            expect += 1.0 - (1.0 - a).powf(d / (cos * ud));
        }
    }
    expect / (n * n) as f64
}

/// Mutation `kind % 4` of a file's bytes `b`, as the mutation tests apply them: 0 truncates
/// at a random length, 1 flips one bit, 2 overwrites 1–8 random bytes, 3 turns a digit run into
/// a huge number by inserting `digits` before it (header counts, offsets, sizes).
pub fn mutate(b: &mut Vec<u8>, kind: usize, digits: &[u8], rng: &mut Rng) {
    match kind % 4 {
        0 => b.truncate(rng.below(b.len())),
        1 => {
            let i = rng.below(b.len());
            b[i] ^= 1 << rng.below(8);
        }
        2 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(b.len());
                b[i] = rng.next() as u8;
            }
        }
        _ => {
            let i = rng.below(b.len());
            if let Some(j) = b[i..].iter().position(|c| c.is_ascii_digit()) {
                b.splice(i + j..i + j, digits.iter().copied());
            }
        }
    }
}

/// xorshift64*: small, deterministic.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n (0 for n = 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

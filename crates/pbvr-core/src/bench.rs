//! Benchmark measurement (behind `pbvr bench` and the criterion benches; the
//! frames themselves go through [`crate::Frame`], which times its stages): the
//! camera turned about its view-up axis between frames, the roofline (the
//! frame's unavoidable memory work alone: clear, splat of its drawn particles,
//! resolve; and generation without splatting) and the splat kernels on random
//! particles (naive one-thread scatter, atomic, binned, the pipeline's).
//! Figures only: nothing here changes an image.

use crate::error::Result;
use crate::prepare::Prepared;
use crate::sample::{Sampler, Sink};
use crate::scene::camera::Camera;
use crate::splat::binned::{Binner, BIN_CAPACITY};
use crate::splat::{pack, splat, Splat};
use pbvr_kernels::hash::pcg4d;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use web_time::Instant;

pub use crate::backend::SplatKind;
/// The CPU subpixel buffer and its empty key, and the naive one-thread splat (kernels benches).
pub use crate::splat::{binned::splat_naive, SplatBuffer, EMPTY};

/// Particles kept for the splat-only roofline (reused repeatedly: bounds its memory, 16 MiB).
pub const ROOFLINE_CHUNK: usize = 1 << 20;

/// `camera` turned by `degrees` about its view-up axis through the focal point.
pub fn rotate(camera: &Camera, degrees: f64) -> Result<Camera> {
    let axis = camera.view_up.normalize();
    let v = camera.position - camera.focal_point;
    let (s, c) = degrees.to_radians().sin_cos();
    let r = v * c + axis.cross(v) * s + axis * axis.dot(v) * (1.0 - c);
    Camera::new(
        camera.focal_point + r,
        camera.focal_point,
        camera.view_up,
        camera.projection,
        camera.width,
        camera.height,
    )
}

/// Records up to [`ROOFLINE_CHUNK`] accepted on-screen particles of chunks of candidates.
struct Recorder<'a> {
    out: &'a Mutex<Vec<Splat>>,
    scratch: Vec<Splat>,
}

impl Sink for Recorder<'_> {
    fn put(&mut self, s: Splat) {
        if self.scratch.len() < BIN_CAPACITY {
            self.scratch.push(s);
        }
    }
}

/// A checksum of every generated particle, so generation cannot be optimised away.
struct Checksum(u64);

impl Sink for Checksum {
    #[inline(always)]
    fn put(&mut self, s: Splat) {
        self.0 = (self.0 ^ s.key).wrapping_mul(0x100_0000_01b3).wrapping_add(s.index as u64);
    }
}

/// The parts of a frame's unavoidable memory work, measured alone (milliseconds per frame,
/// every ensemble): what [`roofline`] adds up.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct RooflineParts {
    /// Emptying the subpixel buffer before each ensemble (the pipeline's streaming clear).
    pub clear: f64,
    /// Splatting the frame's drawn particles with the pipeline's kernel and threads.
    pub splat: f64,
    /// Resolving each ensemble's buffer into the picture (subpixel averages, ζ).
    pub resolve: f64,
}

impl RooflineParts {
    /// The parts' sum: the frame's memory work alone.
    pub fn total(&self) -> f64 {
        self.clear + self.splat + self.resolve
    }
}

/// The roofline of one frame: its unavoidable memory work measured alone, and the rates of its
/// splat and generation alone.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Roofline {
    /// Median per part over [`ROOFLINE_ROUNDS`] rounds.
    pub parts_ms: RooflineParts,
    /// Particles splatted per second in the splat part (the frame's own drawn particles).
    pub splat_only_per_s: f64,
    /// Candidates generated per second without splatting (hash, fold, interpolate, project, reject).
    pub generate_only_per_s: f64,
    /// Particles splatted per frame in the splat part (the frame's drawn particles).
    pub splat_only_particles: u64,
    /// Distinct precomputed particles (reused with shifted indices).
    pub precomputed: u64,
    /// Checksum of the generation pass.
    pub checksum: u64,
}

/// Rounds of the roofline's memory work (medians per part).
pub const ROOFLINE_ROUNDS: usize = 3;

/// Measures the roofline of `r` (one layer): per round, for each of `ensembles` ensembles, the
/// buffer cleared as the pipeline clears it, `drawn / ensembles` precomputed particles of `r`'s
/// ensemble 0 splatted with `kind` on rayon's threads, and the buffer resolved into a picture;
/// and the candidates of ensemble 0 generated without splatting. Each part is timed alone, so
/// their sum is a part of the frame's work and its ratio to the frame is at most 1 but for noise.
/// Refused for a frame without a host plan (a backend that plans views on its device) and for
/// layered frames (3D superimposing's buffer is not this one).
pub fn roofline(r: &Prepared, kind: SplatKind, drawn: u64, ensembles: u32) -> crate::Result<Roofline> {
    if r.layers > 1 {
        return Err(crate::Error::Refused("the roofline measures one layer; this frame has several".into()));
    }
    let plan = r.host_plan()?;
    let mut buffer = SplatBuffer::new(r.view.width, r.view.height)?;
    let offsets = plan.offsets(r.seed, 0);
    let sampler = Sampler {
        mesh: r.mesh,
        scalars: r.scalars,
        color_scalars: r.color_scalars,
        view: &r.view,
        weight: r.weight,
        seed: r.seed,
        hooks: None,
        strata: true,
        vertices: None,
        normals: r.normals(),
    };
    // The frame's particles, in generation order, generated once outside the timing.
    let kept = Mutex::new(Vec::with_capacity(ROOFLINE_CHUNK));
    sampler.sample_into(plan, &offsets, 0, &|| Recorder { out: &kept, scratch: Vec::new() }, &|rec: Recorder| {
        let mut out = rec.out.lock().unwrap_or_else(|e| e.into_inner());
        let room = ROOFLINE_CHUNK - out.len().min(ROOFLINE_CHUNK);
        out.extend_from_slice(&rec.scratch[..rec.scratch.len().min(room)]);
    });
    let kept = kept.into_inner().unwrap_or_else(|e| e.into_inner());
    let ensembles = ensembles.max(1);
    let per_ensemble = drawn / ensembles as u64;
    let mut picture = vec![[0.0f32; 3]; r.width as usize * r.height as usize];
    let weight = 1.0 / ensembles as f32;
    let (mut clear, mut splat_t, mut resolve) = (Vec::new(), Vec::new(), Vec::new());
    let mut splatted = 0;
    for _ in 0..ROOFLINE_ROUNDS {
        let (mut c, mut s, mut v) = (0.0, 0.0, 0.0);
        picture.fill([0.0; 3]);
        for _ in 0..ensembles {
            let t = Instant::now();
            buffer.clear_streaming();
            c += t.elapsed().as_secs_f64();
            let t = Instant::now();
            splatted = if kept.is_empty() { 0 } else { splat_repeated(&kept, per_ensemble, &buffer, kind) };
            s += t.elapsed().as_secs_f64();
            let t = Instant::now();
            crate::resolve::resolve_into(
                &buffer,
                r.view.level,
                &r.palette(),
                r.background,
                r.depth_enhancement,
                weight,
                &mut picture,
            );
            v += t.elapsed().as_secs_f64();
        }
        clear.push(c * 1e3);
        splat_t.push(s * 1e3);
        resolve.push(v * 1e3);
    }
    let parts = RooflineParts { clear: summary(&clear)[0], splat: summary(&splat_t)[0], resolve: summary(&resolve)[0] };
    let sum = AtomicU64::new(0);
    let t = Instant::now();
    let st = sampler.sample_into(plan, &offsets, 0, &|| Checksum(0), &|c: Checksum| {
        sum.fetch_xor(c.0, Ordering::Relaxed);
    });
    let gen_s = t.elapsed().as_secs_f64();
    Ok(Roofline {
        parts_ms: parts,
        splat_only_per_s: (splatted * ensembles as u64) as f64 / (parts.splat * 1e-3).max(1e-9),
        generate_only_per_s: st.candidates as f64 / gen_s.max(1e-9),
        splat_only_particles: splatted * ensembles as u64,
        precomputed: kept.len() as u64,
        checksum: sum.load(Ordering::Relaxed),
    })
}

/// Splats `count` particles from `set` (repeated, each repetition shifted by a different number
/// of subpixels so it lands on fresh subpixels) into `buffer`, in parallel; returns `count`.
pub fn splat_repeated(set: &[Splat], count: u64, buffer: &SplatBuffer, kind: SplatKind) -> u64 {
    let n = buffer.width as u64 * buffer.height as u64;
    let chunk = BIN_CAPACITY;
    let per_rep = set.len() as u64;
    let reps = count.div_ceil(per_rep.max(1));
    let pool: Mutex<Vec<Binner>> = Mutex::new(Vec::new());
    for rep in 0..reps {
        let off = ((rep * 7_919 * 1_031) % n) as u32;
        let take = (count - rep * per_rep).min(per_rep) as usize;
        set[..take].par_chunks(chunk).for_each(|part| {
            let mut local = [Splat::default(); 512];
            let mut binner = match kind {
                SplatKind::Binned => {
                    Some(pool.lock().unwrap_or_else(|e| e.into_inner()).pop().unwrap_or_else(|| Binner::new(n, chunk)))
                }
                SplatKind::Atomic => None,
            };
            for piece in part.chunks(512) {
                for (d, s) in local.iter_mut().zip(piece) {
                    let mut i = s.index + off;
                    if i as u64 >= n {
                        i -= n as u32;
                    }
                    *d = Splat { index: i, key: s.key };
                }
                match binner.as_mut() {
                    Some(b) => {
                        for s in &local[..piece.len()] {
                            b.push(*s, buffer);
                        }
                    }
                    None => splat(&local[..piece.len()], buffer),
                }
            }
            if let Some(mut b) = binner {
                b.flush(buffer);
                pool.lock().unwrap_or_else(|e| e.into_inner()).push(b);
            }
        });
    }
    count
}

/// `n` random particles uniform over a `width` × `height` subpixel buffer (seeded, deterministic).
pub fn random_splats(n: usize, width: u32, height: u32, seed: u32) -> Vec<Splat> {
    let sub = width as u64 * height as u64;
    (0..n as u32)
        .into_par_iter()
        .map(|i| {
            let r = pcg4d([i, seed, 0x5b1a, 7]);
            let index = ((r[0] as u64 * sub) >> 32) as u32;
            let depth = 1.0 + (r[1] >> 8) as f32 * (1.0 / 16_777_216.0) * 100.0;
            Splat { index, key: pack(depth, f32::from_bits(r[2] >> 2)) }
        })
        .collect()
}

/// The splat kernels on the same random particles, in one run.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct SplatKernels {
    /// Particles splatted per kernel.
    pub particles: u64,
    /// Subpixels across × down.
    pub buffer: [u32; 2],
    /// Naive z-min scatter, one thread, plain `Vec<u64>`.
    pub naive_1thread_per_s: f64,
    /// Atomic min in batches, all threads.
    pub atomic_per_s: f64,
    /// Binned by tile, then atomic min, all threads.
    pub binned_per_s: f64,
    /// Binned over naive.
    pub binned_vs_naive: f64,
    /// The kernel the frame uses (the pipeline's `--splat`).
    pub pipeline: SplatKind,
    /// The pipeline's kernel on the same particles (its rate above, atomic or binned).
    pub pipeline_per_s: f64,
    /// The pipeline's kernel over the naive one-thread loop.
    pub pipeline_vs_naive: f64,
    /// Whether the binned buffer equals the naive one bit for bit.
    pub identical: bool,
}

/// Rounds of each kernel in [`splat_kernels`], interleaved (naive, atomic, binned, naive, ...).
pub const KERNEL_ROUNDS: usize = 3;

/// Times the naive, atomic and binned splats of `count` random particles (a set of at most
/// [`ROOFLINE_CHUNK`] · 4 reused with shifts) into a `width` × `height` subpixel buffer:
/// [`KERNEL_ROUNDS`] interleaved rounds each (so a load change on the machine hits all three),
/// median rates; `pipeline` names the frame's kernel among them.
pub fn splat_kernels(width: u32, height: u32, count: u64, pipeline: SplatKind) -> Result<SplatKernels> {
    let buffer = SplatBuffer::new(width, height)?;
    let n = width as u64 * height as u64;
    let set = random_splats((count as usize).min(4 * ROOFLINE_CHUNK), width, height, 1);
    let shifted = |rep: u64| ((rep * 7_919 * 1_031) % n) as u32;
    let mut naive = vec![EMPTY; n as usize];
    let mut tmp = vec![Splat::default(); 512];
    let (mut t_naive, mut t_atomic, mut t_binned) = (Vec::new(), Vec::new(), Vec::new());
    let mut identical = true;
    for _ in 0..KERNEL_ROUNDS {
        // Naive: one thread, plain memory (cleared outside the timing).
        naive.fill(EMPTY);
        let t = Instant::now();
        let reps = count.div_ceil(set.len() as u64);
        for rep in 0..reps {
            let off = shifted(rep);
            let take = (count - rep * set.len() as u64).min(set.len() as u64) as usize;
            for piece in set[..take].chunks(512) {
                for (d, s) in tmp.iter_mut().zip(piece) {
                    let mut i = s.index + off;
                    if i as u64 >= n {
                        i -= n as u32;
                    }
                    *d = Splat { index: i, key: s.key };
                }
                splat_naive(&tmp[..piece.len()], &mut naive);
            }
        }
        t_naive.push(t.elapsed().as_secs_f64());
        buffer.clear();
        let t = Instant::now();
        splat_repeated(&set, count, &buffer, SplatKind::Atomic);
        t_atomic.push(t.elapsed().as_secs_f64());
        buffer.clear();
        let t = Instant::now();
        splat_repeated(&set, count, &buffer, SplatKind::Binned);
        t_binned.push(t.elapsed().as_secs_f64());
        identical &= buffer.keys().zip(naive.par_iter()).all(|(a, &b)| a == b);
    }
    let (naive_s, atomic_s, binned_s) = (summary(&t_naive)[0], summary(&t_atomic)[0], summary(&t_binned)[0]);
    let rate = |s: f64| count as f64 / s.max(1e-9);
    let pipeline_s = match pipeline {
        SplatKind::Atomic => atomic_s,
        SplatKind::Binned => binned_s,
    };
    Ok(SplatKernels {
        particles: count,
        buffer: [width, height],
        naive_1thread_per_s: rate(naive_s),
        atomic_per_s: rate(atomic_s),
        binned_per_s: rate(binned_s),
        binned_vs_naive: naive_s / binned_s.max(1e-12),
        pipeline,
        pipeline_per_s: rate(pipeline_s),
        pipeline_vs_naive: naive_s / pipeline_s.max(1e-12),
        identical,
    })
}

/// Median, min and max of `v` (zeros when empty).
pub fn summary(v: &[f64]) -> [f64; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let m = s.len();
    let med = if m % 2 == 1 { s[m / 2] } else { 0.5 * (s[m / 2 - 1] + s[m / 2]) };
    [med, s[0], s[m - 1]]
}

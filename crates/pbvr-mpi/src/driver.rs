//! The MPI driver (feature `mpi`): the ranks ([`Ranks`]: start-up, agreement on errors, global
//! sums and bounds, abort), loading each rank's part of a mesh ([`load_part`]), and
//! [`MpiBackend`], a [`Backend`] that splats with the CPU backend and composites the keys
//! across ranks with a [`Schedule`] before rank 0 resolves them. Driven by
//! `pbvr_core::Frame` like any backend.

use crate::deal::{deal, By};
use crate::merge::merge_into;
use crate::{partition, Schedule};
use mpi::collective::SystemOperation;
use mpi::point_to_point as p2p;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use pbvr_core::backend::{Backend, Capabilities, CpuBackend, Draw, DrawStats, Output, Prepared};
use pbvr_core::{Aabb, Mesh};
use pbvr_kernels::key::EMPTY64 as EMPTY;
use serde::Serialize;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;

/// The MPI processes of this job (`MPI_COMM_WORLD`); MPI is finalized when it is dropped.
pub struct Ranks {
    world: SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

impl Ranks {
    /// Starts MPI (thread level "serialized": one thread calls MPI at a time, whichever it is)
    /// and installs a panic hook that aborts the whole job after the panic's message, so a
    /// panicking rank never leaves the others waiting. `None` when MPI was already started.
    pub fn init() -> Option<Ranks> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Serialized)?;
        let world = universe.world();
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            default(info);
            // SAFETY: MPI is initialized (the hook is installed after it) and MPI_Abort takes
            // the world communicator and an error code; it does not return.
            unsafe {
                mpi::ffi::MPI_Abort(mpi::ffi::RSMPI_COMM_WORLD, 101);
            }
        }));
        Some(Ranks { world, _universe: universe })
    }

    /// This rank, 0-based.
    pub fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.world.size() as usize
    }

    /// Whether this is rank 0 (which resolves and writes the picture).
    pub fn is_root(&self) -> bool {
        self.world.rank() == 0
    }

    /// The world communicator.
    pub fn world(&self) -> &SimpleCommunicator {
        &self.world
    }

    /// Every rank calls this with its own outcome of step `what` (a collective: all ranks
    /// must call it). A rank that failed prints its message (`pbvr: rank R of N: ...`); then
    /// every rank returns `Err` when any rank failed, so all stop together without a hang.
    pub fn agree<T>(&self, what: &str, r: Result<T, String>) -> Result<T, String> {
        let mine = r.is_err() as i32;
        let mut flags = vec![0i32; self.size()];
        self.world.all_gather_into(&mine, &mut flags[..]);
        if let Err(e) = &r {
            eprintln!("pbvr: rank {} of {}: {what}: {e}", self.rank(), self.size());
        }
        let failed: Vec<usize> = flags.iter().enumerate().filter(|(_, &f)| f != 0).map(|(i, _)| i).collect();
        if failed.is_empty() {
            return r;
        }
        Err(format!("{what} failed on rank(s) {failed:?} of {}; every rank stops", self.size()))
    }

    /// Prints `msg` with this rank's number and aborts every rank (`MPI_Abort`, exit code 1):
    /// for an error after which the other ranks could be waiting in a collective.
    pub fn abort(&self, msg: &str) -> ! {
        eprintln!("pbvr: rank {} of {}: {msg}; aborting every rank", self.rank(), self.size());
        self.world.abort(1)
    }

    /// The sum of `x` over the ranks, added in rank order (the same on every rank).
    pub fn sum(&self, x: f64) -> f64 {
        let mut all = vec![0.0f64; self.size()];
        self.world.all_gather_into(&x, &mut all[..]);
        all.iter().sum()
    }

    /// The sum of `x` over the ranks.
    pub fn sum_u64(&self, x: u64) -> u64 {
        let mut out = 0u64;
        self.world.all_reduce_into(&x, &mut out, SystemOperation::sum());
        out
    }

    /// The largest `x` over the ranks.
    pub fn max(&self, x: f64) -> f64 {
        let mut out = 0.0f64;
        self.world.all_reduce_into(&x, &mut out, SystemOperation::max());
        out
    }

    /// The union of every rank's box.
    pub fn bounds(&self, b: Aabb) -> Aabb {
        let (mut lo, mut hi) = ([0.0f64; 3], [0.0f64; 3]);
        self.world.all_reduce_into(&b.min[..], &mut lo[..], SystemOperation::min());
        self.world.all_reduce_into(&b.max[..], &mut hi[..], SystemOperation::max());
        Aabb { min: lo, max: hi }
    }
}

/// What [`load_part`] read.
#[derive(Clone, Debug, Serialize)]
pub struct Part {
    /// `pieces` (a run of a `.pvtu`'s pieces) or `slice` (a spatial slice of one file).
    pub how: &'static str,
    /// The `.pvtu` pieces read (empty for a slice).
    pub pieces: Range<usize>,
    /// Tetrahedra kept.
    pub cells: usize,
    /// Seconds to read and slice.
    pub seconds: f64,
}

/// Loads this rank's part of the mesh at `path` (not collective). A `.pvtu` gives rank r the
/// r-th run of its pieces dealt `by` count or size; with more than one rank its pieces must
/// carry global cell ids (`pbvr partition` writes them), else it is refused. Any other file is
/// read whole and sliced by recursive bisection into `size` parts, of which rank r keeps part
/// r (with global ids = the cells' indices). The mesh's bounds are still this part's: make
/// them global with [`Ranks::bounds`].
pub fn load_part(path: &Path, rank: usize, size: usize, by: By) -> Result<(Mesh, Part), String> {
    let t = Instant::now();
    let is_pvtu = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("pvtu"));
    if is_pvtu {
        let sources = pbvr_core::io::pvtu_pieces(path).map_err(|e| e.to_string())?;
        let sizes: Vec<u64> = sources.iter().map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)).collect();
        let run = deal(&sizes, size, by)[rank].clone();
        let mesh = if run.is_empty() {
            empty_like(path)?
        } else {
            pbvr_core::io::load_pvtu_pieces(path, run.clone()).map_err(|e| e.to_string())?.mesh
        };
        if size > 1 && mesh.cell_ids.is_none() && !mesh.tets.is_empty() {
            return Err(format!(
                "{}: its pieces carry no global cell ids ('{}'): write it with `pbvr partition` so every rank \
                 count draws the same particles",
                path.display(),
                pbvr_core::CELL_ID_FIELD
            ));
        }
        let cells = mesh.tets.len();
        return Ok((mesh, Part { how: "pieces", pieces: run, cells, seconds: t.elapsed().as_secs_f64() }));
    }
    let whole = pbvr_core::load(path).map_err(|e| e.to_string())?.mesh;
    let mesh = if size == 1 { whole } else { partition::slice(&whole, rank, size).map_err(|e| e.to_string())? };
    let cells = mesh.tets.len();
    Ok((mesh, Part { how: "slice", pieces: 0..0, cells, seconds: t.elapsed().as_secs_f64() }))
}

/// A mesh with no cells and the fields of the first piece of `pvtu` (a rank dealt no piece).
fn empty_like(pvtu: &Path) -> Result<Mesh, String> {
    let first = pbvr_core::io::load_pvtu_pieces(pvtu, 0..1).map_err(|e| e.to_string())?.mesh;
    partition::piece(&first, &[]).map_err(|e| e.to_string())
}

/// Compositing per rank: how many buffers, bytes and milliseconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct CompositeStats {
    /// Buffers composited (one per ensemble).
    pub buffers: u64,
    /// Bytes this rank sent.
    pub bytes_sent: u64,
    /// Milliseconds in compositing (including waiting for slower ranks).
    pub ms: f64,
    /// Milliseconds in sampling and splatting this rank's cells.
    pub splat_ms: f64,
}

/// The world communicator, movable into a backend.
struct World(SimpleCommunicator);

// SAFETY: MPI is started at thread level "serialized" (`Ranks::init`), which allows any thread
// to call MPI as long as calls do not overlap; a backend is used by one thread at a time.
unsafe impl Send for World {}

/// A device that splats a rank's part and hands its subpixel keys back for compositing (the
/// GPU, one device per rank: `pbvr render --mpi --backend gpu`).
pub trait KeySplat: Send {
    /// The device's name, as [`Capabilities::name`] says it.
    fn name(&self) -> String;
    /// Splats ensemble `ensemble` of `frame` and writes its keys, in the CPU's form (one layer,
    /// `pack64`, `EMPTY64` where empty), into `keys` (the view's subpixels, row-major).
    fn splat_keys(&mut self, frame: &Prepared<'_>, ensemble: u32, keys: &mut [u64]) -> pbvr_core::Result<DrawStats>;
}

/// A backend that splats with the CPU backend (or a [`KeySplat`] device), composites the keys
/// over the ranks with a [`Schedule`] (every rank must draw the same ensembles in the same
/// order), and resolves on rank 0 only (the other ranks' pictures stay black).
pub struct MpiBackend {
    cpu: CpuBackend,
    device: Option<Box<dyn KeySplat>>,
    world: World,
    schedule: Schedule,
    scratch: Vec<u64>,
    /// What compositing cost so far.
    pub stats: CompositeStats,
}

impl MpiBackend {
    /// A backend over `ranks` (its communicator is duplicated) with `schedule`.
    pub fn new(ranks: &Ranks, cpu: CpuBackend, schedule: Schedule) -> MpiBackend {
        MpiBackend {
            cpu,
            device: None,
            world: World(ranks.world.duplicate()),
            schedule,
            scratch: Vec::new(),
            stats: CompositeStats::default(),
        }
    }

    /// Splats on `device` instead of the CPU (one layer only: layered scenes are refused);
    /// the CPU backend still holds the keys for compositing and resolves them on rank 0.
    pub fn with_device(mut self, device: Box<dyn KeySplat>) -> MpiBackend {
        self.device = Some(device);
        self
    }

    fn root(&self) -> bool {
        self.world.0.rank() == 0
    }
}

impl Backend for MpiBackend {
    fn capabilities(&self) -> Capabilities {
        let mut c = self.cpu.capabilities();
        c.name = self.device.as_ref().map_or_else(|| "cpu".into(), |d| d.name());
        if self.device.is_some() {
            c.max_layers = 1;
        }
        c.notes.push(format!("MPI: {} ranks, {} compositing", self.world.0.size(), self.schedule.name()));
        c
    }

    /// A device plans each view itself (the frame loop then makes no host plan).
    fn plans_views(&self) -> bool {
        self.device.is_some()
    }

    /// Per ensemble: splat this rank's cells, composite the keys over the ranks, resolve on
    /// rank 0 into the running picture (the other ranks' stays black).
    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        let t0 = Instant::now();
        let Output::Host(acc) = out else {
            return Err(pbvr_core::Error::Refused(
                "an MPI frame is read into host memory (no resident picture)".into(),
            ));
        };
        if !draw.accumulate {
            acc.fill([0.0; 3]);
        }
        let mut total = DrawStats::default();
        for e in draw.ensembles.clone() {
            if frame.control.cancelled() {
                return Err(pbvr_core::Error::Cancelled);
            }
            let t = Instant::now();
            let mut st = match self.device.as_mut() {
                Some(device) => {
                    if frame.layers > 1 {
                        return Err(pbvr_core::Error::Refused(
                            "--mpi on a device composites one layer: use --backend cpu for --layers > 1".into(),
                        ));
                    }
                    let (keys, _) = self.cpu.keys_for(frame)?;
                    device.splat_keys(frame, e, keys)?
                }
                None => self.cpu.splat_only(frame, e)?,
            };
            self.stats.splat_ms += t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let (w, h) = (frame.view.width as usize, frame.view.height as usize);
            let Some((keys, k)) = self.cpu.keys_mut() else {
                return Err(pbvr_core::Error::Internal("no subpixel buffer after a draw".into()));
            };
            let k = k as usize;
            let schedule = if k > 1 { Schedule::BinarySwap } else { self.schedule };
            let sent = match schedule {
                Schedule::Reduce => reduce(&self.world.0, keys, &mut self.scratch),
                Schedule::Tiles => tiles(&self.world.0, keys, w, h, &mut self.scratch),
                Schedule::BinarySwap => binary_swap(&self.world.0, keys, k, &mut self.scratch),
            };
            self.stats.buffers += 1;
            self.stats.bytes_sent += sent;
            self.stats.ms += t.elapsed().as_secs_f64() * 1e3;
            if self.root() {
                let t = Instant::now();
                self.cpu.resolve_into(frame, draw.weight, acc)?;
                st.resolve_ms = t.elapsed().as_secs_f64() * 1e3;
            }
            total.add(&st);
        }
        total.device.host_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(total)
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        let Output::Host(acc) = out else {
            return Err(pbvr_core::Error::Refused(
                "an MPI frame is read into host memory (no resident picture)".into(),
            ));
        };
        acc.fill([0.0; 3]);
        let t = Instant::now();
        if self.root() {
            self.cpu.resolve_into(frame, weight, acc)?;
        }
        Ok(t.elapsed().as_secs_f64() * 1e3)
    }

    fn read_picture(&mut self, _scale: f32, _out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        Err(pbvr_core::Error::Refused("an MPI frame is read into host memory (no resident picture)".into()))
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// `MPI_Reduce` with `MPI_MIN` of all keys to rank 0; returns the bytes this rank sent.
fn reduce(world: &SimpleCommunicator, keys: &mut [u64], scratch: &mut Vec<u64>) -> u64 {
    let root = world.process_at_rank(0);
    if world.rank() == 0 {
        scratch.resize(keys.len(), EMPTY);
        root.reduce_into_root(&keys[..], &mut scratch[..], SystemOperation::min());
        keys.copy_from_slice(scratch);
        0
    } else {
        root.reduce_into(&keys[..], SystemOperation::min());
        keys.len() as u64 * 8
    }
}

/// Side of a compositing tile, subpixels.
pub const TILE: usize = 32;

/// Only the tiles some rank covers: the union of the occupancy masks (`MPI_Allreduce`,
/// bitwise or), then `MPI_Reduce`/`MPI_MIN` of those tiles packed; returns the bytes sent.
fn tiles(world: &SimpleCommunicator, keys: &mut [u64], w: usize, h: usize, scratch: &mut Vec<u64>) -> u64 {
    let (tx, ty) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let rows = |t: usize| {
        let (x0, y0) = ((t % tx) * TILE, (t / tx) * TILE);
        let x1 = (x0 + TILE).min(w);
        (y0..(y0 + TILE).min(h)).map(move |y| y * w + x0..y * w + x1)
    };
    let mine: Vec<u8> = (0..tx * ty).map(|t| rows(t).any(|r| keys[r].iter().any(|&k| k != EMPTY)) as u8).collect();
    let mut union = vec![0u8; mine.len()];
    world.all_reduce_into(&mine[..], &mut union[..], SystemOperation::bitwise_or());
    let covered: Vec<usize> = (0..union.len()).filter(|&t| union[t] != 0).collect();
    let mut packed = Vec::new();
    for &t in &covered {
        for r in rows(t) {
            packed.extend_from_slice(&keys[r]);
        }
    }
    let root = world.process_at_rank(0);
    let bytes = mine.len() as u64 + packed.len() as u64 * 8;
    if world.rank() == 0 {
        scratch.resize(packed.len(), EMPTY);
        root.reduce_into_root(&packed[..], &mut scratch[..], SystemOperation::min());
        let mut at = 0;
        for &t in &covered {
            for r in rows(t) {
                let n = r.len();
                keys[r].copy_from_slice(&scratch[at..at + n]);
                at += n;
            }
        }
        mine.len() as u64
    } else {
        root.reduce_into(&packed[..], SystemOperation::min());
        bytes
    }
}

/// The units (subpixels) rank `q` of `p2` (a power of two) owns after binary swap of `n`.
fn region(q: usize, p2: usize, n: usize) -> Range<usize> {
    let (mut lo, mut hi) = (0, n);
    let mut step = 1;
    while step < p2 {
        let mid = lo + (hi - lo) / 2;
        (lo, hi) = if q & step == 0 { (lo, mid) } else { (mid, hi) };
        step <<= 1;
    }
    lo..hi
}

/// Binary swap of `keys` (`k` slots per subpixel, merged by [`merge_into`]); rank 0 ends with
/// the whole composited buffer. Returns the bytes this rank sent.
fn binary_swap(world: &SimpleCommunicator, keys: &mut [u64], k: usize, scratch: &mut Vec<u64>) -> u64 {
    let (r, p) = (world.rank() as usize, world.size() as usize);
    let n = keys.len() / k;
    let p2 = 1usize << (usize::BITS - 1 - p.leading_zeros());
    let mut sent = 0u64;
    let slots = |u: Range<usize>| u.start * k..u.end * k;
    if r >= p2 {
        world.process_at_rank((r - p2) as i32).send(&keys[..]);
        return keys.len() as u64 * 8;
    }
    scratch.resize(keys.len(), EMPTY);
    if r + p2 < p {
        world.process_at_rank((r + p2) as i32).receive_into(&mut scratch[..]);
        merge_into(keys, scratch, k);
    }
    let (mut lo, mut hi) = (0, n);
    let mut step = 1;
    while step < p2 {
        let partner = world.process_at_rank((r ^ step) as i32);
        let mid = lo + (hi - lo) / 2;
        let (keep, give) = if r & step == 0 { (lo..mid, mid..hi) } else { (mid..hi, lo..mid) };
        let (ks, gs) = (slots(keep.clone()), slots(give));
        let len = ks.len();
        p2p::send_receive_into(&keys[gs.clone()], &partner, &mut scratch[..len], &partner);
        sent += gs.len() as u64 * 8;
        merge_into(&mut keys[ks], &scratch[..len], k);
        (lo, hi) = (keep.start, keep.end);
        step <<= 1;
    }
    if r == 0 {
        for q in 1..p2 {
            let s = slots(region(q, p2, n));
            world.process_at_rank(q as i32).receive_into(&mut keys[s]);
        }
    } else {
        let s = slots(region(r, p2, n));
        sent += s.len() as u64 * 8;
        world.process_at_rank(0).send(&keys[s]);
    }
    sent
}

#[cfg(test)]
mod tests {
    use super::region;

    #[test]
    fn binary_swap_regions_tile_the_buffer() {
        for p2 in [1usize, 2, 4, 8] {
            for n in [0usize, 1, 5, 64, 1001] {
                let mut rs: Vec<_> = (0..p2).map(|q| region(q, p2, n)).collect();
                rs.sort_by_key(|r| r.start);
                let mut at = 0;
                for r in rs {
                    assert_eq!(r.start, at);
                    at = r.end;
                }
                assert_eq!(at, n);
            }
        }
    }
}

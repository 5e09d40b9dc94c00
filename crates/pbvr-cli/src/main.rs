//! `pbvr`: the command line. Each subcommand lives in its own module under
//! `cmd/`; this file only parses arguments and reports errors in one line.

use clap::{Parser, Subcommand};

mod cmd;

/// Counts heap allocations of the whole process (read by `pbvr bench` per stage).
pub mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::sync::atomic::{AtomicU64, Ordering};

    static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

    /// The system allocator, counting calls to `alloc` and `realloc`.
    pub struct Counting;

    // SAFETY: forwards every call to `System` unchanged.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
            System.alloc(layout)
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            System.dealloc(ptr, layout)
        }
        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
            System.alloc_zeroed(layout)
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
            System.realloc(ptr, layout, new_size)
        }
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    /// Allocations so far.
    pub fn allocations() -> u64 {
        ALLOCATIONS.load(Ordering::Relaxed)
    }
}

/// Particle-based volume rendering of tetrahedral meshes.
#[derive(Parser)]
#[command(name = "pbvr", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a tetrahedralized block with an analytic field, as binary VTU.
    Gen(cmd::generate::Args),
    /// Load a mesh file and summarize it (counts, fields, bounds, volume, fixes).
    Info(cmd::info::Args),
    /// Render a scene file (docs/scene.md), or a bare mesh with ParaView's defaults, to a PNG.
    Render(cmd::render::Args),
    /// A movie: an orbit of the camera and/or a `.pvd` series across the frames, as GIF, MP4
    /// (through ffmpeg) or a folder of PNGs.
    Movie(cmd::movie::Args),
    /// Render a built-in generated dataset (no files needed) to a PNG.
    Demo(cmd::demo::Args),
    /// Compare two PNG images: PSNR, SSIM, RMSE, mean/max error, fractions within 1 and 2 levels.
    Compare(cmd::compare::Args),
    /// Convergence figures: PSNR vs ensembles, subpixel level, p_max, layers, equal time (docs/quality.md).
    Converge(cmd::converge::Args),
    /// Time N frames of a scene per stage, with the roofline (the frame's memory work alone). Paper mode's
    /// later frames place the particles kept from the first (bit-identical pictures, docs/rendering.md).
    Bench(cmd::bench::Args),
    /// Write a mesh as K spatially coherent pieces (.pvtu + .vtu) with global cell ids, one per MPI rank.
    Partition(cmd::partition::Args),
    /// Plot a `pbvr view --frame-log` (frame time against the budget, particles per frame) to a PNG.
    PlotFrames(cmd::frames::Args),
    /// Interactive viewer: holds a frame budget, refines at rest, edits the transfer function
    /// live; a scripted mode for tests and benchmarks (docs/viewer.md).
    #[cfg(feature = "viewer")]
    View(pbvr_viewer::ViewArgs),
}

/// Restores the default action of SIGPIPE (Rust ignores it), so that writing to a
/// closed pipe (`pbvr info big.vtu | head`) ends the process quietly, as other
/// command-line tools do, instead of a panic in `println!`.
fn quiet_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread starts; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Gives freed large arrays back to the system: glibc's malloc raises its mmap threshold each
/// time a large block is freed (up to 32 MiB), so the buffers of a big load (a grid's f64
/// arrays, the reader's blocks) end up in the heap and stay resident after they are freed —
/// about 500 MB of a 190 M-tetrahedron scan's 2 GB peak (BENCHMARKS.md). A fixed threshold of
/// 128 KiB keeps every array above it in its own mapping, returned when it is freed (measured:
/// no slower).
fn return_freed_arrays() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: called first in main, before any thread or allocation that could race it.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

/// One line for an error and its causes, leaving out a cause whose text the
/// line already holds (an OS message wrapped with its path would print twice).
fn one_line(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for c in e.chain().skip(1) {
        let s = c.to_string();
        if !msg.contains(&s) {
            msg.push_str(": ");
            msg.push_str(&s);
        }
    }
    msg
}

fn main() {
    return_freed_arrays();
    quiet_on_closed_pipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Gen(a) => cmd::generate::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Movie(a) => cmd::movie::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Converge(a) => cmd::converge::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Partition(a) => cmd::partition::run(a),
        Command::PlotFrames(a) => cmd::frames::run(a),
        #[cfg(feature = "viewer")]
        Command::View(a) => pbvr_viewer::run(a, &cmd::info::load_with_bar),
    };
    if let Err(e) = result {
        if matches!(e.downcast_ref::<pbvr_core::Error>(), Some(pbvr_core::Error::Cancelled)) {
            eprintln!("pbvr: cancelled (nothing written)");
            std::process::exit(130);
        }
        eprintln!("pbvr: error: {}", one_line(&e));
        std::process::exit(1);
    }
}

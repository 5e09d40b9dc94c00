//! One `Frame` reused over many renders of random scenes on the CPU (docs/reliability.md,
//! "Soak"; the scenes: `common/soak.rs`): no frame may fail, and after a warm-up of
//! [`WARM`] frames neither the heap's live bytes nor the resident memory may grow by 5 % or
//! more to the end.
//!
//! Both are measured in the same state: right after the first (largest) scene is drawn again,
//! since what a frame keeps follows its last scene. The warm-up is 1,000 frames, not 100: the
//! frame's buffers keep their capacity, and the random scenes push that high-water mark up by
//! about 8 % within the first 1,000 frames, after which it stays put (the figures are in
//! docs/reliability.md, frame 100's included). The test binary fixes glibc's allocator
//! thresholds (one arena, a fixed 64 KiB mmap and trim threshold) so that the resident memory
//! follows what the process holds: with the defaults, this 6 MiB process's resident memory
//! wanders by ±2 MiB without a trend, which would hide a leak and fail a flat one.
//!
//! The normal test suite runs 2,000 frames (about 10 s);
//! `PBVR_SOAK_FRAMES=10000 cargo test -p pbvr-core --test frame_soak -- --nocapture` is the
//! full run whose figures docs/reliability.md gives.

mod common;
use common::alloc::{live, Counting};
use common::soak::{draw, frames, mib, resident, steady_allocator, Scenes, WARM};

use pbvr_core::backend::CpuBackend;
use pbvr_core::{Frame, Picture};

#[global_allocator]
static A: Counting = Counting;

#[test]
fn a_frame_reused_over_many_random_scenes_keeps_its_memory_flat() {
    steady_allocator();
    let n = frames(2000, WARM + 100);
    let mut scenes = Scenes::new(0x50A4_5EED);
    let (m0, s0) = scenes.next(0);
    let mesh0 = scenes.meshes[m0].clone();
    let mut frame = Frame::new(CpuBackend::default());
    let mut pic = Picture::filled(1, 1, [0.0; 3]);
    // (heap, resident) after the first scene again, at frame 100, at the warm-up's end, and
    // every 1,000 frames.
    let (mut at_100, mut at_warm) = ((0usize, 0u64), (0usize, 0u64));
    let mut trace = Vec::new();
    let t0 = std::time::Instant::now();
    draw(&mut frame, &mesh0, &s0, &mut pic, "frame 0");
    for i in 1..n {
        let (m, s) = scenes.next(i);
        draw(&mut frame, &scenes.meshes[m], &s, &mut pic, &format!("frame {i}"));
        let done = i + 1;
        if done == 100 || done == WARM || done.is_multiple_of(1000) || done == n {
            draw(&mut frame, &mesh0, &s0, &mut pic, &format!("the first scene again after frame {i}"));
            let now = (live(), resident());
            if done == 100 {
                at_100 = now;
            }
            if done == WARM {
                at_warm = now;
            }
            trace.push(format!("{done}: {:.3}/{:.1}", mib(now.0 as u64), mib(now.1)));
        }
    }
    let end = (live(), resident());
    eprintln!(
        "cpu: {n} frames in {:.1} s; heap/resident MiB after the first scene: frame 100 {:.3}/{:.1}, \
         frame {WARM} {:.3}/{:.1}, end {:.3}/{:.1}; by frame: {}",
        t0.elapsed().as_secs_f64(),
        mib(at_100.0 as u64),
        mib(at_100.1),
        mib(at_warm.0 as u64),
        mib(at_warm.1),
        mib(end.0 as u64),
        mib(end.1),
        trace.join(", ")
    );
    assert!(at_warm.0 > 0 && at_warm.1 > 0);
    assert!((end.0 as f64) < 1.05 * at_warm.0 as f64, "heap grew from {} to {} bytes", at_warm.0, end.0);
    assert!((end.1 as f64) < 1.05 * at_warm.1 as f64, "resident memory grew from {} to {} bytes", at_warm.1, end.1);
}

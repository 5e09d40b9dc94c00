//! One `Frame` on the GPU backend reused over many renders of random scenes
//! (docs/reliability.md, "Soak"; the scenes are pbvr-core's `tests/common/soak.rs`): no frame
//! may fail, and after a warm-up of [`WARM`] frames neither the device buffer pool
//! (`GpuStats::device_bytes`) nor the host's resident memory (which holds lavapipe's device
//! memory too) may grow by 5 % or more to the end. Both are measured right after the first
//! (largest) scene is drawn again, as in pbvr-core's CPU soak, whose test binary fixes glibc's
//! allocator parameters the same way (see there). The normal test suite runs
//! [`DEFAULT_FRAMES`] frames; `PBVR_SOAK_FRAMES=10000 cargo test -p pbvr-gpu --test frame_soak
//! -- --nocapture` is the full run whose figures docs/reliability.md gives. A missing adapter
//! fails.

// (Shared with pbvr-core's CPU soak, which uses the parts this test does not.)
#[path = "../../pbvr-core/tests/common/soak.rs"]
#[allow(dead_code)]
mod soak;
use soak::{draw, frames, mib, resident, steady_allocator, Scenes, WARM};

use pbvr_core::backend::Backend;
use pbvr_core::{Frame, Picture};
use pbvr_gpu::{GpuBackend, GpuOptions};

/// Frames of the normal test suite's run.
const DEFAULT_FRAMES: usize = 2000;

fn pool(f: &Frame<GpuBackend>) -> u64 {
    f.backend().last_stats.as_ref().map_or(0, |s| s.device_bytes)
}

#[test]
fn a_gpu_frame_reused_over_many_random_scenes_keeps_its_buffers_and_memory_flat() {
    steady_allocator();
    let n = frames(DEFAULT_FRAMES, WARM + 100);
    let backend = match GpuBackend::new(GpuOptions::default()) {
        Ok(b) => b,
        Err(e) => panic!("GPU tests need a working adapter (CI: lavapipe, WGPU_BACKEND=vulkan): {e}"),
    };
    let mut scenes = Scenes::for_gpu(0x50A4_5EED, backend.capabilities().max_layers);
    let (m0, s0) = scenes.next(0);
    let mesh0 = scenes.meshes[m0].clone();
    let mut frame = Frame::new(backend);
    let mut pic = Picture::filled(1, 1, [0.0; 3]);
    // (pool, resident) after the first scene again, at frame 100, at the warm-up's end, every
    // 1,000 frames and at the end; the pool's largest after any frame.
    let (mut at_100, mut at_warm, mut pool_max) = ((0u64, 0u64), (0u64, 0u64), 0u64);
    let mut trace = Vec::new();
    let t0 = std::time::Instant::now();
    draw(&mut frame, &mesh0, &s0, &mut pic, "frame 0");
    for i in 1..n {
        let (m, s) = scenes.next(i);
        draw(&mut frame, &scenes.meshes[m], &s, &mut pic, &format!("frame {i}"));
        pool_max = pool_max.max(pool(&frame));
        let done = i + 1;
        if done == 100 || done == WARM || done.is_multiple_of(1000) || done == n {
            draw(&mut frame, &mesh0, &s0, &mut pic, &format!("the first scene again after frame {i}"));
            let now = (pool(&frame), resident());
            if done == 100 {
                at_100 = now;
            }
            if done == WARM {
                at_warm = now;
            }
            trace.push(format!("{done}: {:.2}/{:.1}", mib(now.0), mib(now.1)));
        }
    }
    let end = (pool(&frame), resident());
    eprintln!(
        "gpu: {n} frames in {:.1} s; device pool/resident MiB after the first scene: frame 100 {:.2}/{:.1}, \
         frame {WARM} {:.2}/{:.1}, end {:.2}/{:.1}; the pool's largest {:.2} MiB; by frame: {}",
        t0.elapsed().as_secs_f64(),
        mib(at_100.0),
        mib(at_100.1),
        mib(at_warm.0),
        mib(at_warm.1),
        mib(end.0),
        mib(end.1),
        mib(pool_max),
        trace.join(", ")
    );
    assert!(at_warm.0 > 0, "the backend reports no device bytes");
    assert!((end.0 as f64) < 1.05 * at_warm.0 as f64, "the device pool grew from {} to {} bytes", at_warm.0, end.0);
    assert!((end.1 as f64) < 1.05 * at_warm.1 as f64, "resident memory grew from {} to {} bytes", at_warm.1, end.1);
}

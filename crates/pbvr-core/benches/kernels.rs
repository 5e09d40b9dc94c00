//! Criterion benches of the hot kernels: RNG + fold + interpolation per
//! particle, splat (naive one-thread, atomic, binned) on random particles,
//! resolve, counts/prefix sum, and loading a 1 M-cell VTU (generated once into
//! a temp dir). Short measurement times so `cargo bench` takes a few minutes.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use pbvr_core::backend::{Backend, CpuBackend, Draw, Lut, Output};
use pbvr_core::bench::{random_splats, splat_naive, splat_repeated, SplatBuffer, SplatKind, EMPTY};
use pbvr_core::generate::Block;
use pbvr_core::{Frame, Scene};
use pbvr_kernels::fold::fold;
use pbvr_kernels::hash::{particle_words, unit};
use std::path::Path;
use std::time::{Duration, Instant};

/// 1200×800 at l = 5.
const W: u32 = 6000;
const H: u32 = 4000;

const SCENE: &str = r#"{
  "mesh": "(generated)", "field": "marschner_lobb",
  "camera": { "position": [3.6, -4.4, 2.6], "focal_point": [0.0, 0.0, 0.0], "view_up": [0.0, 0.0, 1.0], "view_angle": 30.0 },
  "image": { "width": 1200, "height": 800, "background": [0.0, 0.0, 0.0] },
  "transfer_function": { "range": [0.0, 1.0], "colormap": "Viridis (matplotlib)",
    "opacity_points": [0.0, 0.0, 0.3, 0.0, 0.5, 0.2, 1.0, 0.6], "unit_distance": 0.1 },
  "pbvr": { "particles": 12000000, "subpixel_level": 5, "seed": 1 }
}"#;

fn config() -> Criterion {
    Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1)).sample_size(10)
}

fn generate(c: &mut Criterion) {
    let n = 1u32 << 16;
    let lut = Lut::new(0.0, 1.0, |s| [s]);
    let mut g = c.benchmark_group("generate");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("rng_fold_interpolate_accept", |b| {
        b.iter(|| {
            let mut sum = 0u32;
            for j in 0..n {
                let r = particle_words(1, 77, 0, j);
                let w = fold(unit(r[0]), unit(r[1]), unit(r[2]));
                let s = 0.1 + 0.3 * w[0] + 0.2 * w[1] + 0.4 * w[2];
                sum = sum.wrapping_add((unit(r[3]) < lut.eval(s)[0]) as u32);
            }
            black_box(sum)
        })
    });
    g.finish();
}

fn splats(c: &mut Criterion) {
    let n = 1usize << 20;
    let set = random_splats(n, W, H, 3);
    let buffer = SplatBuffer::new(W, H).expect("buffer");
    let mut naive = vec![EMPTY; (W * H) as usize];
    let mut g = c.benchmark_group("splat_1M_random_6000x4000");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("naive_1thread", |b| {
        b.iter_custom(|iters| {
            let mut t = Duration::ZERO;
            for _ in 0..iters {
                naive.fill(EMPTY);
                let s = Instant::now();
                splat_naive(&set, &mut naive);
                t += s.elapsed();
            }
            t
        })
    });
    for (name, kind) in [("atomic", SplatKind::Atomic), ("binned", SplatKind::Binned)] {
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut t = Duration::ZERO;
                for _ in 0..iters {
                    buffer.clear();
                    let s = Instant::now();
                    splat_repeated(&set, n as u64, &buffer, kind);
                    t += s.elapsed();
                }
                t
            })
        });
    }
    g.finish();
}

fn frame_stages(c: &mut Criterion) {
    let mesh = Block::with_cells(55_000).expect("block").build(&["marschner_lobb"]).expect("mesh");
    let scene = Scene::parse(SCENE, Path::new(".")).expect("scene");
    let mut frame = Frame::new(CpuBackend::default());
    frame.reuse_paper_plan = true;
    let mut backend = CpuBackend::default();
    let mut pic = pbvr_core::Picture::filled(1200, 800, [0.0; 3]);
    let mut g = c.benchmark_group("frame_55k_cells_1200x800_l5");
    frame
        .inspect(&mesh, &scene, |p| {
            let plan = p.host_plan().expect("the CPU frame's plan");
            g.throughput(Throughput::Elements(plan.cells.len() as u64));
            g.bench_function("count_prefix", |b| b.iter(|| black_box(plan.offsets(p.seed, 0).len())));
            let first = backend.draw(p, &Draw::frame(1), Output::Host(&mut pic.pixels)).expect("draw");
            g.throughput(Throughput::Elements(first.sample.candidates));
            // The prefix sum is kept after the first draw: clear + generate + splat + resolve.
            g.bench_function("generate_splat_resolve", |b| {
                b.iter(|| black_box(backend.draw(p, &Draw::frame(1), Output::Host(&mut pic.pixels))))
            });
            g.throughput(Throughput::Elements((W * H) as u64));
            g.bench_function("resolve", |b| b.iter(|| backend.resolve_last(p, 1.0, Output::Host(&mut pic.pixels))));
        })
        .expect("frame");
    g.finish();
}

fn load(c: &mut Criterion) {
    let path = std::env::temp_dir().join("pbvr-bench-1m.vtu");
    let mesh = Block::with_cells(1_000_000).expect("block").build(&["marschner_lobb"]).expect("mesh");
    pbvr_core::io::write_vtu(&path, &mesh).expect("write");
    let cells = mesh.tets.len() as u64;
    drop(mesh);
    let mut g = c.benchmark_group("load");
    g.throughput(Throughput::Elements(cells));
    g.bench_function("vtu_1M_cells", |b| {
        b.iter(|| black_box(pbvr_core::io::load(&path).expect("load").mesh.tets.len()))
    });
    g.finish();
    let _ = std::fs::remove_file(&path);
}

criterion_group! { name = benches; config = config(); targets = generate, splats, frame_stages, load }
criterion_main!(benches);

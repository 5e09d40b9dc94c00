//! `pbvr converge`: measured convergence figures (docs/quality.md). For each scene, at a
//! reduced size, renders our exact ray caster as the reference and sweeps the particle
//! renderer: ensembles (physical and paper, and physical shaded against the shaded ray
//! caster), subpixel level, p_max (paper), layers (3D superimposing), an equal-time
//! comparison, and depth enhancement; writes PNG plots
//! (plotters, bitmap backend, the bundled DejaVu Sans font), `convergence.json` and the
//! markdown tables `convergence.md` into the output folder.

use anyhow::{anyhow, Context, Result};
use pbvr_core::compare::{compare, Rgb8};
use pbvr_core::Camera;
use pbvr_core::Mode;
use pbvr_core::{raycast, Mesh, Picture, Scene};
use pbvr_core::{render, RenderOptions};
use plotters::prelude::*;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The bundled font (DejaVu Sans, licence in assets/fonts/DejaVu-LICENSE.txt).
static FONT: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font as plotters' "sans-serif" (every plot of the CLI uses it).
pub fn register_font() -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the bundled font is not a valid TrueType file"))
}

/// Arguments of `pbvr converge`.
#[derive(clap::Args)]
pub struct Args {
    /// Scene files (default: ../shared/scenes/{rfa_small,rfa,fighter}.json).
    scenes: Vec<PathBuf>,
    /// Folder for the plots, convergence.json and convergence.md.
    #[arg(long, default_value = "docs/images")]
    out_dir: PathBuf,
    /// Largest image side for the sweeps (scenes larger are scaled down, aspect kept).
    #[arg(long, default_value_t = 300)]
    max_side: u32,
    /// Fewer points (a smoke run: ensembles up to 16, no 256, coarser sweeps).
    #[arg(long)]
    quick: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// One measured render.
#[derive(Clone, Debug, serde::Serialize)]
struct Point {
    scene: String,
    sweep: &'static str,
    mode: &'static str,
    x: f64,
    psnr: f64,
    ssim: f64,
    seconds: f64,
    candidates: u64,
}

struct Case<'a> {
    name: String,
    mesh: &'a Mesh,
    scene: Scene,
    reference: Rgb8,
    raycast_s: f64,
    full_ref: Option<(PathBuf, Scene)>,
}

fn rgb8(p: &Picture) -> Rgb8 {
    Rgb8 { width: p.width, height: p.height, data: p.to_rgb8() }
}

fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Paper => "paper",
        Mode::Physical => "physical",
    }
}

impl Case<'_> {
    /// Renders `s` and compares it with this case's reference.
    fn measure(&self, s: &Scene, threads: Option<usize>, sweep: &'static str, x: f64) -> Result<Point> {
        self.measure_against(&self.reference, s, threads, sweep, x)
    }

    /// Renders `s` and compares it with `reference`.
    fn measure_against(
        &self,
        reference: &Rgb8,
        s: &Scene,
        threads: Option<usize>,
        sweep: &'static str,
        x: f64,
    ) -> Result<Point> {
        let t = Instant::now();
        let (pic, st) = render(self.mesh, s, &RenderOptions { threads })?;
        let seconds = t.elapsed().as_secs_f64();
        let m = compare(&rgb8(&pic), reference)?;
        let p = Point {
            scene: self.name.clone(),
            sweep,
            mode: mode_name(st.mode),
            x,
            psnr: m.psnr,
            ssim: m.ssim,
            seconds,
            candidates: st.candidates,
        };
        eprintln!(
            "  {:<10} {:<16} {:<8} x={:<9} PSNR {:6.2} dB  SSIM {:.4}  {:7.2} s  {:.3e} candidates",
            p.scene, p.sweep, p.mode, p.x, p.psnr, p.ssim, p.seconds, p.candidates as f64
        );
        Ok(p)
    }
}

fn with(s: &Scene, f: impl FnOnce(&mut Scene)) -> Scene {
    let mut t = s.clone();
    f(&mut t);
    t
}

fn physical(s: &Scene) -> Scene {
    with(s, |t| t.pbvr.mode = Some(Mode::Physical))
}

fn paper(s: &Scene) -> Scene {
    with(s, |t| t.pbvr.mode = Some(Mode::Paper))
}

/// Runs `pbvr converge`.
pub fn run(a: Args) -> Result<()> {
    register_font()?;
    let shared = Path::new("../shared");
    let scenes = if a.scenes.is_empty() {
        ["rfa_small", "rfa", "fighter"].iter().map(|n| shared.join(format!("scenes/{n}.json"))).collect()
    } else {
        a.scenes.clone()
    };
    std::fs::create_dir_all(&a.out_dir).with_context(|| format!("creating {}", a.out_dir.display()))?;
    let t_all = Instant::now();
    let mut points: Vec<Point> = Vec::new();
    let mut table = String::new();
    let mut loaded = Vec::new();
    for path in &scenes {
        let scene = Scene::load(path)?;
        let mut mesh = pbvr_core::io::load(scene.mesh_path()?)?.mesh;
        pbvr_core::derive::apply(&mut mesh, &scene.derived_fields)?;
        loaded.push((path.clone(), scene, mesh));
    }
    let mut cases = Vec::new();
    for (path, scene, mesh) in &loaded {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let c = scene.camera;
        let f = (a.max_side as f64 / c.width.max(c.height) as f64).min(1.0);
        let (w, h) = (((c.width as f64 * f).round() as u32).max(8), ((c.height as f64 * f).round() as u32).max(8));
        let mut small = scene.clone();
        small.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, w, h)?;
        let t = Instant::now();
        let reference = rgb8(&raycast::render(mesh, &small)?.0);
        let raycast_s = t.elapsed().as_secs_f64();
        eprintln!("{name}: {w}x{h}, ray-cast reference in {raycast_s:.2} s");
        let full = path.parent().map(|d| d.join(format!("../reference/{name}.png"))).filter(|p| p.is_file());
        let full_ref = full.map(|p| (p, scene.clone()));
        cases.push(Case { name, mesh, scene: small, reference, raycast_s, full_ref });
    }
    let th = a.threads;
    let ens_list: &[u32] = if a.quick { &[1, 4, 16] } else { &[1, 4, 16, 64, 256] };
    for (i, case) in cases.iter().enumerate() {
        let s = &case.scene;
        let first = i == 0;
        // Ensembles, physical (256 only on the first, smallest scene when time is short).
        for &e in ens_list {
            if e == 256 && !first && s.camera.width * s.camera.height > 300 * 200 {
                continue;
            }
            points.push(case.measure(&with(&physical(s), |t| t.pbvr.ensembles = e), th, "ensembles", e as f64)?);
        }
        // Shading on (the defaults: headlight, two-sided): physical mode against the shaded ray
        // caster, the same ensembles.
        let shaded = with(s, |t| t.shading = pbvr_core::scene::shading::Shading::on());
        let shaded_ref = rgb8(&raycast::render(case.mesh, &shaded)?.0);
        for &e in ens_list.iter().filter(|&&e| e <= 64) {
            let sc = with(&physical(&shaded), |t| t.pbvr.ensembles = e);
            points.push(case.measure_against(&shaded_ref, &sc, th, "shaded_ensembles", e as f64)?);
        }
        // Ensembles, paper (its limit is not the integral: a plateau is expected).
        if s.pbvr.particles.is_some() {
            for &e in ens_list.iter().filter(|&&e| e <= 64) {
                points.push(case.measure(&with(&paper(s), |t| t.pbvr.ensembles = e), th, "ensembles", e as f64)?);
            }
            // p_max, paper, 4 ensembles.
            let p0 = s.pbvr.particles.unwrap_or(1_000_000) as f64;
            for f in [0.1, 0.3, 1.0, 3.0] {
                let p = (p0 * f).round() as u64;
                let sc = with(&paper(s), |t| {
                    t.pbvr.particles = Some(p);
                    t.pbvr.ensembles = 4;
                });
                points.push(case.measure(&sc, th, "particles", p as f64)?);
            }
        }
        // Subpixel level at 4 ensembles, both modes.
        let levels: &[u32] = if a.quick { &[1, 3, 5] } else { &[1, 2, 3, 4, 5, 6] };
        for &l in levels {
            let ph = with(&physical(s), |t| {
                t.pbvr.subpixel_level = l;
                t.pbvr.ensembles = 4;
            });
            points.push(case.measure(&ph, th, "subpixel_level", l as f64)?);
            if s.pbvr.particles.is_some() {
                let pa = with(&paper(s), |t| {
                    t.pbvr.subpixel_level = l;
                    t.pbvr.ensembles = 4;
                });
                points.push(case.measure(&pa, th, "subpixel_level", l as f64)?);
            }
        }
        // Layers at 4 ensembles, physical.
        let layers: &[u32] = if a.quick { &[1, 8] } else { &[1, 2, 4, 8, 16, 32] };
        for &k in layers {
            let sc = with(&physical(s), |t| {
                t.pbvr.layers = k;
                t.pbvr.ensembles = 4;
            });
            points.push(case.measure(&sc, th, "layers", k as f64)?);
        }
        // Equal time (first scene): ensembles vs layers vs subpixel level, physical.
        if first {
            let es: &[u32] = if a.quick { &[2, 8] } else { &[2, 8, 32, 128] };
            for &e in es {
                points.push(case.measure(
                    &with(&physical(s), |t| t.pbvr.ensembles = e),
                    th,
                    "time_ensembles",
                    e as f64,
                )?);
            }
            for &k in if a.quick { &[8u32][..] } else { &[4, 8, 16, 32, 64][..] } {
                let sc = with(&physical(s), |t| {
                    t.pbvr.layers = k;
                    t.pbvr.ensembles = 8;
                });
                points.push(case.measure(&sc, th, "time_layers", k as f64)?);
            }
            for &l in if a.quick { &[4u32][..] } else { &[4, 6, 8, 11][..] } {
                let sc = with(&physical(s), |t| {
                    t.pbvr.subpixel_level = l;
                    t.pbvr.ensembles = 2;
                });
                points.push(case.measure(&sc, th, "time_subpixel", l as f64)?);
            }
        }
        // Depth enhancement: physical and paper, 16 and 64 ensembles, off and on.
        for mode in [Mode::Physical, Mode::Paper] {
            if mode == Mode::Paper && s.pbvr.particles.is_none() {
                continue;
            }
            for e in if a.quick { &[16u32][..] } else { &[16, 64][..] } {
                for de in [false, true] {
                    let sc = with(s, |t| {
                        t.pbvr.mode = Some(mode);
                        t.pbvr.ensembles = *e;
                        t.pbvr.depth_enhancement = de;
                    });
                    let sweep = if de { "depth_enh_on" } else { "depth_enh_off" };
                    points.push(case.measure(&sc, th, sweep, *e as f64)?);
                }
            }
        }
    }
    // Benchmark settings: each scene file as is, full size, against ../shared/reference.
    writeln!(table, "### PSNR at the benchmark settings (scene files as given, then physical mode; full size, vs ../shared/reference)\n")?;
    writeln!(table, "| scene | size | mode | p_max | l | ensembles | layers | time (s) | PSNR (dB) | SSIM |")?;
    writeln!(table, "|---|---|---|---|---|---|---|---|---|---|")?;
    let mut bench = Vec::new();
    for case in &cases {
        let Some((rpath, full)) = &case.full_ref else { continue };
        let reference = Rgb8::load(rpath)?;
        // As given (paper mode where p_max is set), then physical: 16 and 64 ensembles, 16 × 8 layers.
        let ph = |e: u32, k: u32| {
            with(&physical(full), |t| {
                t.pbvr.ensembles = e;
                t.pbvr.layers = k;
            })
        };
        let rows = vec![full.clone(), ph(16, 1), ph(64, 1), ph(16, 8)];
        for sc in rows {
            let t = Instant::now();
            let (pic, st) = render(case.mesh, &sc, &RenderOptions { threads: th })?;
            let secs = t.elapsed().as_secs_f64();
            let m = compare(&rgb8(&pic), &reference)?;
            writeln!(
                table,
                "| {} | {}x{} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.4} |",
                case.name,
                st.width,
                st.height,
                mode_name(st.mode),
                st.particles.map(|p| format!("{p:.0e}")).unwrap_or_else(|| "-".into()),
                st.subpixel_level,
                st.ensembles,
                st.layers,
                secs,
                m.psnr,
                m.ssim
            )?;
            eprintln!("  bench {} layers {}: PSNR {:.2} dB in {secs:.2} s", case.name, st.layers, m.psnr);
            bench.push(json!({"scene": case.name, "layers": st.layers, "mode": mode_name(st.mode), "psnr": m.psnr, "ssim": m.ssim, "seconds": secs}));
        }
    }
    // Sweep tables.
    writeln!(table, "\n### Sweeps at reduced size vs our ray caster (physical mode unless noted)\n")?;
    writeln!(table, "| scene | size | ray cast (s) | sweep | mode | x | PSNR (dB) | SSIM | time (s) | candidates |")?;
    writeln!(table, "|---|---|---|---|---|---|---|---|---|---|")?;
    for case in &cases {
        for p in points.iter().filter(|p| p.scene == case.name) {
            writeln!(
                table,
                "| {} | {}x{} | {:.2} | {} | {} | {} | {:.2} | {:.4} | {:.2} | {:.3e} |",
                p.scene,
                case.scene.camera.width,
                case.scene.camera.height,
                case.raycast_s,
                p.sweep,
                p.mode,
                p.x,
                p.psnr,
                p.ssim,
                p.seconds,
                p.candidates as f64
            )?;
        }
    }
    // Plots.
    let sel = |sweep: &str, mode: &str| -> Vec<(String, Vec<(f64, f64)>)> {
        cases
            .iter()
            .map(|c| {
                let v: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| p.scene == c.name && p.sweep == sweep && p.mode == mode)
                    .map(|p| (p.x, p.psnr))
                    .collect();
                (format!("{} {mode}", c.name), v)
            })
            .filter(|(_, v)| !v.is_empty())
            .collect()
    };
    let mut ens = sel("ensembles", "physical");
    ens.extend(sel("ensembles", "paper"));
    plot(&a.out_dir.join("psnr_ensembles.png"), "PSNR vs ensembles (vs ray caster)", "ensembles", true, &ens)?;
    let mut sub = sel("subpixel_level", "physical");
    sub.extend(sel("subpixel_level", "paper"));
    plot(
        &a.out_dir.join("psnr_subpixel_level.png"),
        "PSNR vs subpixel level (4 ensembles)",
        "subpixel level l",
        false,
        &sub,
    )?;
    let mut shade = sel("ensembles", "physical");
    for (name, v) in shade.iter_mut() {
        v.retain(|p| p.0 <= 64.0);
        *name = format!("{name}, unshaded");
    }
    shade.extend(sel("shaded_ensembles", "physical").into_iter().map(|(n, v)| (format!("{n}, shaded"), v)));
    plot(
        &a.out_dir.join("psnr_shading.png"),
        "Shading: PSNR vs ensembles against the shaded ray caster",
        "ensembles",
        true,
        &shade,
    )?;
    plot(
        &a.out_dir.join("psnr_particles.png"),
        "PSNR vs p_max (paper mode, 4 ensembles)",
        "p_max",
        true,
        &sel("particles", "paper"),
    )?;
    plot(
        &a.out_dir.join("psnr_layers.png"),
        "PSNR vs layers (physical, 4 ensembles)",
        "layers K",
        true,
        &sel("layers", "physical"),
    )?;
    if let Some(c) = cases.first() {
        let series = |sweep: &str, label: &str| {
            let v: Vec<(f64, f64)> =
                points.iter().filter(|p| p.scene == c.name && p.sweep == sweep).map(|p| (p.seconds, p.psnr)).collect();
            (label.to_string(), v)
        };
        let eq = vec![
            series("time_ensembles", "ensembles 2..128 (K=1, l as scene)"),
            series("time_layers", "layers 4..64 (8 ensembles)"),
            series("time_subpixel", "subpixel level 4..11 (2 ensembles)"),
        ];
        plot(
            &a.out_dir.join("psnr_equal_time.png"),
            &format!("{}: PSNR vs frame time (physical)", c.name),
            "seconds",
            true,
            &eq,
        )?;
        let de = vec![
            (format!("{} physical, off", c.name), de_points(&points, &c.name, "physical", "depth_enh_off")),
            (format!("{} physical, on", c.name), de_points(&points, &c.name, "physical", "depth_enh_on")),
            (format!("{} paper, off", c.name), de_points(&points, &c.name, "paper", "depth_enh_off")),
            (format!("{} paper, on", c.name), de_points(&points, &c.name, "paper", "depth_enh_on")),
        ];
        let de: Vec<_> = de.into_iter().filter(|(_, v)| !v.is_empty()).collect();
        plot(
            &a.out_dir.join("psnr_depth_enhancement.png"),
            "Depth enhancement: PSNR off vs on",
            "ensembles",
            true,
            &de,
        )?;
    }
    let total = t_all.elapsed().as_secs_f64();
    writeln!(table, "\nWhole run: {total:.0} s, {} threads.", rayon::current_num_threads())?;
    std::fs::write(a.out_dir.join("convergence.md"), &table)?;
    let js = json!({"points": points, "bench": bench, "seconds": total});
    std::fs::write(a.out_dir.join("convergence.json"), serde_json::to_string_pretty(&js)?)?;
    println!("{table}");
    Ok(())
}

fn de_points(points: &[Point], scene: &str, mode: &str, sweep: &str) -> Vec<(f64, f64)> {
    points.iter().filter(|p| p.scene == scene && p.mode == mode && p.sweep == sweep).map(|p| (p.x, p.psnr)).collect()
}

/// A line plot of PSNR (dB) against `x` for each named series.
fn plot(path: &Path, title: &str, xlabel: &str, logx: bool, series: &[(String, Vec<(f64, f64)>)]) -> Result<()> {
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).filter(|p| p.1.is_finite()).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (x0, x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let (y0, y1) = ((y0 - 1.0).floor(), (y1 + 1.0).ceil().max(39.0));
    let e = |e: &dyn std::fmt::Debug| anyhow!("plotting {}: {e:?}", path.display());
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 22)).margin(12).x_label_area_size(42).y_label_area_size(52);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(xlabel)
                .y_desc("PSNR (dB)")
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(|x| e(&x))?;
            // The 38 dB target.
            chart
                .draw_series(LineSeries::new(vec![(x0, 38.0), (x1, 38.0)], BLACK.mix(0.35)))
                .map_err(|x| e(&x))?
                .label("38 dB target")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.35)));
            for (i, (name, v)) in series.iter().enumerate() {
                let c = palette[i % palette.len()];
                let mut v: Vec<(f64, f64)> = v.iter().copied().filter(|p| p.1.is_finite()).collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                chart
                    .draw_series(LineSeries::new(v.clone(), c.stroke_width(2)))
                    .map_err(|x| e(&x))?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
                chart.draw_series(v.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(|x| e(&x))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|x| e(&x))?;
        }};
    }
    if logx {
        draw!(b.build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), y0..y1).map_err(|x| e(&x))?);
    } else {
        draw!(b.build_cartesian_2d(x0 - 0.3..x1 + 0.3, y0..y1).map_err(|x| e(&x))?);
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

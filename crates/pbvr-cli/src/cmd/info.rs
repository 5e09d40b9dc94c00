//! `pbvr info FILE [--json]`: what a file holds after loading (cells by type,
//! tetrahedra, points, fields, bounds, volume, fixes, memory, load time); a
//! field of several components is listed with its derived scalars (magnitude,
//! components: the names `render --field` takes) and their ranges.
//! `--repeat N` loads the file N times in the one process and reports each
//! load's time too (a load benchmark without process start-up; from the second
//! load on, the allocator hands back memory the first one already touched).

use anyhow::Result;
use pbvr_core::io::{self, Loaded};
use pbvr_core::paraview_component_name;
use pbvr_core::{Field, Location, Mesh};
use serde_json::{json, Value};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `pbvr info`.
#[derive(clap::Args)]
pub struct Args {
    /// Mesh file (.vtk, .vtu, .pvtu, .pvd, .msh).
    #[arg(required_unless_present = "gpu")]
    file: Option<PathBuf>,
    /// Describe the GPU adapter instead: name, backend, key tier and limits.
    #[arg(long)]
    gpu: bool,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Load the file this many times in this process (1..=1000) and report every load's time
    /// (`load_seconds_repeat` in the JSON; the rest describes the first load).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// A derived field NAME=EXPRESSION (repeatable), listed in `fields` like the loaded ones
    /// with its range and `expression` (the language: docs/scene.md, "derived_fields");
    /// `--derive-ms` of the JSON is the time its evaluation took.
    #[arg(long, value_name = "NAME=EXPR")]
    derive: Vec<String>,
}

/// Loads `file`, with an indicatif bar on stderr (terminals only) after ~0.5 s.
pub fn load_with_bar(file: &std::path::Path) -> pbvr_core::Result<Loaded> {
    if !std::io::stderr().is_terminal() {
        return io::load(file);
    }
    let t0 = std::time::Instant::now();
    let bar = indicatif::ProgressBar::hidden();
    bar.set_length(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {percent}%")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("loading {}", file.display()));
    let cb = |f: f64| {
        if t0.elapsed().as_secs_f64() > 0.5 && bar.is_hidden() {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
        bar.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64);
    };
    let r = io::load_with_progress(file, &cb);
    bar.finish_and_clear();
    r
}

/// The derived scalars of a field of several components, each with its ParaView name
/// (`NAME_Magnitude`, `NAME_X`, ...): magnitude first, then the components.
fn derived(m: &Mesh, f: &Field) -> Vec<(String, Field)> {
    m.derived_fields(f)
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            let pv = if i == 0 { "Magnitude".to_string() } else { paraview_component_name(i - 1, f.components) };
            (format!("{}_{pv}", f.name), d)
        })
        .collect()
}

/// The JSON object `pbvr info --json` prints.
pub fn to_json(l: &Loaded) -> Value {
    let m = &l.mesh;
    let r = &l.report;
    let fields: Vec<Value> = m
        .fields
        .iter()
        .map(|f| {
            let mut o = json!({
                "name": f.name,
                "location": match f.location { Location::Point => "point", Location::Cell => "cell" },
                "components": f.components,
                "min": f.min,
                "max": f.max,
                "nonfinite": f.nonfinite,
            });
            if let Some(e) = &f.expression {
                o["expression"] = json!(e);
            }
            let derived = derived(m, f);
            if let Some((_, mag)) = derived.first() {
                o["magnitude_min"] = json!(mag.min);
                o["magnitude_max"] = json!(mag.max);
                o["derived"] = derived
                    .iter()
                    .map(|(pv, d)| json!({"name": d.name, "paraview_name": pv, "min": d.min, "max": d.max, "nonfinite": d.nonfinite}))
                    .collect();
            }
            o
        })
        .collect();
    let mut v = json!({
        "points": m.points.len(),
        "cells_in": r.cells_in,
        "tetrahedra": m.tets.len(),
        "fields": fields,
        "bounds": m.bounds.vtk_bounds(),
        "volume": m.total_volume,
        "inverted_fixed": r.inverted_fixed,
        "degenerate_dropped": r.degenerate_dropped,
        "skipped_cells": r.skipped_cells,
        "memory_bytes": m.memory_bytes(),
        "load_seconds": r.load_seconds,
        "format": r.format,
        "notes": r.notes,
    });
    if let Some(s) = &r.series {
        v["series"] = s.iter().map(|(t, f)| json!({"time": t, "file": f.display().to_string()})).collect();
    }
    v
}

/// Runs `pbvr info`.
pub fn run(a: Args) -> Result<()> {
    let file = match (&a.file, a.gpu) {
        (_, true) => return crate::cmd::gpu::info(a.json),
        (Some(f), false) => f.clone(),
        (None, false) => anyhow::bail!("pbvr info needs a mesh file (or --gpu)"),
    };
    if a.repeat == 0 || a.repeat > 1000 {
        anyhow::bail!("--repeat must be in 1..=1000, got {}", a.repeat);
    }
    let mut l = load_with_bar(&file)?;
    let expressions: Vec<(String, String)> =
        a.derive.iter().map(|d| pbvr_core::derive::parse_assignment(d)).collect::<pbvr_core::Result<_>>()?;
    let t = std::time::Instant::now();
    pbvr_core::derive::apply(&mut l.mesh, &expressions)?;
    let derive_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut times = vec![l.report.load_seconds];
    for _ in 1..a.repeat {
        times.push(io::load(&file)?.report.load_seconds);
    }
    if a.json {
        let mut v = to_json(&l);
        if a.repeat > 1 {
            v["load_seconds_repeat"] = json!(times);
        }
        if !expressions.is_empty() {
            v["derive_ms"] = json!(derive_ms);
        }
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    let (m, r) = (&l.mesh, &l.report);
    println!("{} ({})", file.display(), r.format);
    let cells: Vec<String> = r.cells_in.iter().map(|(k, n)| format!("{k} {n}")).collect();
    println!("  cells in file : {}", if cells.is_empty() { "none".into() } else { cells.join(", ") });
    println!("  tetrahedra    : {}", m.tets.len());
    println!("  points        : {}", m.points.len());
    let b = m.bounds.vtk_bounds();
    println!("  bounds        : x [{}, {}]  y [{}, {}]  z [{}, {}]", b[0], b[1], b[2], b[3], b[4], b[5]);
    println!("  volume        : {}", m.total_volume);
    println!(
        "  fixed/dropped : {} inverted fixed, {} zero-volume dropped, {} non-volume cells skipped",
        r.inverted_fixed, r.degenerate_dropped, r.skipped_cells
    );
    for f in &m.fields {
        let loc = match f.location {
            Location::Point => "point",
            Location::Cell => "cell",
        };
        let nf = if f.nonfinite > 0 { format!(", {} non-finite", f.nonfinite) } else { String::new() };
        let expr = f.expression.as_ref().map(|e| format!("  = {e}")).unwrap_or_default();
        println!(
            "  field {:<20} {loc}, {} comp., [{}, {}]{nf}{expr}",
            format!("'{}'", f.name),
            f.components,
            f.min,
            f.max
        );
        for (pv, d) in derived(m, f) {
            let nf = if d.nonfinite > 0 { format!(", {} non-finite", d.nonfinite) } else { String::new() };
            println!("        {:<20} [{}, {}]{nf}  (ParaView: {pv})", format!("'{}'", d.name), d.min, d.max);
        }
    }
    if let Some(s) = &r.series {
        println!("  series        : {} steps", s.len());
        for (t, f) in s {
            println!("    t = {t}: {}", f.display());
        }
    }
    for n in &r.notes {
        println!("  note: {n}");
    }
    println!(
        "  memory        : {:.1} MB ({:.1} B/tet)",
        m.memory_bytes() as f64 / 1e6,
        m.memory_bytes() as f64 / m.tets.len().max(1) as f64
    );
    println!("  load time     : {:.3} s", r.load_seconds);
    if !expressions.is_empty() {
        println!("  derived in    : {derive_ms:.1} ms");
    }
    if a.repeat > 1 {
        let [median, min, max] = pbvr_core::bench::summary(&times);
        let label = format!("{} loads", a.repeat);
        println!("  {label:<14}: median {median:.4} s, min {min:.4} s, max {max:.4} s");
    }
    Ok(())
}

//! `pbvr`: the command line. Each subcommand lives in its own module under
//! `cmd/`; this file only parses arguments and reports errors in one line.

use clap::{Parser, Subcommand};

mod cmd;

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
    Gen(cmd::gen::Args),
    /// Load a mesh file and summarize it (counts, fields, bounds, volume, fixes).
    Info(cmd::info::Args),
    /// Render a scene file to a PNG with particles on the CPU.
    Render(cmd::render::Args),
    /// Render a built-in generated dataset (no files needed) to a PNG.
    Demo(cmd::demo::Args),
    /// Compare two PNG images: PSNR, SSIM, RMSE, mean/max error, fractions within 1 and 2 levels.
    Compare(cmd::compare::Args),
    /// Convergence figures: PSNR vs ensembles, subpixel level, p_max, layers, equal time (docs/quality.md).
    Converge(cmd::converge::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Gen(a) => cmd::gen::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Converge(a) => cmd::converge::run(a),
    };
    if let Err(e) = result {
        eprintln!("pbvr: error: {e:#}");
        std::process::exit(1);
    }
}

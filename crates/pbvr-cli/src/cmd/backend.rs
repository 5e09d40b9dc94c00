//! `--backend cpu|gpu|auto` for `render` and `bench`: turns the flag into a
//! [`Backend`] for the frame loop. `auto` takes the GPU when one is usable and
//! falls back to the CPU with a one-line notice on stderr otherwise, and from
//! the first frame the GPU refuses on (`pbvr_gpu::AutoBackend`).

use anyhow::{bail, Result};
use pbvr_core::backend::{Backend, CpuBackend, SplatKind};
use pbvr_gpu::{AutoBackend, GpuBackend, GpuOptions};

/// The backend names the flag accepts.
pub const NAMES: [&str; 3] = ["cpu", "gpu", "auto"];

/// The backend named `name` (one of [`NAMES`]), the CPU one splatting with `splat`.
pub fn choose(name: &str, splat: SplatKind) -> Result<Box<dyn Backend>> {
    match name {
        "cpu" => Ok(Box::new(CpuBackend::new(splat))),
        "gpu" => match GpuBackend::new(GpuOptions::default()) {
            Ok(b) => Ok(Box::new(b)),
            Err(e) => bail!("--backend gpu: {e}; use --backend cpu (or auto)"),
        },
        "auto" => Ok(Box::new(AutoBackend::new(GpuOptions::default(), CpuBackend::new(splat)))),
        other => bail!("--backend must be one of {}, got '{other}'", NAMES.join(", ")),
    }
}

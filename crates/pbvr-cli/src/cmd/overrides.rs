//! The flags that override a scene's `pbvr` block and image size (`--mode`, `--particles`,
//! `--subpixel-level`, `--ensembles`, `--seed`, `--layers`, `--size`, `--depth-enhancement`, `--shade`,
//! `--threads`, `--backend`), shared by `render`, `demo`, `bench` and `--mpi`; the checks
//! themselves are pbvr-core's (`pbvr_core::Overrides`).

use anyhow::{Context, Result};
use pbvr_core::scene::SceneSpec;
use pbvr_core::Scene;

/// Overrides of the scene's `pbvr` block and image size, shared by `render` and `demo`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Overrides {
    /// Density model: paper (Eq. 1 + opacity rejection) or physical (converges to the volume integral).
    #[arg(long, value_parser = ["paper", "physical"])]
    pub mode: Option<String>,
    /// p_max of Eq. 1 (paper mode).
    #[arg(long)]
    pub particles: Option<u64>,
    /// Subpixel level l (l × l subpixels per pixel), 1..=16.
    #[arg(long)]
    pub subpixel_level: Option<u32>,
    /// Passes with independent random streams, averaged.
    #[arg(long)]
    pub ensembles: Option<u32>,
    /// Seed of the random streams.
    #[arg(long)]
    pub seed: Option<u32>,
    /// Depth layers per subpixel, 1..=64 (3D superimposing, docs/superimposing.md).
    #[arg(long)]
    pub layers: Option<u32>,
    /// Image size WxH (the view angle or parallel scale is kept).
    #[arg(long)]
    pub size: Option<String>,
    /// Blend farther subpixels of a pixel towards the background (paper §3.3).
    #[arg(long)]
    pub depth_enhancement: bool,
    /// Light the particles by the field's gradient (the scene's `shading` block, or VTK's
    /// defaults: headlight, ambient 0.1, diffuse 0.7, specular 0.2, power 10; docs/rendering.md).
    #[arg(long)]
    pub shade: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Backend: cpu, gpu (wgpu compute shaders), or auto (the GPU when usable, else the CPU with
    /// a notice). Default cpu.
    #[arg(long, value_parser = crate::cmd::backend::NAMES)]
    pub backend: Option<String>,
}

impl Overrides {
    /// The knobs as pbvr-core's [`pbvr_core::Overrides`] (one definition of the checks,
    /// shared with the Python bindings); only `--size`'s `WxH` text is parsed here.
    fn core(&self) -> Result<pbvr_core::Overrides> {
        let size = match &self.size {
            Some(size) => Some(
                pbvr_core::scene::overrides::parse_size(size)
                    .with_context(|| format!("--size must be WxH (e.g. 1200x800), got '{size}'"))?,
            ),
            None => None,
        };
        Ok(pbvr_core::Overrides {
            mode: self.mode.as_deref().map(pbvr_core::scene::overrides::parse_mode).transpose()?,
            particles: self.particles,
            subpixel_level: self.subpixel_level,
            ensembles: self.ensembles,
            seed: self.seed,
            layers: self.layers,
            size,
            depth_enhancement: self.depth_enhancement,
            shade: self.shade,
        })
    }

    /// Applies the overrides to `scene`.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        Ok(self.core()?.apply(scene)?)
    }

    /// `--size WxH`, parsed and checked.
    pub fn size(&self) -> Result<Option<(u32, u32)>> {
        Ok(self.core()?.checked_size()?)
    }

    /// Applies every override but the size to a scene still to be completed (its knobs and
    /// shading).
    pub fn apply_spec(&self, spec: &mut SceneSpec) -> Result<()> {
        Ok(self.core()?.apply_spec(spec)?)
    }
}

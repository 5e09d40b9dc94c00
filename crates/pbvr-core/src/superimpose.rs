//! The 3D superimposing driver (paper §3.3; derivation in docs/superimposing.md):
//! with K = `pbvr.layers` > 1 the frame draws k(K) times the particle density
//! (physical: extinction × k via unit_distance / k; paper: p_max × k), keeps the
//! K nearest particles per subpixel ([`LayerBuffer`]) and composites them at
//! opacity β = 1/k, so the expected image stays the one-layer image (Poisson
//! particles: E[(1 − β)^N] = e^(−kβΛ) = e^(−Λ)). k is chosen so the truncated
//! remainder (1 − β)^K is at most [`REMAINDER`]; the K-th layer absorbs it.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::picture::Picture;
use crate::render::{RenderStats, Renderer, StageTimes};
use crate::resolve::layers::resolve_layers_into;
use crate::sample::SampleStats;
use crate::scene::{Mode, Scene};
use crate::splat::layers::LayerBuffer;
use std::time::Instant;

/// Bound on the weight left behind the K-th layer, (1 − 1/k)^K: half an 8-bit level.
pub const REMAINDER: f64 = 1.0 / 512.0;

/// The density factor k for K layers: the largest k with (1 − 1/k)^K ≤ [`REMAINDER`],
/// k = 1 / (1 − REMAINDER^(1/K)) (≈ K / 6.2); exactly 1 for one layer.
pub fn density_factor(layers: u32) -> f64 {
    if layers <= 1 {
        return 1.0;
    }
    1.0 / (1.0 - REMAINDER.powf(1.0 / layers as f64))
}

/// `scene` with k(K) times the particle density (unchanged for one layer).
pub fn scaled_scene(scene: &Scene) -> Result<Scene> {
    let mut s = scene.clone();
    let k = density_factor(scene.pbvr.layers);
    if k == 1.0 {
        return Ok(s);
    }
    match scene.pbvr.effective_mode() {
        Mode::Physical => s.transfer_function.unit_distance /= k,
        Mode::Paper => {
            let p = scene.pbvr.particles.ok_or_else(|| Error::Refused("paper mode needs pbvr.particles".into()))?;
            s.pbvr.particles = Some(((p as f64) * k).round() as u64);
            s.pbvr.mode = Some(Mode::Paper);
        }
    }
    Ok(s)
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Renders `scene` (with `pbvr.layers` > 1) of `mesh` by 3D superimposing.
pub fn render_layered(mesh: &Mesh, scene: &Scene) -> Result<(Picture, RenderStats)> {
    let t0 = Instant::now();
    let layers = scene.pbvr.layers;
    let k = density_factor(layers);
    let field = mesh.field(&scene.field)?;
    let scaled = scaled_scene(scene)?;
    let r = Renderer::new(mesh, &scaled, &field)?;
    let buffer = LayerBuffer::new(r.view.width, r.view.height, layers)?;
    let mut stages = StageTimes { prepare: ms(t0), ..Default::default() };
    let cam = &scene.camera;
    let mut pic = Picture::filled(cam.width, cam.height, [0.0; 3]);
    let ens = scene.pbvr.ensembles.max(1);
    let mut st = SampleStats::default();
    let beta = (1.0 / k) as f32;
    for e in 0..ens {
        let t = Instant::now();
        if e > 0 {
            buffer.clear();
        }
        st = st + r.splat(e, &buffer);
        stages.sample_splat += ms(t);
        let t = Instant::now();
        resolve_layers_into(
            &buffer,
            r.view.level,
            beta,
            &r.colors,
            r.background,
            r.depth_enhancement,
            1.0 / ens as f32,
            &mut pic.pixels,
        );
        stages.resolve += ms(t);
    }
    let frame_ms = ms(t0);
    let stats = r.stats(scene, ens, layers, st, stages, frame_ms);
    Ok((pic, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn density_factor_bounds_the_remainder() {
        assert_eq!(density_factor(1), 1.0);
        for k in 2..=64 {
            let f = density_factor(k);
            let rem = (1.0 - 1.0 / f).powi(k as i32);
            assert!((rem - REMAINDER).abs() < 1e-12, "K = {k}: remainder {rem}");
            assert!(f > 1.0 && f < k as f64 / 5.0 + 1.0, "K = {k}: k = {f}");
        }
    }
}

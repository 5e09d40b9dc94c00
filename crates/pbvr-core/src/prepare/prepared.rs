//! The prepared frame ([`Prepared`]): everything a backend needs to draw one
//! frame of a scene — the subpixel view, the per-cell plan (borrowed from the
//! frame's plan cache or made for the view), the scalar source, the lookup
//! tables, and the settings (seed, layers, depth enhancement, background) —
//! plus the frame's controls (cancel flag, progress, allocation probe).

use super::{Lut, Plan, PlanCache, Scalars, View};
use crate::mesh::Mesh;
use crate::scene::Mode;
use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Progress, cancellation and measurement hooks of a frame (all optional).
#[derive(Clone, Copy, Default)]
pub struct Control<'a> {
    /// Set (by another thread, e.g. on Ctrl-C) to stop the frame: it ends with
    /// [`crate::Error::Cancelled`] and no picture.
    pub cancel: Option<&'a AtomicBool>,
    /// Called with the fraction of the frame's candidates done (0..1), from worker threads.
    pub progress: Option<&'a (dyn Fn(f64) + Sync)>,
    /// Heap allocations so far (the caller's counting allocator), read around each stage.
    pub allocations: Option<&'a (dyn Fn() -> u64 + Sync)>,
}

impl std::fmt::Debug for Control<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Control")
            .field("cancel", &self.cancel.map(|c| c.load(Ordering::Relaxed)))
            .field("progress", &self.progress.is_some())
            .field("allocations", &self.allocations.is_some())
            .finish()
    }
}

impl Control<'_> {
    /// Whether the frame was asked to stop.
    #[inline]
    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// Heap allocations so far (0 without a probe).
    #[inline]
    pub fn allocations(&self) -> u64 {
        self.allocations.map_or(0, |f| f())
    }
}

/// Candidates done across the ensembles of a frame, for [`Control::progress`].
#[derive(Debug, Default)]
pub struct Progress {
    /// Candidates generated so far.
    pub done: AtomicU64,
    /// Candidates of the whole frame (expected).
    pub total: f64,
}

/// A frame ready to be drawn by a backend.
#[derive(Debug)]
pub struct Prepared<'a> {
    /// The mesh drawn.
    pub mesh: &'a Mesh,
    /// The subpixel view (camera fitted to the mesh).
    pub view: View,
    /// The view's per-cell plan (borrowed from the frame's plan cache, or made for this view);
    /// `None` for a backend that plans views itself (`Backend::plans_views`) from `cache`.
    pub plan: Option<Cow<'a, Plan>>,
    /// The view-independent plan cache the plan comes from.
    pub cache: &'a PlanCache,
    /// Scalar source: the opacity field (Eq. 1, the opacity bounds, the acceptance).
    pub scalars: Scalars<'a>,
    /// The colour field when the scene colours by another field than `scalars`
    /// (`color_field`): the particles carry it into the key. `None`: `scalars` colour too.
    pub color_scalars: Option<Scalars<'a>>,
    /// Paper: opacity a(s); physical: extinction τ(s).
    pub weight: &'a Lut<1>,
    /// Colour table.
    pub colors: &'a Lut<3>,
    /// Shading (the scene's `shading` block on): the particles carry normals and the resolve
    /// lights them. `None`: unshaded.
    pub shading: Option<super::lighting::FrameShading<'a>>,
    /// Background, linear RGB.
    pub background: [f32; 3],
    /// Seed of the random streams.
    pub seed: u32,
    /// Depth enhancement (ζ) at resolve.
    pub depth_enhancement: bool,
    /// Depth layers per subpixel (3D superimposing; 1 = nearest only).
    pub layers: u32,
    /// Opacity of one particle when compositing layers (1/k; 1 for one layer).
    pub beta: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Hooks.
    pub control: Control<'a>,
    /// Progress over the frame's ensembles.
    pub progress: &'a Progress,
}

impl Prepared<'_> {
    /// Density model of the plan.
    pub fn mode(&self) -> Mode {
        self.cache.mode()
    }

    /// The view's plan made on the host; an internal error for a backend that plans views
    /// itself (it was given none).
    pub fn host_plan(&self) -> crate::Result<&Plan> {
        self.plan.as_deref().ok_or_else(|| {
            crate::Error::Internal("this frame has no host plan: its backend plans views on its device".into())
        })
    }

    /// What the sampler needs for shading: the gradients and the normal rule.
    pub fn normals(&self) -> Option<(&super::gradient::Gradients, pbvr_kernels::shade::Normals)> {
        self.shading.map(|s| (s.gradients, s.normals))
    }

    /// How the resolve colours a subpixel's particle.
    pub fn palette(&self) -> crate::resolve::Palette<'_> {
        crate::resolve::Palette { colors: self.colors, shading: self.shading.as_ref() }
    }

    /// Reports `n` more candidates done to the progress hook.
    #[inline]
    pub fn advance(&self, n: u64) {
        if let Some(p) = self.control.progress {
            let done = self.progress.done.fetch_add(n, Ordering::Relaxed) + n;
            p((done as f64 / self.progress.total.max(1.0)).min(1.0));
        }
    }
}

//! `--backend auto`: the GPU while it can draw the frames asked of it, the CPU
//! from the first refusal on. [`AutoBackend`] opens the GPU when it can (a
//! missing adapter gives the CPU at once, with a note), and when the GPU
//! refuses a frame — a device limit, layers its atomics cannot keep, a view
//! that splits into more pieces than a binding holds, a lost device — it says
//! so in one line on stderr, switches to the CPU for good and asks the frame
//! loop to prepare and draw the frame again ([`Backend::fall_back`]). Errors
//! of the scene or mesh are the caller's and are returned as they are.

use crate::error::GpuError;
use crate::{GpuBackend, GpuOptions};
use pbvr_core::backend::{Backend, Capabilities, CpuBackend, Draw, DrawStats, Output, Prepared};

/// The GPU until it refuses, then the CPU.
pub struct AutoBackend {
    gpu: Option<GpuBackend>,
    cpu: CpuBackend,
    /// The refusal that made it fall back, once it did.
    refusal: Option<String>,
    /// Whether the last GPU error was a refusal the CPU can take over.
    pending: bool,
}

impl AutoBackend {
    /// The GPU when an adapter opens (else the CPU, with a note on stderr), `cpu` after.
    pub fn new(options: GpuOptions, cpu: CpuBackend) -> AutoBackend {
        match GpuBackend::new(options) {
            Ok(gpu) => AutoBackend { gpu: Some(gpu), cpu, refusal: None, pending: false },
            Err(e) => {
                eprintln!("pbvr: note: --backend auto: {e}; rendering on the CPU");
                AutoBackend { gpu: None, cpu, refusal: Some(e.to_string()), pending: false }
            }
        }
    }

    /// A backend on an open GPU (falling back to `cpu` on its first refusal).
    pub fn on(gpu: GpuBackend, cpu: CpuBackend) -> AutoBackend {
        AutoBackend { gpu: Some(gpu), cpu, refusal: None, pending: false }
    }

    /// The GPU backend while it draws (`None` once fallen back).
    pub fn gpu_mut(&mut self) -> Option<&mut GpuBackend> {
        self.gpu.as_mut()
    }

    /// Why it fell back to the CPU, if it did.
    pub fn refusal(&self) -> Option<&str> {
        self.refusal.as_deref()
    }

    /// Turns a GPU error into the frame's: a refusal is remembered for [`Backend::fall_back`].
    fn gpu_error(&mut self, e: GpuError) -> pbvr_core::Error {
        self.pending = !matches!(e, GpuError::Core(_));
        crate::to_core(e)
    }
}

impl Backend for AutoBackend {
    fn capabilities(&self) -> Capabilities {
        match &self.gpu {
            Some(g) => g.capabilities(),
            None => self.cpu.capabilities(),
        }
    }

    fn plans_views(&self) -> bool {
        self.gpu.as_ref().is_some_and(|g| g.plans_views())
    }

    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        self.pending = false;
        let Some(gpu) = self.gpu.as_mut() else { return self.cpu.draw(frame, draw, out) };
        let r = match out {
            Output::Host(acc) => gpu.draw_host(frame, draw, acc),
            Output::Resident => gpu.draw_resident(frame, draw),
        };
        r.map_err(|e| self.gpu_error(e))
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        match self.gpu.as_mut() {
            Some(g) => g.resolve_last(frame, weight, out),
            None => self.cpu.resolve_last(frame, weight, out),
        }
    }

    fn read_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        match self.gpu.as_mut() {
            Some(g) => g.read_picture(scale, out),
            None => self.cpu.read_picture(scale, out),
        }
    }

    fn request_picture(&mut self, scale: f32) -> pbvr_core::Result<()> {
        match self.gpu.as_mut() {
            Some(g) => g.request_picture(scale),
            None => self.cpu.request_picture(scale),
        }
    }

    fn poll_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<bool> {
        match self.gpu.as_mut() {
            Some(g) => g.poll_picture(scale, out),
            None => self.cpu.poll_picture(scale, out),
        }
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }

    fn fall_back(&mut self, error: &pbvr_core::Error) -> bool {
        if !std::mem::take(&mut self.pending) || self.gpu.is_none() {
            return false;
        }
        eprintln!("pbvr: note: --backend auto: {error}; drawing on the CPU from here on");
        self.refusal = Some(error.to_string());
        self.gpu = None;
        true
    }
}

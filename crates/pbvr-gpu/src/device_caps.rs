//! Device and capability setup: the instance (backends from `WGPU_BACKEND`,
//! else Vulkan, Metal and DX12 — never a silent GL fallback), the adapter, the
//! device opened with the adapter's own limits (wgpu's defaults would cap
//! buffers at 256 MiB), and the documented key tier the adapter allows:
//!
//! - [`Tier::Key64`]: 64-bit subpixel keys (`pbvr_kernels::key::pack64`, exact depth and
//!   scalar, the CPU's key) with 64-bit atomic max, on adapters with `SHADER_INT64` and
//!   `SHADER_INT64_ATOMIC_MIN_MAX` (Vulkan, DX12, Metal, lavapipe);
//! - [`Tier::Key32`]: the portable 32-bit key (`pack32`: 20-bit depth step | 12-bit colour
//!   table index) with 32-bit atomics, everywhere (WebGPU has no 64-bit atomics).
//!
//! Both store the complement of the key so that an empty subpixel is 0 (a buffer clear)
//! and the nearest particle wins by atomic max.

use crate::error::{GpuError, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The subpixel key a device uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Tier {
    /// u64 key `depth bits << 32 | scalar bits`, 64-bit atomics: the CPU's picture.
    Key64,
    /// u32 key `depth step << 12 | colour index`, 32-bit atomics: portable, quantised.
    Key32,
}

impl Tier {
    /// Bytes per subpixel.
    pub fn key_bytes(self) -> u64 {
        match self {
            Tier::Key64 => 8,
            Tier::Key32 => 4,
        }
    }

    /// Name as `pbvr info --gpu` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Tier::Key64 => "key64 (u64 atomic max: exact depth and scalar)",
            Tier::Key32 => "key32 (u32 atomic max: 20-bit depth step, 12-bit colour index)",
        }
    }
}

/// Where the passes read the frame's, group's and band's parameters (`FrameParams`,
/// `GroupParams`, `BandParams` of frame.wgsl) from: one documented choice per device.
///
/// - [`ParamSpace::Storage`]: read-only storage buffers, where the device allows the 11
///   storage buffers the splat pass then binds (native Vulkan, Metal, DX12). Lavapipe
///   specialises its shaders on uniform values, so uniforms there recompile the passes at
///   every camera move; storage does not.
/// - [`ParamSpace::Uniform`]: uniform buffers, so that the splat pass binds 8 storage
///   buffers — WebGPU's default limit (Chrome's SwiftShader adapter offers 10).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamSpace {
    /// Read-only storage buffers.
    Storage,
    /// Uniform buffers.
    Uniform,
}

impl ParamSpace {
    /// Storage buffers the splat pass binds in one stage with the parameters here (tables,
    /// offsets, entries, tetrahedra, scalars, points, counters and keys, plus the three
    /// parameters when they are storage).
    pub fn storage_per_stage(self) -> u32 {
        match self {
            ParamSpace::Storage => 11,
            ParamSpace::Uniform => 8,
        }
    }

    /// The choice for a device with `limits`: storage where it fits, else uniforms.
    pub fn for_limits(limits: &wgpu::Limits) -> ParamSpace {
        if limits.max_storage_buffers_per_shader_stage >= ParamSpace::Storage.storage_per_stage() {
            ParamSpace::Storage
        } else {
            ParamSpace::Uniform
        }
    }
}

/// How to open the device.
#[derive(Clone, Copy, Debug, Default)]
pub struct GpuOptions {
    /// Force a tier (Key32 works everywhere; Key64 is refused when the adapter lacks it).
    pub tier: Option<Tier>,
    /// Longest wait for one submission (default 120 s).
    pub timeout: Option<Duration>,
    /// Bind at most this many bytes per storage binding (below the device's limit: tests
    /// of the chunking, or a safety margin).
    pub max_binding: Option<u64>,
    /// Force where the passes read their parameters (default: [`ParamSpace::for_limits`]);
    /// tests run the uniform choice of the browser on a native device.
    pub params: Option<ParamSpace>,
}

/// What the device offers, as the backend uses it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DeviceCaps {
    /// Adapter name.
    pub adapter: String,
    /// wgpu backend (vulkan, metal, dx12, ...).
    pub backend: String,
    /// Driver and its version.
    pub driver: String,
    /// Device type (discrete, integrated, cpu, ...).
    pub device_type: String,
    /// The key tier chosen.
    pub tier: Tier,
    /// Whether the adapter could do [`Tier::Key64`].
    pub key64_supported: bool,
    /// Whether per-pass GPU timestamps are available.
    pub timestamps: bool,
    /// Whether the key64 tier can keep K layers (64-bit atomics that return their old
    /// value, `SHADER_INT64_ATOMIC_ALL_OPS`); key32 always can.
    pub layers64: bool,
    /// Largest storage buffer binding, bytes.
    pub max_storage_binding: u64,
    /// Largest buffer, bytes.
    pub max_buffer: u64,
    /// Workgroups per dispatch dimension.
    pub max_workgroups_per_dim: u32,
    /// Storage buffers per shader stage.
    pub max_storage_buffers_per_stage: u32,
    /// Where the passes read their parameters.
    pub params: ParamSpace,
}

/// An open device with its queue and capabilities.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What it offers.
    pub caps: DeviceCaps,
    /// Longest wait for one submission.
    pub timeout: Duration,
    max_binding: Option<u64>,
    lost: Arc<AtomicBool>,
    lost_reason: Arc<Mutex<String>>,
    /// In the browser, where nothing may wait on the device: the first error a popped scope
    /// caught after its step returned, reported by the next step ([`Scope::pop`]).
    #[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
    deferred: Arc<Mutex<Option<GpuError>>>,
}

/// The features of [`Tier::Key64`].
const KEY64_FEATURES: wgpu::Features = wgpu::Features::SHADER_INT64.union(wgpu::Features::SHADER_INT64_ATOMIC_MIN_MAX);

/// The backends asked for: `WGPU_BACKEND` when set, else the primary native ones.
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12)
}

impl Gpu {
    /// Opens the default adapter (high performance) on the backends of `WGPU_BACKEND`
    /// (vulkan, metal, dx12 by default).
    pub fn new(options: GpuOptions) -> Result<Gpu> {
        pollster::block_on(Gpu::open(options))
    }

    async fn open(options: GpuOptions) -> Result<Gpu> {
        let backends = backends();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: None,
                apply_limit_buckets: false,
            })
            .await
            .map_err(|e| GpuError::NoAdapter { backends: format!("{backends:?}"), detail: format!(": {e}") })?;
        let desc = Gpu::device_descriptor(&adapter, options)?;
        let (device, queue) = adapter
            .request_device(&desc)
            .await
            .map_err(|source| GpuError::RequestDevice { adapter: adapter.get_info().name, source })?;
        Gpu::from_device(&adapter, device, queue, options)
    }

    /// The tier `options` and `adapter` allow, whether the adapter could do [`Tier::Key64`],
    /// and whether it has timestamps.
    fn tier_of(adapter: &wgpu::Adapter, options: GpuOptions) -> Result<(Tier, bool, bool)> {
        let features = adapter.features();
        let key64_supported = features.contains(KEY64_FEATURES);
        let tier = match options.tier {
            Some(Tier::Key64) if !key64_supported => {
                return Err(GpuError::Unsupported {
                    what: format!("64-bit keys on '{}' (no SHADER_INT64_ATOMIC_MIN_MAX)", adapter.get_info().name),
                    advice: "use the key32 tier",
                })
            }
            Some(t) => t,
            None if key64_supported => Tier::Key64,
            None => Tier::Key32,
        };
        Ok((tier, key64_supported, features.contains(wgpu::Features::TIMESTAMP_QUERY)))
    }

    /// The device this backend needs on `adapter`: the features of the tier `options` allow
    /// (and timestamps when offered) and the adapter's own limits. A caller that opens the
    /// device itself — the viewer, whose window shares it — asks with this descriptor and
    /// then calls [`Gpu::from_device`].
    pub fn device_descriptor(adapter: &wgpu::Adapter, options: GpuOptions) -> Result<wgpu::DeviceDescriptor<'static>> {
        let (tier, _, timestamps) = Gpu::tier_of(adapter, options)?;
        let mut required = wgpu::Features::empty();
        if tier == Tier::Key64 {
            required |= KEY64_FEATURES;
            if adapter.features().contains(wgpu::Features::SHADER_INT64_ATOMIC_ALL_OPS) {
                required |= wgpu::Features::SHADER_INT64_ATOMIC_ALL_OPS;
            }
        }
        // Per-pass timestamps natively; not in the browser, whose frames are never timed per pass.
        if timestamps && !cfg!(target_arch = "wasm32") {
            required |= wgpu::Features::TIMESTAMP_QUERY;
        }
        Ok(wgpu::DeviceDescriptor {
            label: Some("pbvr"),
            required_features: required,
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        })
    }

    /// Wraps a device opened on `adapter` (with [`Gpu::device_descriptor`], or by a caller
    /// that shares it, such as a window): the tier is the one `options` allow among the
    /// features the device was opened with, and its limits are the device's own. The device
    /// stays usable by the caller (wgpu handles are shared references).
    pub fn from_device(
        adapter: &wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
        options: GpuOptions,
    ) -> Result<Gpu> {
        let info = adapter.get_info();
        let (wanted, key64_supported, _) = Gpu::tier_of(adapter, options)?;
        let features = device.features();
        let tier = match wanted {
            Tier::Key64 if !features.contains(KEY64_FEATURES) => {
                if options.tier == Some(Tier::Key64) {
                    return Err(GpuError::Unsupported {
                        what: format!(
                            "64-bit keys on a device of '{}' opened without SHADER_INT64_ATOMIC_MIN_MAX",
                            info.name
                        ),
                        advice: "open the device with Gpu::device_descriptor, or use the key32 tier",
                    });
                }
                Tier::Key32
            }
            t => t,
        };
        let timestamps = features.contains(wgpu::Features::TIMESTAMP_QUERY);
        let layers64 = tier == Tier::Key64 && features.contains(wgpu::Features::SHADER_INT64_ATOMIC_ALL_OPS);
        let limits = device.limits();
        let lost = Arc::new(AtomicBool::new(false));
        let lost_reason = Arc::new(Mutex::new(String::new()));
        {
            let (lost, reason) = (lost.clone(), lost_reason.clone());
            device.set_device_lost_callback(move |r, msg| {
                if let Ok(mut s) = reason.lock() {
                    *s = format!("{r:?}: {msg}");
                }
                lost.store(true, Ordering::SeqCst);
            });
        }
        // Errors outside an error scope would panic in wgpu's default handler; every step of
        // this crate runs inside scopes, so what lands here is logged, not fatal.
        device.on_uncaptured_error(Arc::new(|e| {
            #[cfg(not(target_arch = "wasm32"))]
            eprintln!("pbvr-gpu: uncaptured wgpu error: {e}");
            #[cfg(target_arch = "wasm32")]
            web_sys::console::error_1(&format!("pbvr-gpu: uncaptured wgpu error: {e}").into());
        }));
        let caps = DeviceCaps {
            adapter: info.name.clone(),
            backend: format!("{:?}", info.backend).to_lowercase(),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            device_type: format!("{:?}", info.device_type).to_lowercase(),
            tier,
            key64_supported,
            timestamps,
            layers64,
            max_storage_binding: limits.max_storage_buffer_binding_size,
            max_buffer: limits.max_buffer_size,
            max_workgroups_per_dim: limits.max_compute_workgroups_per_dimension,
            max_storage_buffers_per_stage: limits.max_storage_buffers_per_shader_stage,
            params: options.params.unwrap_or_else(|| ParamSpace::for_limits(&limits)),
        };
        Ok(Gpu {
            device,
            queue,
            caps,
            timeout: options.timeout.unwrap_or(Duration::from_secs(120)),
            max_binding: options.max_binding,
            lost,
            lost_reason,
            deferred: Arc::new(Mutex::new(None)),
        })
    }

    /// Waits for all submitted work (bounded by the timeout); device loss is an error.
    pub fn wait(&self, during: &'static str) -> Result<()> {
        self.check_lost()?;
        match self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(self.timeout) }) {
            Ok(_) => self.check_lost(),
            Err(wgpu::PollError::Timeout) => Err(GpuError::Timeout { during, seconds: self.timeout.as_secs() }),
            Err(e) => {
                self.check_lost()?;
                Err(GpuError::DeviceLost { reason: e.to_string() })
            }
        }
    }

    /// An error when the device has been lost.
    pub fn check_lost(&self) -> Result<()> {
        if self.lost.load(Ordering::SeqCst) {
            let reason = self.lost_reason.lock().map(|s| s.clone()).unwrap_or_default();
            return Err(GpuError::DeviceLost { reason });
        }
        Ok(())
    }

    /// Runs `f` inside out-of-memory and validation error scopes; their errors become
    /// [`GpuError::OutOfMemory`] and [`GpuError::Validation`].
    pub fn scoped<T>(&self, during: &'static str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let scope = Scope::push(self);
        let r = f();
        scope.pop(self, during)?;
        r
    }

    /// Storage bytes one binding may hold (a multiple of 256).
    pub fn binding_limit(&self) -> u64 {
        let cap = self.caps.max_storage_binding.min(self.caps.max_buffer);
        self.max_binding.map_or(cap, |m| m.min(cap)).max(256) & !255
    }
}

/// Out-of-memory and validation error scopes around a step that needs `&mut` access
/// beside the device ([`Gpu::scoped`] for closures).
pub struct Scope {
    oom: wgpu::ErrorScopeGuard,
    val: wgpu::ErrorScopeGuard,
}

impl Scope {
    /// Pushes the scopes on `gpu`'s device.
    pub fn push(gpu: &Gpu) -> Scope {
        let oom = gpu.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        Scope { oom, val }
    }

    /// Pops them: an error caught, or device loss, becomes a [`GpuError`]. Natively this
    /// waits for the scopes' results. In the browser nothing may block on the device: the
    /// scopes are popped at once and their results, when they come, are kept for the next
    /// step on `gpu` to report (so a failed frame is reported one step late, never lost).
    pub fn pop(self, gpu: &Gpu, during: &'static str) -> Result<()> {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let v = pollster::block_on(self.val.pop());
            let o = pollster::block_on(self.oom.pop());
            gpu.check_lost()?;
            Scope::error_of(o, v, during).map_or(Ok(()), Err)
        }
        #[cfg(target_arch = "wasm32")]
        {
            let (v, o) = (self.val.pop(), self.oom.pop());
            let slot = Arc::clone(&gpu.deferred);
            wasm_bindgen_futures::spawn_local(async move {
                let (v, o) = (v.await, o.await);
                if let Some(e) = Scope::error_of(o, v, during) {
                    web_sys::console::error_1(&format!("pbvr-gpu: {e}").into());
                    if let Ok(mut s) = slot.lock() {
                        s.get_or_insert(e);
                    }
                }
            });
            gpu.check_lost()?;
            match gpu.deferred.lock().ok().and_then(|mut s| s.take()) {
                Some(e) => Err(e),
                None => Ok(()),
            }
        }
    }

    /// The error of a scope's results (out of memory first).
    fn error_of(oom: Option<wgpu::Error>, val: Option<wgpu::Error>, during: &'static str) -> Option<GpuError> {
        if let Some(e) = oom {
            return Some(GpuError::OutOfMemory { during, message: e.to_string() });
        }
        val.map(|e| GpuError::Validation { during, message: e.to_string() })
    }
}

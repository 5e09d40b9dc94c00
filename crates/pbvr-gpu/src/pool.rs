//! Buffers reused across frames: a [`Pool`] keeps one buffer per role and
//! grows it (never shrinks) when a frame needs more, so a steady frame loop
//! allocates nothing on the device; its generation tells the bind groups made
//! against its buffers when they are stale. Also the blocking read-back helper
//! of the standalone checks (prefix sum, kernel probe).

use crate::device_caps::Gpu;
use crate::error::{GpuError, Result};
use std::collections::HashMap;

/// A new buffer of `size` bytes (at least 16, rounded up to 16).
pub(crate) fn plain(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16).next_multiple_of(16),
        usage,
        mapped_at_creation: false,
    })
}

/// One buffer per role, grown on demand.
#[derive(Default)]
pub struct Pool {
    buffers: HashMap<&'static str, wgpu::Buffer>,
    generation: u64,
}

impl Pool {
    /// The buffer of `role` with room for `size` bytes and `usage` (made or grown by ~1.25×).
    pub fn get(
        &mut self,
        device: &wgpu::Device,
        role: &'static str,
        size: u64,
        usage: wgpu::BufferUsages,
    ) -> &wgpu::Buffer {
        let size = size.max(16).next_multiple_of(256);
        let fits = self.buffers.get(role).is_some_and(|b| b.size() >= size && b.usage().contains(usage));
        if !fits {
            let grown = (size + size / 4).next_multiple_of(256);
            let usage = usage | self.buffers.get(role).map_or(wgpu::BufferUsages::empty(), |b| b.usage());
            self.buffers.insert(role, plain(device, role, grown, usage));
            self.generation += 1;
        }
        &self.buffers[role]
    }

    /// Changes whenever a buffer is made or replaced: bind groups of an older generation
    /// name buffers that may be gone.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The buffer of `role`, if made.
    pub fn peek(&self, role: &'static str) -> Option<&wgpu::Buffer> {
        self.buffers.get(role)
    }

    /// Device bytes held.
    pub fn bytes(&self) -> u64 {
        self.buffers.values().map(|b| b.size()).sum()
    }
}

/// Reads `len` bytes at `offset` of `src` (COPY_SRC) back as u32 words, waiting at most the
/// device's timeout.
pub(crate) fn read_u32(gpu: &Gpu, src: &wgpu::Buffer, offset: u64, len: u64, what: &'static str) -> Result<Vec<u32>> {
    let bytes = read_bytes(gpu, src, offset, len, what)?;
    Ok(bytemuck::pod_collect_to_vec(&bytes))
}

/// Reads `len` bytes at `offset` of `src` back.
pub(crate) fn read_bytes(gpu: &Gpu, src: &wgpu::Buffer, offset: u64, len: u64, what: &'static str) -> Result<Vec<u8>> {
    let d = &gpu.device;
    let size = len.next_multiple_of(4).max(4);
    let staging = plain(d, "readback", size, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
    let mut enc = d.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(src, offset, &staging, 0, size);
    gpu.queue.submit([enc.finish()]);
    map_wait(gpu, &staging, len, what, what)
}

/// Maps `staging` for reading and waits for it (at most the device's timeout, `during` naming
/// the wait); returns its first `len` bytes ([`take_mapped`]).
pub(crate) fn map_wait(
    gpu: &Gpu,
    staging: &wgpu::Buffer,
    len: u64,
    during: &'static str,
    what: &'static str,
) -> Result<Vec<u8>> {
    let size = len.next_multiple_of(4).max(4);
    let (tx, rx) = std::sync::mpsc::channel();
    staging.slice(0..size).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    gpu.wait(during)?;
    match rx.try_recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(GpuError::Readback { what, message: e.to_string() }),
        Err(_) => return Err(GpuError::Readback { what, message: "the map callback did not run".into() }),
    }
    take_mapped(staging, len, what)
}

/// The first `len` bytes of `staging`, mapped for reading over `len` rounded up to 4 bytes:
/// copied out, and `staging` unmapped.
pub(crate) fn take_mapped(staging: &wgpu::Buffer, len: u64, what: &'static str) -> Result<Vec<u8>> {
    let size = len.next_multiple_of(4).max(4);
    let view = staging
        .slice(0..size)
        .get_mapped_range()
        .map_err(|e| GpuError::Readback { what, message: format!("{e:?}") })?;
    let mut out = view.to_vec();
    drop(view);
    staging.unmap();
    out.truncate(len as usize);
    Ok(out)
}

//! GPU timestamps per pass (`TIMESTAMP_QUERY`, where the adapter has it): each
//! compute pass of a frame writes a begin and an end timestamp; at the frame's
//! end the ticks are resolved into a buffer that the frame copies beside its
//! picture and counters, so reading them costs no wait of its own. Timestamps
//! may be reordered or reset by the driver, so a pass whose end precedes its
//! begin counts 0 (clamped); benches take medians over frames.

use crate::device_caps::Gpu;

/// GPU milliseconds per pass kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PassTimes {
    /// Per view: projection, plan and frustum split.
    pub plan: f64,
    /// Per-entry counts.
    pub count: f64,
    /// Prefix sum.
    pub scan: f64,
    /// Generate + reject + project + splat.
    pub splat: f64,
    /// Resolve (and the frame's presentation).
    pub resolve: f64,
}

/// Which pass a timestamp pair belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PassKind {
    /// Projection, plan, split.
    Plan,
    /// Per-entry counts.
    Count,
    /// Prefix sum.
    Scan,
    /// Generate + splat.
    Splat,
    /// Resolve, presentation.
    Resolve,
}

/// Timestamps a frame may write (pairs: half as many passes).
pub const QUERIES: u32 = 512;

/// The query set and its resolve buffer.
pub struct Timer {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    /// Kinds of the pairs written this frame, in order.
    pairs: Vec<PassKind>,
    period_ns: f64,
}

impl Timer {
    /// A timer on `gpu` (which has `TIMESTAMP_QUERY`).
    pub fn new(gpu: &Gpu) -> Timer {
        let d = &gpu.device;
        let set = d.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: QUERIES,
        });
        let u = wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC;
        let resolve = crate::pool::plain(d, "timestamps", QUERIES as u64 * 8, u);
        Timer { set, resolve, pairs: Vec::new(), period_ns: gpu.queue.get_timestamp_period() as f64 }
    }

    /// Starts a frame (forgets the last one's pairs).
    pub fn begin(&mut self) {
        self.pairs.clear();
    }

    /// The timestamp writes of the next pass, `None` once the query set is full.
    pub fn writes(&mut self, kind: PassKind) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        let i = self.pairs.len() as u32 * 2;
        if i + 2 > QUERIES {
            return None;
        }
        self.pairs.push(kind);
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(i),
            end_of_pass_write_index: Some(i + 1),
        })
    }

    /// Resolves the frame's timestamps into the resolve buffer; returns it and the bytes
    /// written (for the frame's read-back copy).
    pub fn finish(&self, enc: &mut wgpu::CommandEncoder) -> Option<(&wgpu::Buffer, u64)> {
        let n = self.pairs.len() as u32 * 2;
        if n == 0 {
            return None;
        }
        enc.resolve_query_set(&self.set, 0..n, &self.resolve, 0);
        Some((&self.resolve, n as u64 * 8))
    }

    /// Milliseconds per pass kind from the frame's ticks (as read back).
    pub fn times(&self, ticks: &[u64]) -> PassTimes {
        let mut t = PassTimes::default();
        for (k, kind) in self.pairs.iter().enumerate() {
            let (Some(&a), Some(&b)) = (ticks.get(2 * k), ticks.get(2 * k + 1)) else { break };
            let ms = b.saturating_sub(a) as f64 * self.period_ns * 1e-6;
            match kind {
                PassKind::Plan => t.plan += ms,
                PassKind::Count => t.count += ms,
                PassKind::Scan => t.scan += ms,
                PassKind::Splat => t.splat += ms,
                PassKind::Resolve => t.resolve += ms,
            }
        }
        t
    }
}

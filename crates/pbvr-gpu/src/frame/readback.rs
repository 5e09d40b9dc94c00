//! What comes back from the device: a resident frame's counters (without waiting, the host
//! told by a [`Waker`]), the running picture (waiting, or asked for and polled), and the
//! counters read as statistics and overflow errors.

use super::*;

/// What a host that must not wait is told when a picture read has come back
/// ([`GpuBackend::set_waker`]); called on whichever thread completes the mapping.
pub type Waker = Arc<dyn Fn() + Send + Sync>;

/// A statistics read-back of a resident frame: its staging buffer and state (0 pending,
/// 1 mapped, 2 failed).
pub(super) struct Inflight {
    pub(super) buffer: wgpu::Buffer,
    pub(super) state: Arc<AtomicU8>,
    pub(super) words: usize,
    pub(super) base: FrameBase,
}

/// A picture read-back that does not wait ([`GpuBackend::request_resident`]): its staging
/// buffer, bytes, scale and map state (0 pending, 1 mapped, 2 failed).
pub(super) struct PictureRead {
    pub(super) staging: wgpu::Buffer,
    pub(super) bytes: u64,
    pub(super) scale: f32,
    pub(super) state: Arc<AtomicU8>,
}

/// What a frame's counters are read against.
#[derive(Clone, Copy, Debug)]
pub(super) struct FrameBase {
    pub(super) cells_total: u64,
    pub(super) skipped: u64,
}

/// What a frame's counters said.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Counted {
    pub(super) sample: SampleCounts,
    pub(super) plan: PrepareStats,
    pub(super) expected: f64,
    pub(super) overflow: u32,
}

impl GpuBackend {
    /// What the frame of `r` counts against (for reading its counters).
    pub(super) fn frame_base(r: &Prepared<'_>) -> FrameBase {
        let skipped = match r.cache.view_free() {
            ViewFree::Paper { plan, .. } => plan.stats.cells_skipped,
            ViewFree::Physical { skipped, .. } => skipped,
        };
        FrameBase { cells_total: r.cache.cells_total(), skipped }
    }

    /// Sets what is told when a picture asked for without waiting
    /// ([`GpuBackend::request_resident`]) has come back: a host that must not wait (the
    /// browser) sleeps until then instead of repainting its window each display frame (on a
    /// software device each repaint costs a composite that takes the device's CPU). Only the
    /// picture wakes: its copy follows the frame in the queue, so when it is back the
    /// frame's counters are too, and the host draws the next frame and shows this one in
    /// one repaint.
    pub fn set_waker(&mut self, waker: Option<Waker>) {
        self.waker = waker;
    }

    /// Resident frames submitted whose counters have not come back yet (the device is still
    /// drawing them): a host that must not wait (the browser) draws the next one when this
    /// is low, so that the queue never runs ahead of the device.
    pub fn frames_in_flight(&mut self) -> usize {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        self.inflight.iter().filter(|f| f.state.load(Ordering::SeqCst) == 0).count()
    }

    /// Takes the counters of resident frames that have come back (without waiting, unless
    /// too many are in flight), and reports their overflows.
    pub(super) fn harvest(&mut self, st: &mut DrawStats) -> Result<()> {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        if self.inflight.len() >= IN_FLIGHT {
            self.gpu.wait("reading a frame's counters back")?;
            st.device.host_waits += 1;
        }
        while let Some(f) = self.inflight.front() {
            match f.state.load(Ordering::SeqCst) {
                0 => break,
                1 => {
                    let f = self.inflight.pop_front().expect("front exists");
                    let bytes = f.words as u64 * 4;
                    let data = crate::pool::take_mapped(&f.buffer, bytes, "a frame's counters")?;
                    self.spare.push(f.buffer);
                    st.device.readback_bytes += bytes;
                    let counted = counters_at(&data, 0, f.words, f.base);
                    if counted.overflow & OVER_PIECES != 0 {
                        // Some pieces of that frame were not drawn: the next frames get room.
                        self.grow_pieces();
                    } else {
                        overflow_error(counted.overflow, self.piece_cap)?;
                    }
                    self.late = counted;
                }
                _ => {
                    self.inflight.pop_front();
                    return Err(GpuError::Readback { what: "a frame's counters", message: "mapping failed".into() });
                }
            }
        }
        Ok(())
    }

    /// Copies the running picture (as presented: RGBA, or f32 when exact; times `scale` when
    /// given) into a staging buffer; returns it and its bytes.
    pub(super) fn read_running(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        pixels: u64,
        scale: Option<f32>,
    ) -> Result<(wgpu::Buffer, u64)> {
        let d = self.gpu.device.clone();
        if let Some(s) = scale {
            // Only the present pass reads `scale`: write it into the frame's uniform.
            let at = std::mem::offset_of!(FrameParams, scale) as u64;
            self.gpu.queue.write_buffer(pool_ref(&self.pool, "params"), at, bytemuck::bytes_of(&s));
        }
        let bytes = pixels * self.pixel_bytes();
        let staging = self.pool.get(&d, "staging", bytes, U::MAP_READ | U::COPY_DST).clone();
        let src = self.encode_present(enc, pixels)?;
        enc.copy_buffer_to_buffer(pool_ref(&self.pool, src), 0, &staging, 0, bytes);
        Ok((staging, bytes))
    }

    /// Bytes of one read-back pixel: RGBA8, or three f32 when exact.
    pub(super) fn pixel_bytes(&self) -> u64 {
        if self.exact {
            12
        } else {
            4
        }
    }

    /// Makes the running picture readable: the present pass packs it into RGBA8 unless the
    /// read is exact. Returns the pool buffer that then holds it ("rgba", or "acc" when exact).
    pub(super) fn encode_present(&self, enc: &mut wgpu::CommandEncoder, pixels: u64) -> Result<&'static str> {
        if self.exact {
            return Ok("acc");
        }
        let b = self.binds.as_ref().ok_or_else(|| GpuError::Unsupported {
            what: "reading a picture before any draw".into(),
            advice: "draw the frame first",
        })?;
        let mut p = enc.begin_compute_pass(&Default::default());
        self.present.rgba.dispatch(
            &mut p,
            &b.present,
            pixels.div_ceil(64) as u32,
            self.gpu.caps.max_workgroups_per_dim,
        );
        Ok("rgba")
    }

    pub(super) fn unpack(&self, data: &[u8], out: &mut [[f32; 3]]) {
        if self.exact {
            let px: &[f32] = bytemuck::cast_slice(data);
            for (o, p) in out.iter_mut().zip(px.chunks_exact(3)) {
                *o = [p[0], p[1], p[2]];
            }
        } else {
            for (o, p) in out.iter_mut().zip(data.chunks_exact(4)) {
                *o = [p[0] as f32 / 255.0, p[1] as f32 / 255.0, p[2] as f32 / 255.0];
            }
        }
    }

    /// Reads the running picture of the last draw, times `scale`, into `out` (W × H).
    pub fn read_resident(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<()> {
        let (staging, bytes) = self.start_read(scale, out.len())?;
        let data = map_wait(&self.gpu, &staging, bytes)?;
        self.finish_read(&data, scale, out);
        Ok(())
    }

    /// Starts reading the running picture of the last draw, times `scale`, without waiting
    /// (the browser, where nothing may block on the device); [`GpuBackend::poll_resident`]
    /// gives it once the device has copied it. Refused while a read is on its way (its
    /// staging buffer is being mapped).
    pub fn request_resident(&mut self, scale: f32) -> Result<()> {
        if self.reading.is_some() {
            return Err(GpuError::Unsupported {
                what: "a second picture read-back while one is on its way".into(),
                advice: "poll the first (poll_resident) until it has come",
            });
        }
        let pixels = self.running.map_or(0, |(w, h)| w as usize * h as usize);
        let (staging, bytes) = self.start_read(scale, pixels)?;
        let state = Arc::new(AtomicU8::new(0));
        {
            let (state, waker) = (state.clone(), self.waker.clone());
            staging.slice(0..bytes.next_multiple_of(4).max(4)).map_async(wgpu::MapMode::Read, move |res| {
                state.store(if res.is_ok() { 1 } else { 2 }, Ordering::SeqCst);
                if let Some(w) = waker {
                    w();
                }
            });
        }
        self.reading = Some(PictureRead { staging, bytes, scale, state });
        Ok(())
    }

    /// The picture [`GpuBackend::request_resident`] asked for, into `out` (the running
    /// picture's W × H) once it has come back: true then, false while it is on its way.
    pub fn poll_resident(&mut self, out: &mut [[f32; 3]]) -> Result<bool> {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        self.gpu.check_lost()?;
        let Some(r) = &self.reading else {
            return Err(GpuError::Unsupported {
                what: "polling a picture never asked for".into(),
                advice: "request it first",
            });
        };
        match r.state.load(Ordering::SeqCst) {
            0 => Ok(false),
            1 => {
                let r = self.reading.take().expect("checked above");
                let data = crate::pool::take_mapped(&r.staging, r.bytes, "the picture")?;
                let pixels = data.len() / self.pixel_bytes() as usize;
                if out.len() != pixels {
                    return Err(GpuError::Unsupported {
                        what: format!("a {pixels}-pixel picture read into {} pixels", out.len()),
                        advice: "pass a picture of the last frame's size",
                    });
                }
                self.finish_read(&data, r.scale, out);
                Ok(true)
            }
            _ => {
                self.reading = None;
                Err(GpuError::Readback { what: "the picture", message: "mapping the read-back failed".into() })
            }
        }
    }

    /// Checks `pixels` against the running picture and copies it (times `scale`, or exact)
    /// into a staging buffer: one submission. The staging buffer and its bytes.
    pub(super) fn start_read(&mut self, scale: f32, pixels: usize) -> Result<(wgpu::Buffer, u64)> {
        let Some((pw, ph)) = self.running else {
            return Err(GpuError::Unsupported {
                what: "reading a picture before any draw".into(),
                advice: "draw first",
            });
        };
        let running = pw as u64 * ph as u64;
        if pixels as u64 != running {
            return Err(GpuError::Unsupported {
                what: format!("reading the {pw}x{ph} running picture into {pixels} pixels"),
                advice: "pass a picture of the last frame's size",
            });
        }
        let d = self.gpu.device.clone();
        let scope = Scope::push(&self.gpu);
        let mut enc = d.create_command_encoder(&Default::default());
        let read = self.read_running(&mut enc, running, Some(if self.exact { 1.0 } else { scale }))?;
        self.gpu.queue.submit([enc.finish()]);
        scope.pop(&self.gpu, "reading the picture")?;
        Ok(read)
    }

    /// A read-back's bytes into `out`, times `scale` where the read was exact.
    pub(super) fn finish_read(&self, data: &[u8], scale: f32, out: &mut [[f32; 3]]) {
        self.unpack(data, out);
        if self.exact && scale != 1.0 {
            for p in out.iter_mut() {
                *p = p.map(|c| c * scale);
            }
        }
    }
}

/// Maps `staging` and waits for it (the frame's one wait); returns its first `len` bytes.
pub(super) fn map_wait(gpu: &Gpu, staging: &wgpu::Buffer, len: u64) -> Result<Vec<u8>> {
    crate::pool::map_wait(gpu, staging, len, "drawing the frame", "the frame")
}

/// The `words` counters at byte `at` of a read-back, as statistics.
pub(super) fn counters_at(data: &[u8], at: usize, words: usize, base: FrameBase) -> Counted {
    let w: Vec<u32> = bytemuck::pod_collect_to_vec(&data[at..at + words * 4]);
    read_counters(&w, base)
}

/// A frame's counters as statistics.
pub(super) fn read_counters(w: &[u32], base: FrameBase) -> Counted {
    let w64 = |i: usize| w[i] as u64 | (w[i + 1] as u64) << 32;
    let plan = PrepareStats {
        cells_total: base.cells_total,
        cells_sampled: w[C_SAMPLED] as u64,
        cells_skipped: base.skipped + w[C_SKIPPED] as u64,
        cells_culled: w[C_CULLED] as u64,
        cells_near_clipped: w[C_NEAR] as u64,
        cells_split: w[C_SPLIT] as u64,
        pieces: w[C_PIECES] as u64,
        ..Default::default()
    };
    Counted {
        sample: SampleCounts { candidates: w64(C_CAND), accepted: w64(C_ACC), drawn: w64(C_DRAWN) },
        plan,
        expected: w64(C_EXP_FLOOR) as f64 + w64(C_EXP_FRAC) as f64 / 65536.0,
        overflow: w[C_OVERFLOW],
    }
}

/// The error an overflow left in a frame's counters, if any.
pub(super) fn overflow_error(bits: u32, cap: u32) -> Result<()> {
    if bits & OVER_CELL != 0 {
        return Err(GpuError::Core(pbvr_core::Error::Refused(
            "a cell would need more candidates than one hash stream holds (2^32 - 1); the camera is too close \
             or the opacity too high for this subpixel level"
                .into(),
        )));
    }
    if bits & OVER_CANDIDATES != 0 {
        return Err(GpuError::Unsupported {
            what: "a dispatch group needing 2^31 candidates or more in one ensemble".into(),
            advice: "lower p_max, the subpixel level or the opacity, or use --backend cpu",
        });
    }
    if bits & OVER_PIECES != 0 {
        return Err(GpuError::Unsupported {
            what: format!("a view whose frustum split makes more than {cap} pieces in one dispatch group"),
            advice: "use --backend cpu for this view",
        });
    }
    Ok(())
}

//! One ensemble's subpixel keys read back in the CPU's packing, for a distributed renderer
//! that composites every rank's keys on the host (`pbvr render --mpi --backend gpu`).

use super::*;

impl GpuBackend {
    /// Submits `enc`, closes `scope` (naming `during`) and waits for the first `total` bytes of
    /// `staging`: a frame's one submission and one wait, counted in `st`, the wait's time added
    /// to `wait_ms`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn submit_and_wait(
        &self,
        enc: wgpu::CommandEncoder,
        scope: Scope,
        staging: &wgpu::Buffer,
        total: u64,
        during: &'static str,
        st: &mut DrawStats,
        wait_ms: &mut f64,
    ) -> Result<Vec<u8>> {
        self.gpu.queue.submit([enc.finish()]);
        st.device.submits += 1;
        scope.pop(&self.gpu, during)?;
        let tw = Instant::now();
        let data = map_wait(&self.gpu, staging, total)?;
        *wait_ms += ms(tw);
        st.device.host_waits += 1;
        st.device.readback_bytes += total;
        Ok(data)
    }

    /// Splats ensemble `ensemble` of `r` and reads its subpixel keys back in the CPU's form
    /// (`pbvr_kernels::key::pack64`, `EMPTY64` where empty) into `keys` (the view's W·l × H·l,
    /// row-major): for a distributed renderer that composites the keys of every rank on the
    /// host (`pbvr render --mpi --backend gpu`). One submission and one wait. Needs the key64
    /// tier, one layer and a subpixel buffer in one band.
    pub fn splat_keys(&mut self, r: &Prepared<'_>, ensemble: u32, keys: &mut [u64]) -> Result<DrawStats> {
        let t0 = Instant::now();
        if self.gpu.caps.tier != Tier::Key64 || r.layers.max(1) != 1 {
            return Err(GpuError::Unsupported {
                what: format!(
                    "reading keys back for compositing from the {:?} tier with {} layer(s)",
                    self.gpu.caps.tier,
                    r.layers.max(1)
                ),
                advice:
                    "composite on the CPU backend (--backend cpu) for layered scenes or devices without 64-bit atomics",
            });
        }
        let subpixels = r.view.width as u64 * r.view.height as u64;
        if keys.len() as u64 != subpixels {
            return Err(GpuError::Unsupported {
                what: format!("{} keys for a {}x{} subpixel buffer", keys.len(), r.view.width, r.view.height),
                advice: "pass the view's subpixel buffer",
            });
        }
        let draw = Draw { ensembles: ensemble..ensemble + 1, weight: 1.0, accumulate: false };
        let pixels = r.width as u64 * r.height as u64;
        let base = GpuBackend::frame_base(r);
        let mut st = DrawStats::default();
        let mut wait_ms = 0.0;
        loop {
            let (lay, uploaded) = self.prepare(r)?;
            if lay.bands != 1 {
                return Err(GpuError::TooLarge {
                    what: "the subpixel keys of one frame for compositing".into(),
                    needed: bytes(subpixels * 8),
                    limit: "max_storage_buffer_binding_size",
                    available: bytes(self.gpu.binding_limit()),
                    factor: (subpixels * 8) as f64 / self.gpu.binding_limit() as f64,
                    advice: "lower the image size or the subpixel level",
                });
            }
            st.device.upload_bytes += uploaded;
            let fp = self.frame_params(r, &draw, 1.0);
            st.device.upload_bytes += self.write_params(&lay, &fp);
            let words = counter_words(lay.groups.len());
            let key_bytes = subpixels * 8;
            let total = key_bytes + words as u64 * 4;
            let d = self.gpu.device.clone();
            let scope = Scope::push(&self.gpu);
            let mut enc = d.create_command_encoder(&Default::default());
            // The frame's last ensemble leaves its keys in place (the resolve clears the others').
            self.encode(&mut enc, &lay, &draw, pixels, false);
            let staging = self.pool.get(&d, "staging", total, U::MAP_READ | U::COPY_DST).clone();
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "keys"), 0, &staging, 0, key_bytes);
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "counters"), 0, &staging, key_bytes, words as u64 * 4);
            let data =
                self.submit_and_wait(enc, scope, &staging, total, "splatting the frame's keys", &mut st, &mut wait_ms)?;
            self.keys_dirty = true;
            self.running = Some((r.width, r.height));
            self.kept = None;
            let counted = counters_at(&data, key_bytes as usize, words, base);
            if counted.overflow & OVER_PIECES != 0 && self.grow_pieces() {
                continue;
            }
            overflow_error(counted.overflow, self.piece_cap)?;
            // The device stores the complement of the key (0 = empty, nearest = largest).
            let stored: Vec<u64> = bytemuck::pod_collect_to_vec(&data[..key_bytes as usize]);
            for (k, w) in keys.iter_mut().zip(stored) {
                *k = !w;
            }
            st.sample = counted.sample.into();
            st.plan = Some(pbvr_core::backend::DevicePlan { stats: counted.plan, expected_total: counted.expected });
            st.generate_splat_ms = ms(t0) - wait_ms;
            st.device.host_ms = ms(t0) - wait_ms;
            st.device.wait_ms = wait_ms;
            return Ok(st);
        }
    }
}

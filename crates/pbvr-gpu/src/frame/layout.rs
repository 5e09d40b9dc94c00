//! How a frame is cut to fit the device: dispatch groups of base cells whose slices fit one
//! storage binding, bands of subpixel rows, the per-group buffers and the bind groups made
//! against them (docs/gpu.md, "Limits").

use super::*;

/// One dispatch group of base cells and where its per-group arrays sit.
#[derive(Clone, Copy, Debug)]
pub(super) struct Group {
    /// First base cell.
    pub(super) start: u32,
    /// Base cells.
    pub(super) len: u32,
    /// First mesh cell of its per-cell slices (a multiple of 64), and the cells they span.
    pub(super) c0: u32,
    pub(super) span: u32,
    /// Byte offsets and sizes of its slices.
    pub(super) plan: (u64, u64),
    pub(super) split: (u64, u64),
    pub(super) counts: (u64, u64),
    pub(super) offsets: (u64, u64),
    pub(super) sums: (u64, u64),
    pub(super) indirect: u64,
}

/// What a layout was made for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LayoutKey {
    pub(super) base: u64,
    pub(super) n_base: u32,
    pub(super) n_points: u32,
    pub(super) n_cells: u32,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) level: u32,
    pub(super) layers: u32,
    pub(super) cap: u32,
    /// Bytes of keys per subpixel: the tier's key times the layers (key32 shaded: three
    /// words, the key and the normal's two coordinates).
    pub(super) key_bytes: u64,
}

/// How a frame is cut to fit the device.
#[derive(Clone, Debug)]
pub(super) struct Layout {
    pub(super) key: LayoutKey,
    pub(super) groups: Vec<Group>,
    /// Subpixel rows per band (a multiple of l).
    pub(super) band_rows: u32,
    pub(super) bands: u32,
    /// Total bytes of the per-group buffers.
    pub(super) totals: [u64; 5],
    /// Bytes of one band of keys.
    pub(super) keys: u64,
}

impl Layout {
    pub(super) fn slots(&self) -> usize {
        FRAME_SLOTS as usize + 2 * self.groups.len() + self.bands as usize
    }
    pub(super) fn group_slot(&self, g: usize) -> u64 {
        (FRAME_SLOTS + g as u64) * SLOT
    }
    pub(super) fn scan_slot(&self, g: usize) -> u64 {
        (FRAME_SLOTS + (self.groups.len() + g) as u64) * SLOT
    }
    pub(super) fn band_slot(&self, b: u32) -> u64 {
        (FRAME_SLOTS + (2 * self.groups.len()) as u64 + b as u64) * SLOT
    }
    pub(super) fn band(&self, b: u32, height: u32, level: u32) -> BandParams {
        let y0 = b * self.band_rows;
        let y1 = (y0 + self.band_rows).min(height);
        BandParams { y0, y1, row0: y0 / level, rows: (y1 - y0) / level }
    }
}

/// Bind groups of a layout, valid while the pool's generation is.
pub(super) struct Binds {
    pub(super) generation: u64,
    pub(super) key: LayoutKey,
    /// How the scalars are bound: per cell (sliced per group), and values per point or cell.
    pub(super) scalars_as: (bool, u32),
    pub(super) project: wgpu::BindGroup,
    pub(super) start: wgpu::BindGroup,
    pub(super) next: wgpu::BindGroup,
    pub(super) plan: Vec<wgpu::BindGroup>,
    pub(super) split_args: Vec<wgpu::BindGroup>,
    pub(super) split: Vec<Bound>,
    pub(super) count: Vec<wgpu::BindGroup>,
    pub(super) scan: Vec<ScanBinding>,
    /// Per band, per group.
    pub(super) splat: Vec<Vec<Bound>>,
    pub(super) resolve: Vec<Bound>,
    pub(super) again: Vec<Bound>,
    pub(super) present: wgpu::BindGroup,
}

impl GpuBackend {
    /// The cut of a frame of `r` into dispatch groups and bands.
    pub(super) fn layout(&self, r: &Prepared<'_>) -> Result<Layout> {
        let limit = self.gpu.binding_limit();
        let v = &r.view;
        let res = &self.resident;
        let shaded32 = r.shading.is_some() && self.gpu.caps.tier == Tier::Key32;
        let key_bytes = self.gpu.caps.tier.key_bytes() * r.layers.max(1) as u64 * if shaded32 { 3 } else { 1 };
        let row_bytes = v.width as u64 * key_bytes * v.level as u64;
        if row_bytes > limit {
            return Err(GpuError::TooLarge {
                what: format!("one pixel row of subpixels ({} x {} keys x {} layers)", v.width, v.level, r.layers),
                needed: bytes(row_bytes),
                limit: "max_storage_buffer_binding_size",
                available: bytes(limit),
                factor: row_bytes as f64 / limit as f64,
                advice: "lower the image width, the subpixel level or the layers",
            });
        }
        let pixel_rows = (limit / row_bytes).min((v.height / v.level) as u64) as u32;
        let band_rows = pixel_rows.max(1) * v.level;
        let bands = v.height.div_ceil(band_rows);
        // Pieces take a quarter of a binding at most; entries the rest.
        let cap = self.piece_cap.min(((limit / 4) / (ENTRY_BYTES + GEOM_BYTES)) as u32).max(64);
        let most = ((limit - cap as u64 * (ENTRY_BYTES + GEOM_BYTES)) / ENTRY_BYTES) as u32;
        let max_cells = (most / CELL_ALIGN * CELL_ALIGN).max(CELL_ALIGN);
        let n = res.n_base;
        let (paper, cells): (Option<&pbvr_core::backend::Plan>, &[u32]) = match r.cache.view_free() {
            ViewFree::Paper { plan, .. } => (Some(plan), &plan.cells),
            ViewFree::Physical { cells, .. } => (None, cells),
        };
        // Mesh cells a group's per-cell slices may span (16 bytes a cell for the tetrahedra).
        let max_span = (limit / 16) as u32;
        let first_cell = |i: u32| cells.get(i as usize).map_or(0, |&c| c / 64 * 64);
        let mut spans = Vec::new();
        let (mut start, mut cands) = (0u32, 0u64);
        for i in 0..n {
            let most = paper.map_or(0, |p| p.expected[i as usize] as u64 + 1);
            let span = cells[i as usize] - first_cell(start) + 1;
            let full = i - start >= max_cells || cands + most > GROUP_CANDIDATES || span > max_span;
            if full && i > start {
                spans.push((start, i - start));
                start = i;
                cands = 0;
            }
            cands += most;
        }
        if n > start || spans.is_empty() {
            spans.push((start, n - start));
        }
        let align = |x: u64| x.next_multiple_of(256);
        let mut totals = [0u64; 5];
        let mut groups = Vec::with_capacity(spans.len());
        for (g, &(start, len)) in spans.iter().enumerate() {
            let entries = (len + cap) as u64;
            let take = |t: &mut u64, size: u64| {
                let at = *t;
                *t += align(size);
                (at, size)
            };
            let c0 = first_cell(start);
            let span = if len == 0 { 1 } else { cells[(start + len - 1) as usize] - c0 + 1 };
            groups.push(Group {
                start,
                len,
                c0,
                span,
                plan: take(&mut totals[0], entries * ENTRY_BYTES + cap as u64 * GEOM_BYTES),
                split: take(&mut totals[1], len as u64 * 4),
                counts: take(&mut totals[2], entries * 4),
                offsets: take(&mut totals[3], (entries + 1) * 4),
                sums: take(&mut totals[4], entries.div_ceil(BLOCK as u64) * 4 + 4),
                indirect: g as u64 * 256,
            });
        }
        let key = LayoutKey {
            base: r.cache.id(),
            n_base: n,
            n_points: res.n_points,
            n_cells: res.n_cells,
            width: v.width,
            height: v.height,
            level: v.level,
            layers: r.layers.max(1),
            cap,
            key_bytes,
        };
        let keys = band_rows as u64 * v.width as u64 * key_bytes;
        Ok(Layout { key, groups, band_rows, bands, totals, keys })
    }

    /// Makes the buffers of `lay` and the bind groups against them (when stale).
    pub(super) fn ensure(&mut self, lay: &Layout, pw: u32, ph: u32) {
        let d = &self.gpu.device;
        let s = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let res = &self.resident;
        let pool = &mut self.pool;
        pool.get(d, "params", lay.slots() as u64 * SLOT, U::UNIFORM | U::STORAGE | U::COPY_DST);
        pool.get(d, "hpoints", res.n_points as u64 * 16, s);
        pool.get(d, "plan", lay.totals[0], s);
        pool.get(d, "split", lay.totals[1], s);
        pool.get(d, "counts", lay.totals[2], s);
        pool.get(d, "offsets", lay.totals[3], s);
        pool.get(d, "block sums", lay.totals[4], s);
        pool.get(d, "indirect", lay.groups.len() as u64 * 256, s | U::INDIRECT);
        pool.get(d, "counters", counter_words(lay.groups.len()) as u64 * 4, s);
        pool.get(d, "keys", lay.keys, s);
        pool.get(d, "acc", pw as u64 * ph as u64 * 12, s);
        pool.get(d, "acc backup", pw as u64 * ph as u64 * 12, s);
        pool.get(d, "rgba", pw as u64 * ph as u64 * 4, s);
        let gen = pool.generation();
        let scalars_as = (res.cell_scalars, res.scal_stride.max(1));
        if self.binds.as_ref().is_some_and(|b| b.generation == gen && b.key == lay.key && b.scalars_as == scalars_as) {
            return;
        }
        let pool: &Pool = pool;
        let buf = |n: &'static str| pool_ref(pool, n);
        let whole = |n: &'static str| buf(n).as_entire_buffer_binding();
        let fp = slice(buf("params"), 0, std::mem::size_of::<FrameParams>() as u64);
        let gp = |g: usize| slice(buf("params"), lay.group_slot(g), 32);
        let sp = |g: usize| slice(buf("params"), lay.scan_slot(g), std::mem::size_of::<ScanParams>() as u64);
        let bp = |b: u32| slice(buf("params"), lay.band_slot(b), 16);
        let counters = whole("counters");
        let part = |n: &'static str, (off, size): (u64, u64)| slice(buf(n), off, size);
        let base = |_: &Group| whole("base");
        let tets = |g: &Group| slice(buf("tets"), g.c0 as u64 * 16, g.span as u64 * 16);
        let info = |g: &Group| slice(buf("cellinfo"), g.c0 as u64 * 8, g.span as u64 * 8);
        let cell_scalars = res.cell_scalars;
        let stride = scalars_as.1 as u64;
        let scalars = |g: &Group| match cell_scalars {
            true => slice(buf("scalars"), g.c0 as u64 * 4 * stride, g.span as u64 * 4 * stride),
            false => whole("scalars"),
        };
        let p = &self.project;
        let project =
            p.project.bind(d, &[(0, fp.clone()), (1, whole("points")), (2, whole("hpoints")), (3, counters.clone())]);
        let start = p.start.bind(d, &[(0, fp.clone()), (3, counters.clone())]);
        let next = p.next.bind(d, &[(3, counters.clone())]);
        let mut b = Binds {
            generation: gen,
            key: lay.key,
            scalars_as,
            project,
            start,
            next,
            plan: Vec::new(),
            split_args: Vec::new(),
            split: Vec::new(),
            count: Vec::new(),
            scan: Vec::new(),
            splat: Vec::new(),
            resolve: Vec::new(),
            again: Vec::new(),
            present: self.present.rgba.bind(d, &[(0, fp.clone()), (1, whole("acc")), (2, whole("rgba"))]),
        };
        for (gi, g) in lay.groups.iter().enumerate() {
            b.plan.push(self.plan.plan.bind(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, base(g)),
                    (3, tets(g)),
                    (4, info(g)),
                    (5, whole("hpoints")),
                    (6, part("plan", g.plan)),
                    (7, part("split", g.split)),
                    (8, counters.clone()),
                ],
            ));
            b.split_args.push(
                self.plan
                    .split_args
                    .bind(d, &[(1, gp(gi)), (8, counters.clone()), (9, slice(buf("indirect"), g.indirect, 32))]),
            );
            b.split.push(self.split.split.bind_shadable(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, base(g)),
                    (3, tets(g)),
                    (4, info(g)),
                    (5, whole("points")),
                    (6, scalars(g)),
                    (7, part("plan", g.plan)),
                    (8, part("split", g.split)),
                    (9, counters.clone()),
                ],
            ));
            b.count.push(self.count.count.bind(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, part("plan", g.plan)),
                    (3, part("counts", g.counts)),
                    (4, counters.clone()),
                ],
            ));
            b.scan.push(self.scan.bind(
                d,
                sp(gi),
                part("counts", g.counts),
                part("block sums", g.sums),
                part("offsets", g.offsets),
                slice(buf("indirect"), g.indirect, 16),
                counters.clone(),
            ));
        }
        let splat = match (lay.key.layers > 1, &self.splat.layered) {
            (true, Some(k)) => k,
            _ => &self.splat.one,
        };
        for band in 0..lay.bands {
            let bpar = lay.band(band, lay.key.height, lay.key.level);
            let kb = (bpar.y1 - bpar.y0) as u64 * lay.key.width as u64 * lay.key.key_bytes;
            let keys = slice(buf("keys"), 0, kb);
            b.splat.push(
                lay.groups
                    .iter()
                    .enumerate()
                    .map(|(gi, g)| {
                        splat.bind_shadable(
                            d,
                            &[
                                (0, fp.clone()),
                                (1, gp(gi)),
                                (2, bp(band)),
                                (3, whole("tables")),
                                (4, part("offsets", g.offsets)),
                                (5, part("plan", g.plan)),
                                (6, tets(g)),
                                (7, scalars(g)),
                                (8, whole("hpoints")),
                                (9, counters.clone()),
                                (10, keys.clone()),
                            ],
                        )
                    })
                    .collect(),
            );
            let rb = |k: &Kernel| {
                k.bind_shadable(
                    d,
                    &[
                        (0, fp.clone()),
                        (1, bp(band)),
                        (2, whole("tables")),
                        (3, keys.clone()),
                        (4, slice(buf("acc"), 0, pw as u64 * ph as u64 * 12)),
                        (5, counters.clone()),
                    ],
                )
            };
            b.resolve.push(rb(&self.resolve.resolve));
            b.again.push(rb(&self.resolve.again));
        }
        self.binds = Some(b);
    }

    /// Whether layout `l` is the one for `r` (cheap: before recomputing the groups).
    pub(super) fn layout_fits(&self, l: &Layout, r: &Prepared<'_>) -> bool {
        let (v, res, k) = (&r.view, &self.resident, &l.key);
        (k.base, k.n_base, k.n_points, k.n_cells) == (r.cache.id(), res.n_base, res.n_points, res.n_cells)
            && (k.width, k.height, k.level, k.layers) == (v.width, v.height, v.level, r.layers.max(1))
    }
}

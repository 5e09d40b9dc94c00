//! Stratified entries (physical mode): a cell or piece of more than [`LEAF`]
//! candidates that is deep (more than [`DEEP`] per subpixel of its screen
//! rectangle: optically thick, so in an opaque medium only its near part can
//! show), wide (over [`WIDE`] subpixels) or across a side of the screen is
//! sampled as the leaves of its bisection tree instead of in one go. The tree
//! halves the entry by the frustum split's bisection (`prepare::clip::
//! longest_edge` and `halves`, continuing its heap numbers) and its count by
//! `pbvr_kernels::count::split_count` (⌊n/2⌋ per half, the odd one to a hashed
//! half: the halves have equal volumes, so every candidate stays uniform over
//! the entry — a stratified draw of the same density). A leaf draws its
//! candidates from its own stream (`piece_stream(ensemble, heap number)`), as a
//! frustum piece does.
//!
//! The tree is a function of the entry, its count and the view only, never of
//! what has been drawn, so the particles are the same with culling on or off.
//! Nodes are taken nearest first; one is skipped with everything below it when
//! it lies off screen, or (culling on) in tiles covered nearer than its nearest
//! depth, or behind what the live subpixel buffer already holds over its whole
//! rectangle (keys only fall, so a skipped particle would have lost its depth
//! test): occlusion culling then works inside one cell, which covering tiles
//! between depth buckets cannot. Parts beyond the current bucket's depth wait
//! in that bucket's list ([`Later`]).

use super::{hidden, near_limit, Cull, Pass, SampleStats, Sampler, Sink};
use crate::prepare::clip::{halves, homogeneous, longest_edge, scalars_at};
use crate::prepare::{Plan, ScreenRect, WHOLE};
use crate::splat::pack;
use pbvr_kernels::count::split_count;
use pbvr_kernels::hash::piece_stream;
use std::collections::BinaryHeap;

/// Candidates at or below which a node is not bisected (a node costs a few candidates' work).
pub const LEAF: u32 = 64;

/// Most subpixels of the live buffer read per candidate a node could save.
const SCAN_PER_CANDIDATE: u64 = 8;

/// Largest heap number still bisected (its children's numbers must fit in 32 bits).
const MAX_ID: u32 = 1 << 30;

/// Candidates per subpixel of its rectangle above which a node is split (it can hide its own
/// far part).
pub const DEEP: f32 = 1.0;

/// In a dense plan (see [`dense`]), the rectangle area (subpixels) above which a node is split,
/// so that what covers part of it can cull that part.
pub const WIDE: f32 = 256.0;

/// Expected candidates per subpixel of the view from which a plan counts as dense: it can cover
/// the view many times over, so deep and wide nodes are worth splitting. In a sparser plan little
/// is hidden and splitting them only costs (rfa_inside: 15 % slower with them, no fewer
/// candidates; the opaque fighter view: 40 % fewer candidates for the wide ones): there only
/// nodes across a side of the screen are split, for their off-screen parts.
pub const DENSE: f64 = 8.0;

/// Whether `plan`, seen at `subpixels`, is dense (see [`DENSE`]).
pub(super) fn dense(plan: &Plan, subpixels: f64) -> bool {
    plan.expected_total >= DENSE * subpixels
}

/// Whether a tetrahedron of `n` candidates over the screen rectangle `r` (of a `width` ×
/// `height` subpixel view) is worth bisecting: more than [`LEAF`] candidates, and across a side
/// of the screen (its off-screen part is skipped) or, in a `dense` plan, deep (more than [`DEEP`]
/// per subpixel) or wide (over [`WIDE`] subpixels).
#[inline]
fn worth_splitting(n: u32, r: &ScreenRect, width: u32, height: u32, dense: bool) -> bool {
    let area = r.area();
    let across = r.x0 < 0.0 || r.y0 < 0.0 || r.x1 > width as f32 || r.y1 > height as f32;
    n > LEAF && (across || (dense && (n as f32 > DEEP * area || area > WIDE)))
}

/// Whether an entry of `n` candidates over the tetrahedron with homogeneous subpixel vertices
/// `h` is drawn as a tree: wholly beyond the near plane (so its parts have bounded screen
/// rectangles) and [`worth_splitting`].
#[inline]
pub(super) fn deep(n: u32, h: &[[f32; 4]; 4], z_near: f32, width: u32, height: u32, dense: bool) -> bool {
    n > LEAF && ScreenRect::of(h, z_near).is_some_and(|r| worth_splitting(n, &r, width, height, dense))
}

/// A node of an entry's bisection tree.
#[derive(Clone, Copy, Debug)]
pub(super) struct Node {
    points: [[f64; 3]; 4],
    /// Barycentric weights of its vertices in the cell.
    weights: [[f64; 4]; 4],
    /// Homogeneous subpixel coordinates of its vertices (the root's projected, a half's those
    /// of its parent with the cut edge's mean in place of one: the projection is affine).
    h: [[f64; 4]; 4],
    /// Heap number in the cell's bisection (the cell is 1).
    id: u32,
    /// The hash's ensemble word of its candidates and of its count's split.
    stream: u32,
}

/// A part of a deep entry waiting for the bucket its nearest depth falls in.
pub(super) struct Deferred {
    /// The plan entry.
    pub entry: u32,
    /// The part.
    pub node: Node,
    /// Its candidates.
    pub n: u32,
}

/// Per depth bucket, the deferred parts of deep entries drawn in nearer buckets.
pub(super) struct Later {
    /// One list per bucket.
    pub lists: Vec<std::sync::Mutex<Vec<Deferred>>>,
}

/// A node waiting in the frontier, ordered nearest first (the node itself waits in a slot of
/// [`Frontier::nodes`], so the heap moves 16 bytes, not the node).
struct Pending {
    zmin: f32,
    id: u32,
    slot: u32,
    n: u32,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    /// Reversed depth (the max-heap pops the nearest), ties by heap number: a total order, so
    /// the visiting order is the same on every run.
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.zmin.total_cmp(&self.zmin).then(o.id.cmp(&self.id))
    }
}

/// One worker's frontier: the heap of waiting nodes and the slots holding them.
#[derive(Default)]
struct Frontier {
    heap: BinaryHeap<Pending>,
    nodes: Vec<Node>,
    free: Vec<u32>,
}

impl Frontier {
    fn push(&mut self, zmin: f32, node: Node, n: u32) {
        let slot = match self.free.pop() {
            Some(s) => {
                self.nodes[s as usize] = node;
                s
            }
            None => {
                self.nodes.push(node);
                (self.nodes.len() - 1) as u32
            }
        };
        self.heap.push(Pending { zmin, id: node.id, slot, n });
    }

    fn pop(&mut self) -> Option<(f32, Node, u32)> {
        let p = self.heap.pop()?;
        self.free.push(p.slot);
        Some((p.zmin, self.nodes[p.slot as usize], p.n))
    }

    fn clear(&mut self) {
        self.heap.clear();
        self.nodes.clear();
        self.free.clear();
    }
}

thread_local! {
    /// Each worker's frontier, kept between entries and frames (no allocation once grown).
    static FRONTIER: std::cell::RefCell<Frontier> = std::cell::RefCell::new(Frontier::default());
}

/// What every node of one entry shares.
struct Entry<'a> {
    word: u32,
    /// The mesh's tetrahedron.
    cell: u32,
    k: f32,
    cell_scalar: [f32; 4],
    /// The colour field at the cell's vertices, when it is not the scalar.
    cell_color: Option<[f32; 4]>,
    ensemble: u32,
    cull: Option<Cull<'a>>,
    /// Whether the plan is [`dense`].
    dense: bool,
    /// Whether leaves take the early depth test (the pass's rule).
    early: bool,
}

impl Sampler<'_> {
    /// The root of plan entry `i`'s tree (its cell, or its frustum piece), drawing from `stream`.
    pub(super) fn root(&self, plan: &Plan, i: usize, stream: u32) -> Node {
        let (points, weights, id) = match plan.piece_of(i) {
            WHOLE => {
                let t = self.mesh.tets.get(plan.cells[i] as usize);
                let identity = std::array::from_fn(|k| std::array::from_fn(|m| (k == m) as u32 as f64));
                (t.map(|v| self.mesh.point(v)), identity, 1)
            }
            p => {
                let p = &plan.pieces[p as usize];
                (p.points, p.weights, p.id)
            }
        };
        let h = homogeneous(self.view, &points).map(|v| v.to_array());
        Node { points, weights, h, id, stream }
    }

    /// The `n` candidates of deep plan entry `i` below node `node` (its root, or a part deferred
    /// to this bucket): nodes are taken nearest first (by their nearest depth), so culling sees
    /// the near part of the entry drawn before it reaches the far part; with `later`, the parts
    /// lying wholly beyond bucket `bucket`'s depth wait for their own bucket.
    pub(super) fn run_deep<const KIND: u8, S: Sink>(
        &self,
        pass: Pass<'_>,
        i: usize,
        node: Node,
        n: u32,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        let (plan, ensemble, cull) = (pass.plan, pass.ensemble, pass.cull);
        let later = pass.bucket.later.map(|l| (l, pass.bucket.index));
        let entry = Entry {
            word: plan.word(i),
            cell: plan.cells[i],
            k: plan.accept_of(i),
            cell_scalar: self.scalars.at(self.mesh, plan.cells[i] as usize),
            cell_color: self.color_of(plan.cells[i]),
            ensemble,
            cull,
            dense: pass.dense,
            early: pass.early(),
        };
        let limit = later.map_or(f32::INFINITY, |(_, b)| plan.bucket_depths[b]);
        FRONTIER.with_borrow_mut(|heap| {
            heap.clear();
            heap.push(f32::NEG_INFINITY, node, n);
            while let Some((zmin, node, n)) = heap.pop() {
                if zmin >= limit {
                    if let Some((l, _)) = later {
                        let b = plan.bucket_depths.partition_point(|&d| d <= zmin);
                        if let Some(list) = l.lists.get(b) {
                            list.lock().unwrap_or_else(|e| e.into_inner()).push(Deferred { entry: i as u32, node, n });
                            continue;
                        }
                    }
                }
                self.visit::<KIND, S>(&entry, node, n, heap, sink, st);
            }
        });
    }

    /// Node `node` of `n` candidates: culled, drawn (a leaf), or its halves queued in `heap`.
    fn visit<const KIND: u8, S: Sink>(
        &self,
        entry: &Entry<'_>,
        node: Node,
        n: u32,
        heap: &mut Frontier,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        if n == 0 {
            return;
        }
        let h = node.h.map(|v| v.map(|c| c as f32));
        let z_near = self.view.z_near as f32;
        let r = ScreenRect::of(&h, z_near);
        if self.off_screen(&h, r.as_ref(), z_near) {
            st.off_screen += n as u64;
            return;
        }
        if let (Some(cull), Some(r)) = (entry.cull, r) {
            if self.culled(cull, &r, n) {
                st.culled += n as u64;
                return;
            }
        }
        let (width, height) = (self.view.width, self.view.height);
        let split = node.id < MAX_ID && r.is_some_and(|r| worth_splitting(n, &r, width, height, entry.dense));
        if !split {
            let scalar = scalars_at(&node.weights, entry.cell_scalar);
            let color = entry.cell_color.map(|c| scalars_at(&node.weights, c));
            let normal = self.normal_of(entry.cell, |g| super::map3(g, |v| scalars_at(&node.weights, v)));
            let (g, _) = self.consts_of(entry.word, &node.h, scalar, color, normal, entry.k);
            self.run_cell::<KIND, S>(node.stream, &g, 0..n, entry.early, sink, st);
            return;
        }
        let (i, j) = longest_edge(&node.points);
        let (pa, pb) = halves(&node.points, i, j);
        let (wa, wb) = halves(&node.weights, i, j);
        let (ha, hb) = halves(&node.h, i, j);
        let na = split_count(n, self.seed, entry.word, node.stream);
        let zmin = |h: &[[f64; 4]; 4]| h.iter().map(|v| v[2]).fold(f64::INFINITY, f64::min) as f32;
        for (points, weights, h, id, n) in [(pa, wa, ha, 2 * node.id, na), (pb, wb, hb, 2 * node.id + 1, n - na)] {
            let node = Node { points, weights, h, id, stream: piece_stream(entry.ensemble, id) };
            heap.push(zmin(&h), node, n);
        }
    }

    /// Whether no particle of a node (homogeneous vertices `h`, rectangle `r`) can land on the
    /// screen: its rectangle lies more than a subpixel beyond a side (the margin covers the f32
    /// interpolation of the projection), or every vertex is nearer than the near plane by more
    /// than the f32 rounding of the depths.
    fn off_screen(&self, h: &[[f32; 4]; 4], r: Option<&ScreenRect>, z_near: f32) -> bool {
        let (w, hh) = (self.view.width as f32, self.view.height as f32);
        match r {
            Some(r) => r.x1 < -1.0 || r.y1 < -1.0 || r.x0 >= w + 1.0 || r.y0 >= hh + 1.0,
            None => h.iter().all(|v| v[2] < z_near * (1.0 - 1e-5)),
        }
    }

    /// Whether no particle of a node with rectangle `r` can win a subpixel: it lies in tiles
    /// covered nearer than its nearest depth, or behind every subpixel of the live buffer over
    /// its rectangle (widened by a subpixel for the f32 projection).
    fn culled(&self, cull: Cull<'_>, r: &ScreenRect, n: u32) -> bool {
        let (w, h) = (self.view.width, self.view.height);
        let limit = near_limit(r);
        if !(limit > 0.0) {
            return false;
        }
        if cull.tiles.is_some_and(|t| hidden(t, r)) {
            return true;
        }
        let col = |v: f32, n: u32| (v.max(0.0) as u32).min(n - 1);
        let (x0, x1) = (col(r.x0 - 1.0, w), col(r.x1 + 1.0, w));
        let (y0, y1) = (col(r.y0 - 1.0, h), col(r.y1 + 1.0, h));
        // Reading the buffer costs a load per subpixel: only where it may save more.
        let area = (x1 + 1 - x0) as u64 * (y1 + 1 - y0) as u64;
        area <= SCAN_PER_CANDIDATE * n as u64 && cull.buffer.covered_before(x0, y0, x1 + 1, y1 + 1, pack(limit, 0.0))
    }
}

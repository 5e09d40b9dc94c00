//! A bounding volume hierarchy over the mesh's boundary triangles: median
//! split on the longest centroid axis, up to [`LEAF`] triangles per leaf.
//! Queries report every triangle whose box a ray's box test passes; the exact
//! (watertight) triangle test is the ray caster's own.
//!
//! Own code rather than a crate: the build is ~60 lines, the boxes are f32
//! from f32 points (exact), and the all-hits traversal the walk needs is not
//! the closest-hit query the common crates optimise for.

/// Most triangles in a leaf.
pub const LEAF: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: [f32; 3],
    max: [f32; 3],
    /// Interior: index of the left child (right = left + 1). Leaf: first item.
    first: u32,
    /// 0 for an interior node, else the number of items in the leaf.
    count: u32,
}

/// The hierarchy; items are indices into the caller's triangle list.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices in leaf order.
    pub items: Vec<u32>,
}

impl Bvh {
    /// Builds the hierarchy over triangles given by their three corner points.
    pub fn build(tris: &[[[f32; 3]; 3]]) -> Bvh {
        let boxes: Vec<([f32; 3], [f32; 3], [f32; 3])> = tris
            .iter()
            .map(|t| {
                let mut lo = t[0];
                let mut hi = t[0];
                for p in &t[1..] {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
                let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
                (lo, hi, c)
            })
            .collect();
        let mut items: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![Node { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 }];
        if tris.is_empty() {
            nodes[0].min = [f32::INFINITY; 3];
            nodes[0].max = [f32::NEG_INFINITY; 3];
            return Bvh { nodes, items };
        }
        // explicit stack: (node, start, end)
        let mut stack = vec![(0usize, 0usize, items.len())];
        while let Some((n, s, e)) = stack.pop() {
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            let (mut clo, mut chi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for &i in &items[s..e] {
                let b = &boxes[i as usize];
                for k in 0..3 {
                    lo[k] = lo[k].min(b.0[k]);
                    hi[k] = hi[k].max(b.1[k]);
                    clo[k] = clo[k].min(b.2[k]);
                    chi[k] = chi[k].max(b.2[k]);
                }
            }
            nodes[n].min = lo;
            nodes[n].max = hi;
            let axis = (0..3).max_by(|&a, &b| (chi[a] - clo[a]).total_cmp(&(chi[b] - clo[b]))).unwrap_or(0);
            if e - s <= LEAF || !(chi[axis] > clo[axis]) {
                nodes[n].first = s as u32;
                nodes[n].count = (e - s) as u32;
                continue;
            }
            let mid = s + (e - s) / 2;
            items[s..e].select_nth_unstable_by(mid - s, |&a, &b| {
                boxes[a as usize].2[axis].total_cmp(&boxes[b as usize].2[axis])
            });
            let left = nodes.len();
            nodes.push(Node { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 });
            nodes.push(Node { min: [0.0; 3], max: [0.0; 3], first: 0, count: 0 });
            nodes[n].first = left as u32;
            nodes[n].count = 0;
            stack.push((left, s, mid));
            stack.push((left + 1, mid, e));
        }
        Bvh { nodes, items }
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Calls `f` with every item whose leaf box the ray `o + t d`, t in
    /// `[0, ∞)`, passes through; `stack` is scratch space.
    pub fn for_each_candidate(&self, o: [f64; 3], d: [f64; 3], stack: &mut Vec<u32>, mut f: impl FnMut(u32)) {
        let inv = d.map(|x| 1.0 / x);
        stack.clear();
        stack.push(0);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !slab(node, o, inv) {
                continue;
            }
            if node.count > 0 {
                for &it in &self.items[node.first as usize..(node.first + node.count) as usize] {
                    f(it);
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
    }
}

/// Ray–box test in f64 with a small relative padding, so that a ray grazing a
/// box edge is kept (the triangle test decides).
#[inline]
fn slab(n: &Node, o: [f64; 3], inv: [f64; 3]) -> bool {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let pad = 1e-6 * (n.max[k] as f64 - n.min[k] as f64).abs() + 1e-30;
        let lo = n.min[k] as f64 - pad;
        let hi = n.max[k] as f64 + pad;
        if inv[k].is_infinite() {
            if o[k] < lo || o[k] > hi {
                return false;
            }
            continue;
        }
        let a = (lo - o[k]) * inv[k];
        let b = (hi - o[k]) * inv[k];
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_every_crossed_triangle() {
        // a 10 x 10 grid of unit triangles in the plane z = 0
        let mut tris = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (x, y) = (i as f32, j as f32);
                tris.push([[x, y, 0.0], [x + 1.0, y, 0.0], [x, y + 1.0, 0.0]]);
            }
        }
        let bvh = Bvh::build(&tris);
        let mut stack = Vec::new();
        let mut got = Vec::new();
        bvh.for_each_candidate([3.2, 4.1, 5.0], [0.0, 0.0, -1.0], &mut stack, |i| got.push(i));
        assert!(got.contains(&(3 * 10 + 4)));
        assert!(got.len() < 20, "{}", got.len());
        got.clear();
        bvh.for_each_candidate([3.2, 4.1, 5.0], [0.0, 0.0, 1.0], &mut stack, |i| got.push(i));
        assert!(got.is_empty());
    }
}

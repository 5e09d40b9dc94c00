//! One candidate from its counter to its splat: the whole per-particle rule of
//! the paper (§3.1–3.2) composed from the other modules, in the order every
//! port follows — hash → fold → scalar → (paper/orthographic) acceptance →
//! homogeneous position → near-plane clip → subpixel → (perspective)
//! acceptance → on-screen test → key.

use crate::accept::{accept, perspective_ratio, Perspective};
use crate::fold::{fold, subpixel, subpixel_index, Linear};
use crate::hash::{particle_words, unit};
use crate::shade::Normals;

/// How candidates are accepted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Density {
    /// Paper mode: accepted with probability a(s) (the cell factor is 1).
    Paper,
    /// Physical mode, orthographic camera: τ(s)·k.
    Orthographic,
    /// Physical mode, perspective camera: τ(s)·k·(r/z)/z².
    Perspective(Perspective),
}

/// The frame's constants for the per-candidate rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameConsts {
    /// Seed of the random streams.
    pub seed: u32,
    /// Ensemble (independent pass) number.
    pub ensemble: u32,
    /// Subpixels across (W·l).
    pub width: u32,
    /// Subpixels down (H·l).
    pub height: u32,
    /// Depth of the near plane: nearer particles are clipped.
    pub z_near: f32,
    /// Acceptance rule.
    pub density: Density,
}

/// One cell's constants for the per-candidate rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellConsts {
    /// Global cell id (keys the hash).
    pub cell: u32,
    /// The scalar over the cell.
    pub scalar: Linear<f32>,
    /// The homogeneous subpixel coordinates (X·w, Y·w, z, w) over the cell.
    pub position: Linear<[f32; 4]>,
    /// The plan's acceptance factor k of the cell.
    pub k: f32,
    /// The colour field over the cell when it is not the scalar (a scene's `color_field`): a
    /// drawn particle then carries it instead of the scalar (which still decides the
    /// acceptance). `None`: the scalar colours too.
    pub color: Option<Linear<f32>>,
    /// Shading (a scene's `shading` block): the gradient over the cell and the frame's
    /// [`Normals`]. A drawn particle then carries the word of [`Normals::carried`] (its colour
    /// value's table index and its normal code) as f32 bits instead of its colour value.
    pub normal: Option<(Linear<[f32; 3]>, Normals)>,
}

impl CellConsts {
    /// What a particle drawn at barycentric weights `b` with scalar `s` carries into its key:
    /// the colour value ([`CellConsts::color`], else `s`), or with shading its word.
    #[inline(always)]
    pub fn carried(&self, b: [f32; 3], s: f32) -> f32 {
        carried(self.color.as_ref(), self.normal.as_ref(), b, s)
    }
}

/// [`CellConsts::carried`] from its two parts (for a renderer that keeps particles without a
/// whole cell's constants).
#[inline(always)]
pub fn carried(color: Option<&Linear<f32>>, normal: Option<&(Linear<[f32; 3]>, Normals)>, b: [f32; 3], s: f32) -> f32 {
    let c = color.map_or(s, |c| c.at(b));
    match normal {
        None => c,
        Some((g, n)) => n.carried(c, g.at(b)),
    }
}

/// What became of a candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Rejected by the acceptance test, or nearer than the near plane.
    Rejected,
    /// Accepted but off-screen.
    OffScreen,
    /// On screen behind what its subpixel already holds (only from [`candidate_unless`]'s early
    /// depth test): neither weighed nor tested for acceptance.
    Hidden,
    /// Accepted and on screen: its subpixel, depth and scalar.
    Drawn {
        /// Row-major subpixel index.
        index: u32,
        /// View depth (> 0).
        depth: f32,
        /// What it carries ([`CellConsts::carried`]): the interpolated colour value, or with
        /// shading its word as f32 bits.
        scalar: f32,
    },
}

/// Candidate `j` of `cell`; `weight(s)` is the transfer function's a(s) (paper) or τ(s)
/// (physical) from its table.
#[inline(always)]
pub fn candidate(f: &FrameConsts, cell: &CellConsts, j: u32, weight: impl Fn(f32) -> f32) -> Outcome {
    candidate_unless::<false>(f, cell, j, weight, |_, _| false)
}

/// [`candidate`] with an early depth test when `EARLY`: the candidate is placed and projected
/// first, and if it lands on subpixel `index` at depth `z` with `hidden(index, z)` (the subpixel
/// already holds what no particle at depth `z` can beat) it is [`Outcome::Hidden`] without its
/// scalar, weight or acceptance test. Every other outcome is [`candidate`]'s, bit for bit: the
/// same words feed the same arithmetic, only its order differs (orthographic and paper
/// acceptance come after the projection). Without `EARLY` it is [`candidate`] (acceptance
/// first where the camera allows, so rejected candidates are never projected).
#[inline(always)]
pub fn candidate_unless<const EARLY: bool>(
    f: &FrameConsts,
    cell: &CellConsts,
    j: u32,
    weight: impl Fn(f32) -> f32,
    hidden: impl Fn(u32, f32) -> bool,
) -> Outcome {
    let r = particle_words(f.seed, cell.cell, f.ensemble, j);
    let b = fold(unit(r[0]), unit(r[1]), unit(r[2]));
    // Position, near-plane clip and subpixel: `None` when nearer than the near plane.
    let project = || {
        let h = cell.position.at(b);
        let z = h[2];
        if !(z >= f.z_near) {
            return None;
        }
        let (x, y) = subpixel(h);
        Some((x, y, z))
    };
    let early = if EARLY {
        let Some((x, y, z)) = project() else {
            return Outcome::Rejected;
        };
        if subpixel_index(x, y, f.width, f.height).is_some_and(|index| hidden(index, z)) {
            return Outcome::Hidden;
        }
        Some((x, y, z))
    } else {
        None
    };
    let s = cell.scalar.at(b);
    let w = weight(s);
    let u = unit(r[3]);
    let perspective = match f.density {
        Density::Perspective(p) => Some(p),
        _ => None,
    };
    if perspective.is_none() && !accept(u, w, cell.k) {
        return Outcome::Rejected;
    }
    let Some((x, y, z)) = early.or_else(project) else {
        return Outcome::Rejected;
    };
    if let Some(p) = perspective {
        if !(u < perspective_ratio(w, cell.k, x, y, z, p)) {
            return Outcome::Rejected;
        }
    }
    match subpixel_index(x, y, f.width, f.height) {
        Some(index) => Outcome::Drawn { index, depth: z, scalar: cell.carried(b, s) },
        None => Outcome::OffScreen,
    }
}

/// Paper mode's half of [`candidate`] that no view changes (its acceptance a(s) depends on the
/// scalar only): candidate `j` of the cell keyed `cell` in `ensemble`, with vertex scalars
/// `scalar` and acceptance factor `k`, gives its barycentric weights and scalar when accepted.
/// Followed by [`place`] it is [`candidate`] under [`Density::Paper`], bit for bit (the same
/// words, the same operations), so a renderer may keep the accepted particles of a paper-mode
/// plan and only place them for each new view.
#[inline(always)]
pub fn paper_accepted(
    seed: u32,
    ensemble: u32,
    cell: u32,
    scalar: &Linear<f32>,
    k: f32,
    j: u32,
    weight: impl Fn(f32) -> f32,
) -> Option<([f32; 3], f32)> {
    let r = particle_words(seed, cell, ensemble, j);
    let b = fold(unit(r[0]), unit(r[1]), unit(r[2]));
    let s = scalar.at(b);
    accept(unit(r[3]), weight(s), k).then_some((b, s))
}

/// Where a particle lands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Placed {
    /// Nearer than the near plane (clipped: [`Outcome::Rejected`]).
    Near,
    /// Beyond the near plane, off screen ([`Outcome::OffScreen`]).
    Off,
    /// On screen: its subpixel and view depth.
    On {
        /// Row-major subpixel index.
        index: u32,
        /// View depth (> 0).
        depth: f32,
    },
}

/// The view's half of a candidate: where the particle at barycentric weights `b` of a
/// tetrahedron with homogeneous subpixel vertices `position` lands in the view of `f` (the
/// position, near-plane clip and subpixel steps of [`candidate`], in its order).
#[inline(always)]
pub fn place(f: &FrameConsts, position: &Linear<[f32; 4]>, b: [f32; 3]) -> Placed {
    let h = position.at(b);
    let z = h[2];
    if !(z >= f.z_near) {
        return Placed::Near;
    }
    let (x, y) = subpixel(h);
    match subpixel_index(x, y, f.width, f.height) {
        Some(index) => Placed::On { index, depth: z },
        None => Placed::Off,
    }
}

/// Candidates per [`candidates_unless`] block.
pub const LANES: usize = 8;

/// What became of a block of [`LANES`] consecutive candidates: bit `l` of each mask is
/// candidate `j0 + l`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lanes {
    /// Hidden by the early depth test ([`Outcome::Hidden`]).
    pub hidden: u32,
    /// Accepted, on screen or off ([`Outcome::OffScreen`] or [`Outcome::Drawn`]).
    pub accepted: u32,
    /// Accepted and on screen ([`Outcome::Drawn`]): `index`, `depth` and `scalar` hold it
    /// (`scalar` the colour field's value where the cell has one).
    pub drawn: u32,
    /// Row-major subpixel index per lane.
    pub index: [u32; LANES],
    /// View depth per lane.
    pub depth: [f32; LANES],
    /// Interpolated scalar per lane (left 0 when every lane is hidden or nearer than the near
    /// plane: the block is then returned before its lanes are weighed).
    pub scalar: [f32; LANES],
}

/// Candidates `j0 .. j0 + LANES` of `cell` side by side: lane `l` has exactly the outcome of
/// [`candidate_unless`]`::<EARLY>(f, cell, j0 + l, weight, hidden)` (the same functions on the
/// same words; only the order of evaluation differs, and every lane is carried through every
/// step with masks instead of branches, so the steps vectorise). `hidden` is asked only for
/// lanes on screen beyond the near plane.
#[inline(always)]
pub fn candidates_unless<const EARLY: bool>(
    f: &FrameConsts,
    cell: &CellConsts,
    j0: u32,
    weight: impl Fn(f32) -> f32,
    hidden: impl Fn(u32, f32) -> bool,
) -> Lanes {
    let mut out = Lanes::default();
    let (mut x, mut y, mut u, mut near, mut on) = ([0f32; LANES], [0f32; LANES], [0f32; LANES], 0u32, 0u32);
    let mut b = [[0f32; 3]; LANES];
    for l in 0..LANES {
        let r = particle_words(f.seed, cell.cell, f.ensemble, j0.wrapping_add(l as u32));
        b[l] = fold(unit(r[0]), unit(r[1]), unit(r[2]));
        u[l] = unit(r[3]);
        let h = cell.position.at(b[l]);
        out.depth[l] = h[2];
        (x[l], y[l]) = subpixel(h);
        near |= ((h[2] >= f.z_near) as u32) << l;
        let index = subpixel_index(x[l], y[l], f.width, f.height);
        on |= (index.is_some() as u32) << l;
        out.index[l] = index.unwrap_or(0);
    }
    let visible = near & on;
    if EARLY {
        for l in 0..LANES {
            if visible >> l & 1 == 1 && hidden(out.index[l], out.depth[l]) {
                out.hidden |= 1 << l;
            }
        }
        // No lane left to weigh (the common case behind an opaque front): nothing is accepted.
        if near & !out.hidden == 0 {
            return out;
        }
    }
    for (s, b) in out.scalar.iter_mut().zip(b) {
        *s = cell.scalar.at(b);
    }
    let mut accepted = 0u32;
    for l in 0..LANES {
        let w = weight(out.scalar[l]);
        let ok = match f.density {
            Density::Perspective(p) => u[l] < perspective_ratio(w, cell.k, x[l], y[l], out.depth[l], p),
            _ => accept(u[l], w, cell.k),
        };
        accepted |= (ok as u32) << l;
    }
    out.accepted = accepted & near & !out.hidden;
    out.drawn = out.accepted & on;
    if cell.color.is_some() || cell.normal.is_some() {
        for (l, (s, b)) in out.scalar.iter_mut().zip(b).enumerate() {
            if out.drawn >> l & 1 == 1 {
                *s = cell.carried(b, *s);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hash::particle_words;

    /// A cell straddling the near plane and the screen's sides, so every outcome occurs.
    fn cell(seed: u32) -> CellConsts {
        let w = |k: u32| unit(particle_words(seed, 7, 0, k)[0]);
        let h = [0u32, 1, 2, 3].map(|v| {
            let z = 0.2 + 3.0 * w(4 * v);
            [(w(4 * v + 1) * 140.0 - 20.0) * z, (w(4 * v + 2) * 100.0 - 10.0) * z, z, z]
        });
        let s = [0u32, 1, 2, 3].map(|v| w(40 + v));
        CellConsts {
            cell: 5,
            scalar: Linear::<f32>::new(s),
            position: Linear::<[f32; 4]>::new(h),
            k: 0.8,
            color: None,
            normal: None,
        }
    }

    #[test]
    fn the_early_depth_test_changes_only_what_it_hides() {
        let p = Perspective { cx: 50.0, cy: 40.0, c: 1e-3 };
        for density in [Density::Paper, Density::Orthographic, Density::Perspective(p)] {
            let f = FrameConsts { seed: 3, ensemble: 2, width: 100, height: 80, z_near: 0.5, density };
            let mut seen = [0u32; 4];
            for seed in 0..8 {
                let g = cell(seed);
                let weight = |s: f32| s.clamp(0.0, 1.0);
                // An arbitrary hiding rule of the subpixel and depth.
                let hidden = |i: u32, z: f32| (i ^ z.to_bits() >> 7).is_multiple_of(3);
                for j in 0..2000 {
                    let plain = candidate(&f, &g, j, weight);
                    let early = candidate_unless::<true>(&f, &g, j, weight, hidden);
                    let none = candidate_unless::<true>(&f, &g, j, weight, |_, _| false);
                    assert_eq!(none, plain, "{density:?} j {j}");
                    match (plain, early) {
                        (Outcome::Drawn { index, depth, .. }, Outcome::Hidden) => {
                            assert!(hidden(index, depth));
                            seen[0] += 1;
                        }
                        (Outcome::Drawn { index, depth, .. }, e) => {
                            assert!(!hidden(index, depth) && e == plain, "{density:?} j {j}");
                            seen[1] += 1;
                        }
                        // Rejected or off-screen: hidden only if it was on screen.
                        (_, Outcome::Hidden) => seen[2] += 1,
                        (_, e) => {
                            assert_eq!(e, plain, "{density:?} j {j}");
                            seen[3] += 1;
                        }
                    }
                }
            }
            assert!(seen.iter().all(|&n| n > 50), "{density:?}: every case occurs {seen:?}");
        }
    }

    /// A separate colour field changes only what a drawn particle carries: the same candidates
    /// are drawn where they were, carrying the colour field at their position (one by one and
    /// in blocks alike).
    #[test]
    fn a_colour_field_changes_only_the_carried_scalar() {
        let p = Perspective { cx: 50.0, cy: 40.0, c: 1e-3 };
        for density in [Density::Paper, Density::Orthographic, Density::Perspective(p)] {
            let f = FrameConsts { seed: 2, ensemble: 1, width: 100, height: 80, z_near: 0.5, density };
            let mut drawn = 0;
            for seed in 0..4 {
                let g = cell(seed);
                let colour = [3.0f32, -1.0, 0.5, 7.0];
                let c = CellConsts { color: Some(Linear::<f32>::new(colour)), ..g };
                let weight = |s: f32| s.clamp(0.0, 1.0);
                for j0 in (0..2000).step_by(LANES) {
                    let lanes = candidates_unless::<false>(&f, &c, j0, weight, |_, _| false);
                    for l in 0..LANES {
                        let j = j0 + l as u32;
                        let (plain, coloured) = (candidate(&f, &g, j, weight), candidate(&f, &c, j, weight));
                        match (plain, coloured) {
                            (Outcome::Drawn { index, depth, .. }, Outcome::Drawn { index: i2, depth: d2, scalar }) => {
                                assert_eq!((index, depth), (i2, d2));
                                // The colour at the particle's weights, by the same interpolation.
                                let r = particle_words(f.seed, g.cell, f.ensemble, j);
                                let b = fold(unit(r[0]), unit(r[1]), unit(r[2]));
                                assert_eq!(scalar, Linear::<f32>::new(colour).at(b));
                                assert_eq!(lanes.scalar[l], scalar);
                                assert!(lanes.drawn >> l & 1 == 1);
                                drawn += 1;
                            }
                            (a, b) => {
                                assert_eq!(a, b, "{density:?} j {j}");
                                assert!(lanes.drawn >> l & 1 == 0);
                            }
                        }
                    }
                }
            }
            assert!(drawn > 100, "{density:?}: {drawn} drawn");
        }
    }

    /// Paper mode split in two — the view-independent acceptance, then the placement — is the
    /// single-candidate rule, outcome by outcome, bit for bit.
    #[test]
    fn paper_mode_in_two_halves_is_the_candidate_rule() {
        let f = FrameConsts { seed: 5, ensemble: 3, width: 100, height: 80, z_near: 0.5, density: Density::Paper };
        let mut seen = [0u32; 4];
        for seed in 0..8 {
            let g = cell(seed);
            let weight = |s: f32| s.clamp(0.0, 1.0);
            for j in 0..3000 {
                let two = match paper_accepted(f.seed, f.ensemble, g.cell, &g.scalar, g.k, j, weight) {
                    None => Outcome::Rejected,
                    Some((b, s)) => match place(&f, &g.position, b) {
                        Placed::Near => Outcome::Rejected,
                        Placed::Off => Outcome::OffScreen,
                        Placed::On { index, depth } => Outcome::Drawn { index, depth, scalar: s },
                    },
                };
                let one = candidate(&f, &g, j, weight);
                assert_eq!(two, one, "seed {seed} j {j}");
                seen[match one {
                    Outcome::Rejected => 0,
                    Outcome::OffScreen => 1,
                    Outcome::Drawn { .. } => 2,
                    Outcome::Hidden => 3,
                }] += 1;
            }
        }
        assert!(seen[..3].iter().all(|&n| n > 100), "every outcome occurs: {seen:?}");
    }

    /// Lane by lane, a block is the single-candidate rule, early test on and off (hiding a
    /// quarter of the candidates, and all but a sixteenth: then whole blocks are hidden).
    #[test]
    fn a_block_is_its_candidates_one_by_one() {
        let p = Perspective { cx: 50.0, cy: 40.0, c: 1e-3 };
        for (density, rare) in [Density::Paper, Density::Orthographic, Density::Perspective(p)]
            .into_iter()
            .flat_map(|d| [(d, true), (d, false)])
        {
            let f = FrameConsts { seed: 11, ensemble: 1, width: 100, height: 80, z_near: 0.5, density };
            let (mut hits, mut whole) = (0, 0);
            for seed in 0..8 {
                let g = cell(seed);
                let weight = |s: f32| s.clamp(0.0, 1.0);
                let hidden = |i: u32, z: f32| (i ^ z.to_bits() >> 5).is_multiple_of(4) == rare;
                for j0 in (0..4000).step_by(LANES) {
                    let a = candidates_unless::<true>(&f, &g, j0, weight, hidden);
                    whole += (a.hidden == (1 << LANES) - 1) as u32;
                    let b = candidates_unless::<false>(&f, &g, j0, weight, hidden);
                    for (lanes, early) in [(a, true), (b, false)] {
                        for l in 0..LANES {
                            let j = j0 + l as u32;
                            let one = if early {
                                candidate_unless::<true>(&f, &g, j, weight, hidden)
                            } else {
                                candidate(&f, &g, j, weight)
                            };
                            let bit = |m: u32| m >> l & 1 == 1;
                            let got = if bit(lanes.hidden) {
                                Outcome::Hidden
                            } else if bit(lanes.drawn) {
                                hits += 1;
                                Outcome::Drawn { index: lanes.index[l], depth: lanes.depth[l], scalar: lanes.scalar[l] }
                            } else if bit(lanes.accepted) {
                                Outcome::OffScreen
                            } else {
                                Outcome::Rejected
                            };
                            // Bit for bit (the f32 fields compare exactly here: no NaN is drawn).
                            assert_eq!(got, one, "{density:?} early {early} j {j}");
                        }
                    }
                }
            }
            assert!(hits > 1000, "{density:?}: {hits} drawn");
            assert!(rare || whole > 100, "{density:?}: {whole} whole blocks hidden");
        }
    }
}

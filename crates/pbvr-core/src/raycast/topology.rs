//! Face adjacency of the tetrahedra a ray caster walks through: for each
//! (tetrahedron, face) the neighbour across it, and the boundary faces (faces
//! with no neighbour), found by sorting the faces' sorted vertex triples.

use crate::mesh::Tets;
use rayon::prelude::*;

/// Local vertices of face `k` (the face opposite vertex `k`), ordered so that
/// the face normal (b − a) × (c − a) points out of a positively oriented tetrahedron.
pub const FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

/// Marks a face without a neighbour in [`Topology::neighbor`].
pub const BOUNDARY: u32 = u32::MAX;

/// Neighbours across faces and the list of boundary faces.
#[derive(Clone, Debug)]
pub struct Topology {
    /// `neighbor[4 t + k]` = `4 t' + k'` (the same face seen from tetrahedron
    /// t'), or [`BOUNDARY`]; tetrahedra not in the active set are all boundary.
    pub neighbor: Vec<u32>,
    /// Boundary faces as `4 t + k`.
    pub boundary: Vec<u32>,
    /// Faces shared by more than two tetrahedra (non-manifold; treated as boundary beyond the first pair).
    pub nonmanifold: usize,
}

impl Topology {
    /// Builds the adjacency of the tetrahedra `active` (indices into `tets`;
    /// all of them when `None`).
    pub fn build(tets: &Tets, active: Option<&[u32]>) -> Topology {
        let mut faces: Vec<([u32; 3], u32)> = match active {
            Some(a) => a.par_iter().flat_map_iter(|&t| face_keys(tets, t)).collect(),
            None => (0..tets.len() as u32).into_par_iter().flat_map_iter(|t| face_keys(tets, t)).collect(),
        };
        faces.par_sort_unstable();
        let mut neighbor = vec![BOUNDARY; tets.len() * 4];
        let mut boundary = Vec::new();
        let mut nonmanifold = 0;
        let mut i = 0;
        while i < faces.len() {
            let mut j = i + 1;
            while j < faces.len() && faces[j].0 == faces[i].0 {
                j += 1;
            }
            if j - i >= 2 {
                let (f, g) = (faces[i].1, faces[i + 1].1);
                neighbor[f as usize] = g;
                neighbor[g as usize] = f;
                if j - i > 2 {
                    nonmanifold += 1;
                    boundary.extend(faces[i + 2..j].iter().map(|p| p.1));
                }
            } else {
                boundary.push(faces[i].1);
            }
            i = j;
        }
        Topology { neighbor, boundary, nonmanifold }
    }
}

fn face_keys(tets: &Tets, t: u32) -> impl Iterator<Item = ([u32; 3], u32)> + '_ {
    let v = tets.get(t as usize);
    (0..4).map(move |k| {
        let f = FACES[k];
        let mut key = [v[f[0]], v[f[1]], v[f[2]]];
        key.sort_unstable();
        (key, t * 4 + k as u32)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::Block;

    #[test]
    fn block_boundary_and_outward_faces() {
        let m = Block { dims: [2, 3, 4], lo: [0.0; 3], hi: [1.0; 3] }.build(&["linear"]).unwrap();
        let topo = Topology::build(&m.tets, None);
        // each cube face on the surface is two triangles
        assert_eq!(topo.boundary.len(), 2 * 2 * (2 * 3 + 3 * 4 + 2 * 4));
        assert_eq!(topo.nonmanifold, 0);
        for (f, &g) in topo.neighbor.iter().enumerate() {
            if g != BOUNDARY {
                assert_eq!(topo.neighbor[g as usize], f as u32);
            }
        }
        // outward normals: the face normal points away from the opposite vertex
        for (t, v) in m.tets.iter().enumerate() {
            for k in 0..4 {
                let [a, b, c] = FACES[k].map(|i| glam::DVec3::from(m.point(v[i])));
                let n = (b - a).cross(c - a);
                let opp = glam::DVec3::from(m.point(v[k]));
                assert!(n.dot(opp - a) < 0.0, "tet {t} face {k}");
            }
        }
    }
}

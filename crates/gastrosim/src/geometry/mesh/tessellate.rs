//! Triangulations of parametric surfaces: the test meshes of the import (a tessellated
//! cylinder, surface of revolution, stomach) and the built-in example mesh, with the irregular
//! triangles a segmentation gives (jittered vertices, diagonals flipped at random).

use super::TriMesh;
use crate::geometry::SurfaceMap;
use crate::rng::SplitMix64;
use std::f64::consts::PI;

/// How to triangulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tessellation {
    /// Vertices around each ring.
    pub around: usize,
    /// Rings of vertices along (the two end rings included).
    pub along: usize,
    /// Random displacement of the vertices in parameter space, as a fraction of the lattice
    /// step (0: a regular lattice); the end rings stay on the ends.
    pub jitter: f64,
    /// Seed of the jitter and of the diagonal choice; 0 gives alternating diagonals.
    pub seed: u64,
}

/// Triangulate `map` over the lattice of `tess`, the triangles counter-clockwise seen from
/// the side the grid's normal points to. The along-parameter is spaced like the grid's
/// rings, at equal mean meridian arc length.
pub fn tessellate<M: SurfaceMap>(map: &M, tess: Tessellation) -> TriMesh {
    let (n1, n2) = (tess.around.max(3), tess.along.max(2));
    let ts = crate::geometry::equal_meridian_parameters(map, n2);
    let mut rng = SplitMix64(tess.seed);
    let mut vertices = Vec::with_capacity(n1 * n2);
    for (j, &t0) in ts.iter().enumerate() {
        let shift = if tess.seed == 0 { 0.0 } else { rng.unit() };
        for i in 0..n1 {
            let (mut th, mut t) = (2.0 * PI * (i as f64 + shift) / n1 as f64, t0);
            if tess.jitter > 0.0 && j > 0 && j + 1 < n2 {
                th += tess.jitter * rng.symmetric() * PI / n1 as f64;
                let (lo, hi) = (ts[j - 1], ts[j + 1]);
                t += tess.jitter * rng.symmetric() * 0.5 * (t0 - lo).min(hi - t0);
            }
            vertices.push(map.point(th, t));
        }
    }
    let mut triangles = Vec::with_capacity(2 * n1 * (n2 - 1));
    for j in 0..n2 - 1 {
        for i in 0..n1 {
            let a = i + n1 * j;
            let b = (i + 1) % n1 + n1 * j;
            let c = (i + 1) % n1 + n1 * (j + 1);
            let d = i + n1 * (j + 1);
            let flip = if tess.seed == 0 {
                (i + j) % 2 == 1
            } else {
                rng.unit() < 0.5
            };
            if flip {
                triangles.push([a, b, d]);
                triangles.push([b, c, d]);
            } else {
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
    }
    TriMesh {
        vertices,
        triangles,
        point_data: Vec::new(),
    }
}

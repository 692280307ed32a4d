//! The checks a triangulated tube must pass before it is parametrised, and what they find:
//! one connected, orientable, manifold surface with exactly two boundary loops and no
//! handles, its triangles oriented with the normals pointing out of the enclosed volume.

use super::{MeshError, TriMesh};
use crate::vec3::{add_to, cross, dot, norm, scale, sub, V3};

/// A checked tube: compacted vertices, outward-oriented triangles, its two boundary loops.
#[derive(Debug, Clone)]
pub(super) struct Tube {
    /// Vertex positions (cm); only the vertices some triangle uses.
    pub vertices: Vec<V3>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[usize; 3]>,
    /// The start loop and the end loop, as vertex lists in the order of their boundary edges.
    pub loops: [Vec<usize>; 2],
    /// The median edge length (cm).
    pub median_edge: f64,
    /// The file's vertex index of each compacted vertex.
    pub original_index: Vec<usize>,
}

/// A vertex's position for messages, in the file's numbering.
fn at(mesh: &TriMesh, v: usize) -> String {
    let p = mesh.vertices[v];
    format!("vertex {v} at ({:.4}, {:.4}, {:.4}) cm", p[0], p[1], p[2])
}

/// Check `mesh` and orient it. `start` picks the start loop: the one whose centroid is
/// nearest to it; without it, the loop holding the lowest-numbered vertex.
pub(super) fn check(mesh: &TriMesh, start: Option<V3>) -> Result<Tube, MeshError> {
    let nv = mesh.vertices.len();
    if mesh.triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&v| v >= nv) {
            return Err(MeshError::BadIndex {
                triangle: t,
                index: bad,
                vertices: nv,
            });
        }
    }
    // Compact: only the vertices some triangle uses.
    let mut new_index = vec![usize::MAX; nv];
    let mut original_index = Vec::new();
    for tri in &mesh.triangles {
        for &v in tri {
            if new_index[v] == usize::MAX {
                if !mesh.vertices[v].iter().all(|c| c.is_finite()) {
                    return Err(MeshError::NonFinite { vertex: v });
                }
                new_index[v] = original_index.len();
                original_index.push(v);
            }
        }
    }
    let vertices: Vec<V3> = original_index.iter().map(|&v| mesh.vertices[v]).collect();
    let mut triangles: Vec<[usize; 3]> = mesh
        .triangles
        .iter()
        .map(|t| [new_index[t[0]], new_index[t[1]], new_index[t[2]]])
        .collect();

    // Degenerate triangles: a repeated vertex, or an area below round-off of the mesh's size.
    let (lo, hi) = bounds(&vertices);
    let diag = norm(sub(hi, lo));
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|v| vertices[v]);
        let area = 0.5 * norm(cross(sub(b, a), sub(c, a)));
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] || area <= 1e-12 * diag * diag {
            return Err(MeshError::Degenerate {
                triangle: t,
                area_cm2: area,
                corners: mesh.triangles[t],
            });
        }
    }

    // Edges: (low, high, triangle, whether the triangle runs low → high).
    let mut edges: Vec<(usize, usize, usize, bool)> = Vec::with_capacity(3 * triangles.len());
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), t, a < b));
        }
    }
    edges.sort_unstable();
    let mut lengths = Vec::new();
    let mut neighbours: Vec<(usize, usize, bool)> = Vec::new(); // (t, u, same direction)
    let mut boundary: Vec<(usize, usize)> = Vec::new(); // directed boundary edges
    let mut e = 0;
    while e < edges.len() {
        let mut f = e + 1;
        while f < edges.len() && edges[f].0 == edges[e].0 && edges[f].1 == edges[e].1 {
            f += 1;
        }
        let (a, b) = (edges[e].0, edges[e].1);
        lengths.push(norm(sub(vertices[a], vertices[b])));
        match f - e {
            1 => {
                let (_, _, _, fwd) = edges[e];
                boundary.push(if fwd { (a, b) } else { (b, a) });
            }
            2 => neighbours.push((edges[e].2, edges[e + 1].2, edges[e].3 == edges[e + 1].3)),
            n => {
                return Err(MeshError::NonManifoldEdge {
                    edge: format!(
                        "{} – {}",
                        at(mesh, original_index[a]),
                        at(mesh, original_index[b])
                    ),
                    triangles: n,
                })
            }
        }
        e = f;
    }
    let n_edges = lengths.len();
    lengths.sort_unstable_by(f64::total_cmp);
    let median_edge = lengths[lengths.len() / 2];

    // A manifold boundary vertex has exactly two boundary edges; more is a pinch.
    let mut degree = vec![0usize; vertices.len()];
    for &(a, b) in &boundary {
        degree[a] += 1;
        degree[b] += 1;
    }
    if let Some(v) = (0..vertices.len()).find(|&v| degree[v] > 2) {
        return Err(MeshError::NonManifoldVertex {
            vertex: at(mesh, original_index[v]),
        });
    }
    // Connected components and orientation, by a walk over shared edges.
    let nt = triangles.len();
    let mut adj: Vec<Vec<(usize, bool)>> = vec![Vec::new(); nt];
    for &(t, u, same) in &neighbours {
        adj[t].push((u, same));
        adj[u].push((t, same));
    }
    let mut flip: Vec<Option<bool>> = vec![None; nt];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for seed in 0..nt {
        if flip[seed].is_some() {
            continue;
        }
        flip[seed] = Some(false);
        stack.push(seed);
        let mut size = 0;
        while let Some(t) = stack.pop() {
            size += 1;
            let ft = flip[t].unwrap();
            for &(u, same) in &adj[t] {
                // Two triangles that run a shared edge the same way disagree in orientation.
                let want = ft ^ same;
                match flip[u] {
                    None => {
                        flip[u] = Some(want);
                        stack.push(u);
                    }
                    Some(fu) if fu != want => {
                        return Err(MeshError::NotOrientable {
                            triangle: u,
                            neighbour: t,
                        })
                    }
                    _ => {}
                }
            }
        }
        sizes.push(size);
    }
    if sizes.len() > 1 {
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        return Err(MeshError::Components { sizes });
    }
    let flipped: Vec<usize> = (0..nt).filter(|&t| flip[t] == Some(true)).collect();
    if !flipped.is_empty() {
        // The orientation of the majority is the mesh's; the others are inverted.
        let minority: Vec<usize> = if 2 * flipped.len() <= nt {
            flipped
        } else {
            (0..nt).filter(|&t| flip[t] == Some(false)).collect()
        };
        return Err(MeshError::Inverted {
            count: minority.len(),
            first: minority[0],
        });
    }

    // Boundary loops: with the orientation consistent, every boundary vertex starts exactly
    // one boundary edge and ends one.
    let mut next = vec![usize::MAX; vertices.len()];
    for &(a, b) in &boundary {
        next[a] = b;
    }
    let mut seen = vec![false; vertices.len()];
    let mut loops: Vec<Vec<usize>> = Vec::new();
    let mut starts: Vec<usize> = boundary.iter().map(|&(a, _)| a).collect();
    starts.sort_unstable();
    for s in starts {
        if seen[s] {
            continue;
        }
        let mut l = Vec::new();
        let mut v = s;
        while !seen[v] {
            seen[v] = true;
            l.push(v);
            v = next[v];
            if v == usize::MAX {
                return Err(MeshError::NonManifoldVertex {
                    vertex: at(mesh, original_index[*l.last().unwrap()]),
                });
            }
        }
        loops.push(l);
    }
    if loops.len() != 2 {
        return Err(MeshError::NotATube {
            loops: loops.iter().map(Vec::len).collect(),
        });
    }
    let euler = vertices.len() as i64 - n_edges as i64 + nt as i64;
    if euler != 0 {
        return Err(MeshError::Handles { euler });
    }

    // Which loop starts the tube.
    let centroid = |l: &[usize]| {
        let mut c = [0.0; 3];
        for &v in l {
            add_to(&mut c, vertices[v]);
        }
        scale(1.0 / l.len() as f64, c)
    };
    let first_is_start = match start {
        Some(p) => norm(sub(centroid(&loops[0]), p)) <= norm(sub(centroid(&loops[1]), p)),
        None => {
            let low = |l: &[usize]| l.iter().map(|&v| original_index[v]).min().unwrap();
            low(&loops[0]) < low(&loops[1])
        }
    };
    let [mut l0, mut l1] = [loops[0].clone(), loops[1].clone()];
    if !first_is_start {
        std::mem::swap(&mut l0, &mut l1);
    }

    // Outward normals: the volume enclosed by the surface and two fans over its loops must be
    // positive; each fan triangle runs its boundary edge against the surface's triangle.
    let mut vol = 0.0;
    for tri in &triangles {
        let [a, b, c] = tri.map(|v| vertices[v]);
        vol += dot(a, cross(b, c));
    }
    for l in [&l0, &l1] {
        let c = centroid(l);
        for k in 0..l.len() {
            let (a, b) = (vertices[l[k]], vertices[l[(k + 1) % l.len()]]);
            vol += dot(c, cross(b, a));
        }
    }
    if vol < 0.0 {
        for t in &mut triangles {
            t.swap(1, 2);
        }
        l0.reverse();
        l1.reverse();
    }
    Ok(Tube {
        vertices,
        triangles,
        loops: [l0, l1],
        median_edge,
        original_index,
    })
}

/// Lower and upper corners of the bounding box.
pub(super) fn bounds(v: &[V3]) -> (V3, V3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

//! The harmonic coordinate along a tube: the piecewise-linear `u` with `Δu = 0` (cotangent
//! Laplacian, i.e. linear finite elements) and `u = 0` on the start loop, `u = 1` on the end
//! loop, by a sparse Cholesky factorisation (faer).

use super::topology::Tube;
use super::MeshError;
use crate::vec3::{cross, dot, norm, sub};
use faer::sparse::{SparseColMat, Triplet};
use faer::Side;

/// Cotangent weights `w_ab = ½ (cot α + cot β)` of every edge, as (a, b, w) with a < b,
/// summed over the edge's triangles.
pub(super) fn cotangent_weights(tube: &Tube) -> Vec<(usize, usize, f64)> {
    let x = &tube.vertices;
    let mut w: Vec<(usize, usize, f64)> = Vec::with_capacity(3 * tube.triangles.len());
    for tri in &tube.triangles {
        for k in 0..3 {
            let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let (ea, eb) = (sub(x[a], x[c]), sub(x[b], x[c]));
            let cot = dot(ea, eb) / norm(cross(ea, eb));
            w.push((a.min(b), a.max(b), 0.5 * cot));
        }
    }
    w.sort_unstable_by_key(|p| (p.0, p.1));
    let mut out: Vec<(usize, usize, f64)> = Vec::with_capacity(w.len() / 2 + 1);
    for (a, b, v) in w {
        match out.last_mut() {
            Some(last) if last.0 == a && last.1 == b => last.2 += v,
            _ => out.push((a, b, v)),
        }
    }
    out
}

/// The harmonic coordinate at every vertex of `tube`.
pub(super) fn along_coordinate(tube: &Tube) -> Result<Vec<f64>, MeshError> {
    let n = tube.vertices.len();
    let mut u = vec![f64::NAN; n];
    for &v in &tube.loops[0] {
        u[v] = 0.0;
    }
    for &v in &tube.loops[1] {
        u[v] = 1.0;
    }
    // Unknowns: the interior vertices.
    let mut index = vec![usize::MAX; n];
    let mut m = 0;
    for v in 0..n {
        if u[v].is_nan() {
            index[v] = m;
            m += 1;
        }
    }
    if m == 0 {
        return Ok(u);
    }
    let weights = cotangent_weights(tube);
    let mut triplets = Vec::with_capacity(2 * weights.len() + m);
    let mut diag = vec![0.0; m];
    let mut rhs = vec![0.0; m];
    for &(a, b, w) in &weights {
        match (index[a], index[b]) {
            (usize::MAX, usize::MAX) => {}
            (ia, usize::MAX) => {
                diag[ia] += w;
                rhs[ia] += w * u[b];
            }
            (usize::MAX, ib) => {
                diag[ib] += w;
                rhs[ib] += w * u[a];
            }
            (ia, ib) => {
                diag[ia] += w;
                diag[ib] += w;
                triplets.push(Triplet::new(ia.max(ib), ia.min(ib), -w));
            }
        }
    }
    for (i, &d) in diag.iter().enumerate() {
        triplets.push(Triplet::new(i, i, d));
    }
    let singular = || MeshError::Harmonic {
        why: "the cotangent Laplacian is singular (the mesh has triangles too flat for it)".into(),
    };
    let k = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &triplets)
        .map_err(|_| singular())?;
    let llt = k.sp_cholesky(Side::Lower).map_err(|_| singular())?;
    let mut b = faer::Mat::<f64>::from_fn(m, 1, |i, _| rhs[i]);
    use faer::linalg::solvers::SolveCore;
    llt.solve_in_place_with_conj(faer::Conj::No, b.as_mut());
    for v in 0..n {
        if index[v] != usize::MAX {
            u[v] = b[(index[v], 0)];
        }
    }
    if let Some(v) = u.iter().position(|x| !x.is_finite()) {
        return Err(MeshError::Harmonic {
            why: format!("non-finite coordinate at vertex {}", tube.original_index[v]),
        });
    }
    Ok(u)
}

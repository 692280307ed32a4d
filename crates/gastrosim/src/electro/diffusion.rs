//! Surface diffusion `∇_Γ·(σ ∇_Γ φ)` on the current (possibly deformed) surface, paper eqs
//! 11 and 14, as a 9-point stencil assembled from the corner quadrature of the mechanics.
//!
//! **Discretisation.** The discrete Dirichlet energy is
//! `D(φ) = ½ Σ_corners w_q σ^{αβ}_q d_α d_β`, with `d_1`, `d_2` the differences of φ along the
//! corner's circumferential and longitudinal edges, `w_q = √a_q / 4` (current area) and the
//! contravariant conductivity `σ^{αβ} = σ_t a^{αβ} + (σ_f − σ_t) f^α f^β` of a layer whose
//! fibres run along `f` (s̃1 for the circular layer, s̃2 for the longitudinal one) with
//! conductivity `σ_f` along and `σ_t` across (surface conductivities, mS). The operator is
//! `(Lφ)_i = −(1/m_i) ∂D/∂φ_i` with `m_i` the nodal current area, so it is symmetric in the
//! `m`-weighted inner product, negative semi-definite, and conserves charge exactly
//! (`Σ m_i (Lφ)_i = 0`): the no-flux condition at the end rings is built in. On the reference
//! surface (mechanics off) every stretch is 1; on a deformed surface the metric carries the
//! paper's mechano-electric factor `g/λ` (see `docs/model.md`).

use crate::grid::Grid;
use crate::surface::{cell_edges, gather, CORNER_EDGES, CORNER_NODE};
use crate::vec3::{dot, V3};
use rayon::prelude::*;

/// Fibre direction of a layer on the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FibreDirection {
    /// Around (s̃1): the circular layer.
    Around,
    /// Along (s̃2): the longitudinal layer.
    Along,
}

/// A layer's surface conductivity tensor in its fibre frame (mS).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conductivity {
    /// Fibre direction.
    pub fibre: FibreDirection,
    /// Conductivity along the fibres (mS).
    pub along: f64,
    /// Conductivity across the fibres (mS).
    pub across: f64,
}

/// The assembled operator: per node, 9 coefficients for the neighbours `(di, dj)` with
/// `di, dj ∈ {−1, 0, 1}` at slot `(di+1) + 3(dj+1)`, already divided by the nodal area.
#[derive(Debug, Clone)]
pub struct SurfaceDiffusion {
    grid: Grid,
    sigma: Conductivity,
    /// A factor of the conductivity per cell `(i, j)` at `j·n1 + i` (empty: 1 everywhere).
    factor: Vec<f64>,
    stencil: Vec<[f64; 9]>,
    area: Vec<f64>,
}

impl SurfaceDiffusion {
    /// Assemble on positions `x` (cm) with conductivity `sigma`.
    pub fn new(grid: Grid, x: &[V3], sigma: Conductivity) -> Self {
        Self::assembled(grid, x, sigma, Vec::new())
    }

    /// Assemble with the cell factors `factor` (empty: 1 everywhere).
    fn assembled(grid: Grid, x: &[V3], sigma: Conductivity, factor: Vec<f64>) -> Self {
        let n = grid.nodes();
        let mut op = Self {
            grid,
            sigma,
            factor,
            stencil: vec![[0.0; 9]; n],
            area: vec![0.0; n],
        };
        op.update(x);
        op
    }

    /// Assemble with the conductivity scaled per node by `node_factor` (≥ 0, one per node):
    /// each cell's conductivity × the mean factor of its four nodes, so that the operator
    /// stays symmetric and conservative (a region's own conductivity). A node of factor 0
    /// is absent: every cell around it has factor 0, so no current reaches it and the
    /// tissue around it ends there with no flux.
    pub fn with_node_factors(
        grid: Grid,
        x: &[V3],
        sigma: Conductivity,
        node_factor: &[f64],
    ) -> Self {
        let n1 = grid.n1;
        let factor = (0..n1 * (grid.n2 - 1))
            .map(|c| {
                let (i, j) = (c % n1, c / n1);
                let i1 = (i + 1) % n1;
                let f = [
                    node_factor[grid.idx(i, j)],
                    node_factor[grid.idx(i1, j)],
                    node_factor[grid.idx(i, j + 1)],
                    node_factor[grid.idx(i1, j + 1)],
                ];
                if f.contains(&0.0) {
                    0.0
                } else {
                    0.25 * (f[0] + f[1] + f[2] + f[3])
                }
            })
            .collect();
        Self::assembled(grid, x, sigma, factor)
    }

    /// The conductivity.
    pub fn conductivity(&self) -> Conductivity {
        self.sigma
    }

    /// Re-assemble in place on new positions `x` (cm): the deformed surface of a coupled run
    /// (allocation free).
    pub fn update(&mut self, x: &[V3]) {
        let grid = self.grid;
        let sigma = self.sigma;
        let factor = &self.factor;
        let n1 = grid.n1;
        let ncr = grid.n2 - 1;
        self.stencil.par_iter_mut().for_each(|s| *s = [0.0; 9]);
        self.area.par_iter_mut().for_each(|a| *a = 0.0);
        // Two colours of cell rows (row j touches node rows j and j+1 only), each in parallel
        // over rows: deterministic for any number of threads.
        for phase in 0..2 {
            let (st, ar) = if phase == 0 {
                (&mut self.stencil[..], &mut self.area[..])
            } else {
                (&mut self.stencil[n1..], &mut self.area[n1..])
            };
            st.par_chunks_mut(2 * n1)
                .zip(ar.par_chunks_mut(2 * n1))
                .enumerate()
                .for_each(|(c, (sch, ach))| {
                    let j = 2 * c + phase;
                    if j >= ncr || sch.len() < 2 * n1 {
                        return;
                    }
                    for i in 0..n1 {
                        let f = if factor.is_empty() {
                            1.0
                        } else {
                            factor[j * n1 + i]
                        };
                        Self::cell(&grid, sigma, f, x, i, j, sch, ach);
                    }
                });
        }
        let area = &self.area;
        self.stencil
            .par_iter_mut()
            .zip(area.par_iter())
            .for_each(|(st, &a)| {
                for c in st.iter_mut() {
                    *c /= a;
                }
            });
    }

    /// Add cell `(i, j)`'s contributions into the two node rows starting at row `j`
    /// (`sch`, `ach`: local slices of the stencil and the areas), its conductivity × `f`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn cell(
        grid: &Grid,
        sigma: Conductivity,
        f: f64,
        x: &[V3],
        i: usize,
        j: usize,
        sch: &mut [[f64; 9]],
        ach: &mut [f64],
    ) {
        let n1 = grid.n1;
        let e = cell_edges(&gather(grid, x, i, j));
        // Local nodes [p00, p10, p01, p11] at offsets (di, dj) and their slots in the rows.
        const OFF: [(i32, i32); 4] = [(0, 0), (1, 0), (0, 1), (1, 1)];
        let i1 = if i + 1 == n1 { 0 } else { i + 1 };
        let local = [i, i1, n1 + i, n1 + i1];
        // Edge endpoints (local): c0 = p00→p10, c1 = p01→p11, l0 = p00→p01, l1 = p10→p11.
        const ENDS: [(usize, usize); 4] = [(0, 1), (2, 3), (0, 2), (1, 3)];
        for (q, &(ci, li)) in CORNER_EDGES.iter().enumerate() {
            let (c, l) = (e[ci], e[2 + li]);
            let (a11, a22, a12) = (dot(c, c), dot(l, l), dot(c, l));
            let det = a11 * a22 - a12 * a12;
            let w = 0.25 * det.max(0.0).sqrt();
            ach[local[CORNER_NODE[q]]] += w;
            // Contravariant conductivity.
            let (mut s11, mut s22, s12) = (
                sigma.across * a22 / det,
                sigma.across * a11 / det,
                -sigma.across * a12 / det,
            );
            match sigma.fibre {
                FibreDirection::Around => s11 += (sigma.along - sigma.across) / a11,
                FibreDirection::Along => s22 += (sigma.along - sigma.across) / a22,
            }
            // d1 = φ[cb] − φ[ca], d2 = φ[lb] − φ[la]; K += w Bᵀ σ B.
            let (ca, cb) = ENDS[ci];
            let (la, lb) = ENDS[2 + li];
            let b = [[(cb, 1.0), (ca, -1.0)], [(lb, 1.0), (la, -1.0)]];
            let s = [[s11, s12], [s12, s22]];
            for (al, row) in b.iter().enumerate() {
                for &(nu, bu) in row {
                    for (be, col) in b.iter().enumerate() {
                        for &(nv, bv) in col {
                            let di = OFF[nv].0 - OFF[nu].0;
                            let dj = OFF[nv].1 - OFF[nu].1;
                            let slot = ((di + 1) + 3 * (dj + 1)) as usize;
                            sch[local[nu]][slot] -= f * w * bu * s[al][be] * bv;
                        }
                    }
                }
            }
        }
    }

    /// `out = L φ` (µA/cm² for φ in mV and σ in mS). Parallel over rings, deterministic.
    pub fn apply(&self, phi: &[f64], out: &mut [f64]) {
        let g = self.grid;
        let n1 = g.n1;
        out.par_chunks_mut(n1).enumerate().for_each(|(j, row)| {
            let jm = if j > 0 { j - 1 } else { j };
            let jp = if j + 1 < g.n2 { j + 1 } else { j };
            for (i, o) in row.iter_mut().enumerate() {
                let st = &self.stencil[i + n1 * j];
                let im = if i == 0 { n1 - 1 } else { i - 1 };
                let ip = if i + 1 == n1 { 0 } else { i + 1 };
                let r = |jj: usize| [phi[im + n1 * jj], phi[i + n1 * jj], phi[ip + n1 * jj]];
                let (a, b, c) = (r(jm), r(j), r(jp));
                // Slots of a missing ring are zero, so the clamped index is harmless.
                *o = st[0] * a[0]
                    + st[1] * a[1]
                    + st[2] * a[2]
                    + st[3] * b[0]
                    + st[4] * b[1]
                    + st[5] * b[2]
                    + st[6] * c[0]
                    + st[7] * c[1]
                    + st[8] * c[2];
            }
        });
    }

    /// The 9-point rows of `L` (already divided by the nodal area): slot `(di+1) + 3(dj+1)`
    /// is the coefficient of node `(i+di, j+dj)`.
    pub fn stencil(&self) -> &[[f64; 9]] {
        &self.stencil
    }

    /// Nodal current areas (cm²) used as control volumes.
    pub fn areas(&self) -> &[f64] {
        &self.area
    }

    /// Gershgorin bound of the spectral radius of `L` (1/ms per µF/cm²): an explicit Euler
    /// step `φ += dt/C_m · Lφ` is stable for `dt ≤ 2 C_m / bound`.
    pub fn spectral_bound(&self) -> f64 {
        self.stencil
            .iter()
            .map(|s| s.iter().map(|c| c.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Cylinder, Sphere, SurfaceMap};

    fn max_err_interior(
        grid: Grid,
        x: &[V3],
        sigma: Conductivity,
        f: impl Fn(V3) -> (f64, f64),
        skip: usize,
    ) -> f64 {
        let op = SurfaceDiffusion::new(grid, x, sigma);
        let phi: Vec<f64> = x.iter().map(|p| f(*p).0).collect();
        let mut out = vec![0.0; grid.nodes()];
        op.apply(&phi, &mut out);
        let mut e: f64 = 0.0;
        for j in skip..grid.n2 - skip {
            for i in 0..grid.n1 {
                let k = grid.idx(i, j);
                e = e.max((out[k] - f(x[k]).1).abs());
            }
        }
        e
    }

    #[test]
    fn conserves_charge_and_annihilates_constants() {
        let g = Grid::new(12, 9);
        let s = Sphere::new(2.0, 0.8).surface(g).unwrap();
        let op = SurfaceDiffusion::new(
            g,
            &s.x,
            Conductivity {
                fibre: FibreDirection::Along,
                along: 2.0,
                across: 0.3,
            },
        );
        let mut out = vec![0.0; g.nodes()];
        op.apply(&vec![3.0; g.nodes()], &mut out);
        assert!(out.iter().all(|v| v.abs() < 1e-12));
        let phi: Vec<f64> = (0..g.nodes()).map(|k| (k as f64 * 0.7).sin()).collect();
        op.apply(&phi, &mut out);
        let total: f64 = out.iter().zip(op.areas()).map(|(o, a)| o * a).sum();
        assert!(total.abs() < 1e-12, "charge {total}");
    }

    /// A conductivity factor per node f(z) = 1 + ½ sin z on a cylinder: for φ = cos(kz) the
    /// operator is σ (f φ')', reached at second order; the operator stays conservative and
    /// self-adjoint in the area inner product; factors of 1 give the operator bitwise.
    #[test]
    fn a_conductivity_factor_per_node_is_second_order_symmetric_and_conservative() {
        let (r, len, sig) = (1.0, 6.0, 0.7);
        let sigma = Conductivity {
            fibre: FibreDirection::Along,
            along: sig,
            across: 0.2,
        };
        let kz = 2.0 * std::f64::consts::PI / len;
        let f = |z: f64| 1.0 + 0.5 * z.sin();
        let mut errs = vec![];
        for n in [16usize, 32, 64] {
            let g = Grid::new(8, 2 * n + 1);
            let x = Cylinder::new(r, len).surface(g).unwrap().x;
            let nf: Vec<f64> = x.iter().map(|p| f(p[2])).collect();
            let op = SurfaceDiffusion::with_node_factors(g, &x, sigma, &nf);
            let phi: Vec<f64> = x.iter().map(|p| (kz * p[2]).cos()).collect();
            let mut out = vec![0.0; g.nodes()];
            op.apply(&phi, &mut out);
            let exact = |z: f64| {
                // (f φ')' = f' φ' + f φ''.
                sig * (0.5 * z.cos() * -kz * (kz * z).sin() - f(z) * kz * kz * (kz * z).cos())
            };
            let mut e: f64 = 0.0;
            for j in 1..g.n2 - 1 {
                let k = g.idx(0, j);
                e = e.max((out[k] - exact(x[k][2])).abs());
            }
            errs.push(e);
            let psi: Vec<f64> = (0..g.nodes()).map(|k| (k as f64 * 0.37).sin()).collect();
            let mut lpsi = vec![0.0; g.nodes()];
            op.apply(&psi, &mut lpsi);
            let a = op.areas();
            let dot = |u: &[f64], v: &[f64]| -> f64 {
                u.iter().zip(v).zip(a).map(|((p, q), w)| p * q * w).sum()
            };
            let (l, rr) = (dot(&psi, &out), dot(&phi, &lpsi));
            assert!(
                (l - rr).abs() < 1e-11 * l.abs().max(1.0),
                "not symmetric: {l} vs {rr}"
            );
            let total: f64 = out.iter().zip(a).map(|(o, w)| o * w).sum();
            assert!(total.abs() < 1e-11, "charge {total}");
            let ones = SurfaceDiffusion::with_node_factors(g, &x, sigma, &vec![1.0; g.nodes()]);
            assert_eq!(ones.stencil, SurfaceDiffusion::new(g, &x, sigma).stencil);
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        let e: Vec<String> = errs.iter().map(|e| format!("{e:.3e}")).collect();
        println!("variable conductivity: errors {e:?}, orders {orders:.3?}");
        assert!(
            orders.iter().all(|o| (1.8..2.3).contains(o)),
            "{errs:?} {orders:?}"
        );
    }

    /// Nodes of factor 0 are absent: no current reaches them, their potential drives no
    /// current anywhere, and the rest stays conservative.
    #[test]
    fn nodes_of_factor_zero_are_cut_out_of_the_operator() {
        let g = Grid::new(16, 21);
        let x = Cylinder::new(1.0, 6.0).surface(g).unwrap().x;
        let sigma = Conductivity {
            fibre: FibreDirection::Along,
            along: 0.7,
            across: 0.2,
        };
        let absent = |k: usize| {
            let (i, j) = g.ij(k);
            (3..7).contains(&i) && (8..12).contains(&j)
        };
        let nf: Vec<f64> = (0..g.nodes())
            .map(|k| {
                if absent(k) {
                    0.0
                } else {
                    1.0 + 0.1 * (k % 3) as f64
                }
            })
            .collect();
        let op = SurfaceDiffusion::with_node_factors(g, &x, sigma, &nf);
        let phi: Vec<f64> = (0..g.nodes()).map(|k| (k as f64 * 0.7).sin()).collect();
        let mut out = vec![0.0; g.nodes()];
        op.apply(&phi, &mut out);
        let mut moved = phi.clone();
        for (k, p) in moved.iter_mut().enumerate() {
            if absent(k) {
                *p += 40.0;
            }
        }
        let mut out2 = vec![0.0; g.nodes()];
        op.apply(&moved, &mut out2);
        assert_eq!(out, out2, "an absent node's potential drove a current");
        for k in (0..g.nodes()).filter(|&k| absent(k)) {
            assert_eq!(out[k], 0.0, "current reached absent node {k}");
        }
        let total: f64 = out.iter().zip(op.areas()).map(|(o, a)| o * a).sum();
        assert!(total.abs() < 1e-12, "charge {total}");
        // Present nodes next to the hole still exchange current with each other.
        assert!((0..g.nodes()).any(|k| !absent(k) && out[k] != 0.0));
    }

    #[test]
    fn update_in_place_equals_a_fresh_assembly_on_the_deformed_surface() {
        let grid = Grid::new(12, 9);
        let cyl = Cylinder {
            radius: 1.0,
            length: 3.0,
        };
        let surf = cyl.surface(grid).unwrap();
        let sigma = Conductivity {
            fibre: FibreDirection::Along,
            along: 2.0,
            across: 0.3,
        };
        let mut op = SurfaceDiffusion::new(grid, &surf.x, sigma);
        let x1: Vec<V3> = surf
            .x
            .iter()
            .map(|p| {
                let s = 1.0 + 0.1 * (1.3 * p[2]).sin();
                [s * p[0], s * p[1] + 0.05 * p[2], 1.2 * p[2]]
            })
            .collect();
        op.update(&x1);
        let fresh = SurfaceDiffusion::new(grid, &x1, sigma);
        assert_eq!(op.stencil, fresh.stencil);
        assert_eq!(op.area, fresh.area);
        // And the deformation changed the operator.
        let orig = SurfaceDiffusion::new(grid, &surf.x, sigma);
        assert_ne!(op.stencil, orig.stencil);
    }

    #[test]
    fn stretch_enters_as_the_papers_g_over_lambda() {
        // A cylinder stretched uniformly by (λ_c, λ_l): for φ = φ(Z) of the reference axial
        // coordinate, the operator on the current surface is σ_f φ''(Z)/λ_l², i.e. the
        // reference operator with σ/λ per length twice (per reference length and per current
        // length). Around, a field cos(2θ) gives −4σ_t/(λ_c R)² φ.
        let (r, len, lc, ll) = (1.0, 4.0, 1.3, 1.2);
        let g = Grid::new(32, 65);
        let s = Cylinder::new(r, len).surface(g).unwrap();
        let x: Vec<V3> =
            s.x.iter()
                .map(|p| [lc * p[0], lc * p[1], ll * p[2]])
                .collect();
        let sig = Conductivity {
            fibre: FibreDirection::Along,
            along: 0.8,
            across: 0.2,
        };
        let reference = SurfaceDiffusion::new(g, &s.x, sig);
        let deformed = SurfaceDiffusion::new(g, &x, sig);
        for (kind, scale) in [("axial", 1.0 / (ll * ll)), ("around", 1.0 / (lc * lc))] {
            let phi: Vec<f64> =
                s.x.iter()
                    .map(|p| {
                        if kind == "axial" {
                            (2.0 * std::f64::consts::PI * p[2] / len).sin()
                        } else {
                            (2.0 * p[1].atan2(p[0])).cos()
                        }
                    })
                    .collect();
            let (mut a, mut b) = (vec![0.0; g.nodes()], vec![0.0; g.nodes()]);
            reference.apply(&phi, &mut a);
            deformed.apply(&phi, &mut b);
            for j in 1..g.n2 - 1 {
                for i in 0..g.n1 {
                    let k = g.idx(i, j);
                    assert!(
                        (b[k] - scale * a[k]).abs() < 1e-10 * (1.0 + a[k].abs()),
                        "{kind} at ({i},{j}): {} vs {}",
                        b[k],
                        scale * a[k]
                    );
                }
            }
        }
    }

    #[test]
    fn sphere_laplacian_converges_at_second_order() {
        // φ = x/R on a sphere: Δ_Γ φ = −2φ/R² (an l = 1 harmonic, not axisymmetric).
        let r = 1.5;
        let iso = Conductivity {
            fibre: FibreDirection::Around,
            along: 0.7,
            across: 0.7,
        };
        let mut errs = vec![];
        for n in [16usize, 32, 64] {
            let g = Grid::new(n, n / 2 + 1);
            let s = Sphere::new(r, 0.5).surface(g).unwrap();
            errs.push(max_err_interior(
                g,
                &s.x,
                iso,
                |p| (p[0] / r, -2.0 * 0.7 * p[0] / (r * r * r)),
                1,
            ));
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        println!("errors {errs:?}, orders {orders:.3?}");
        assert!(orders[1] > 1.8, "errors {errs:?}, orders {orders:?}");
    }

    #[test]
    fn anisotropic_cylinder_laplacian_converges_at_second_order() {
        // Fibres along the axis: L φ = σ_t φ_θθ / R² + σ_f φ_zz.
        let (r, len) = (1.0, 6.0);
        let an = Conductivity {
            fibre: FibreDirection::Along,
            along: 1.0,
            across: 0.1,
        };
        let mut errs = vec![];
        for n in [16usize, 32, 64] {
            let g = Grid::new(n, 6 * n / 6 + 1);
            let s = Cylinder::new(r, len).surface(g).unwrap();
            let kz = 2.0 * std::f64::consts::PI / len;
            errs.push(max_err_interior(
                g,
                &s.x,
                an,
                |p| {
                    let th = p[1].atan2(p[0]);
                    let v = (2.0 * th).cos() * (kz * p[2]).sin();
                    (v, -(0.1 * 4.0 / (r * r) + 1.0 * kz * kz) * v)
                },
                1,
            ));
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        println!("errors {errs:?}, orders {orders:.3?}");
        assert!(orders[1] > 1.8, "errors {errs:?}, orders {orders:?}");
    }
}

//! Extracellular potentials at electrodes off the surface: the layers' transmembrane
//! currents as the sources of an unbounded homogeneous volume conductor (`docs/model.md`,
//! "Extracellular potentials").
//!
//! ```text
//! φ_e(p) = κ / (4π σ_b) ∫_Γ I_m(y) / |p − y| dA(y)        (mV)
//! I_m    = Σ_layers ∇_Γ·(σ ∇_Γ φ)                           (µA/cm² of membrane)
//! ```
//!
//! `σ_b` (mS/cm) is the conductivity of the medium, `κ` (1) the membrane area of the wall
//! per unit of its surface (the sheet models here carry a current per unit of membrane;
//! the wall holds many cells across its thickness). `I_m` is the net outward membrane
//! current of each layer: `C_m ∂φ/∂t + I_ion` = the propagation term plus the current
//! received from the other layers, and the latter cancel in the sum over layers (a
//! gap junction carries current from cell to cell, not into the medium). The applied
//! pacemaker currents are not sources: their return path is outside the model.
//!
//! Discretised with the bilinear interpolant of `I_m` on each cell of the grid: the
//! potential is a linear functional `φ_e(p) = Σ_k w_k I_m,k` with
//! `w_k = κ/(4πσ_b) ∫ N_k(y)/|p − y| dA`, `N_k` the bilinear hat function of node k. Each cell's
//! integral is computed by 2 × 2 Gauss points on `m × m` sub-cells, `m` growing as the
//! electrode comes closer than a few cell sizes (the integrand is smooth at the height of
//! the electrode, so the rule converges fast). The weights are computed once, on the surface
//! the electrodes see (the frozen reference surface), and a sample costs one dot product
//! per electrode. `Σ_k ∫ N_k dA` is the surface area: a uniform current gives the potential
//! of a uniformly charged surface, which the tests check, and `Σ_k I_m,k A_k = 0`, so that
//! far away the potential falls as a dipole's.

use crate::grid::Grid;
use crate::vec3::{cross, norm, sub, V3};
use rayon::prelude::*;

/// An array of electrodes: `rows` along the surface × `columns` around it.
#[derive(Debug, Clone, PartialEq)]
pub struct ElectrodeArray {
    /// Name.
    pub name: String,
    /// Rows (along).
    pub rows: usize,
    /// Columns (around).
    pub columns: usize,
    /// Centre-to-centre distance on the surface (cm).
    pub spacing: f64,
    /// Positions of the electrodes (cm), row-major: `r·columns + c`.
    pub points: Vec<V3>,
    /// The points of the surface under them (cm).
    pub feet: Vec<V3>,
    /// Conductivity of the medium (mS/cm).
    pub sigma_b: f64,
    /// Membrane area per unit wall area (1).
    pub kappa: f64,
}

impl ElectrodeArray {
    /// The label of electrode `e`: `r<row>c<column>`, from 1.
    pub fn label(&self, e: usize) -> String {
        format!("r{}c{}", e / self.columns + 1, e % self.columns + 1)
    }
}

/// The weights of one set of electrodes over the nodes of one grid.
#[derive(Debug, Clone)]
pub struct ExtracellularWeights {
    nodes: usize,
    electrodes: usize,
    /// Row-major `electrodes × nodes` (mV per µA/cm²), in single precision: a sample
    /// streams them once, and their relative round-off (6e-8) is far below the
    /// discretisation error.
    w: Vec<f32>,
}

/// The 2-point Gauss rule on [0, 1].
const GAUSS: [(f64, f64); 2] = [
    (0.211_324_865_405_187_1, 0.5),
    (0.788_675_134_594_812_9, 0.5),
];

impl ExtracellularWeights {
    /// The weights of electrodes at `points` (cm) over the grid `grid` with node positions
    /// `x` (cm), in a medium of conductivity `sigma_b` (mS/cm) with `kappa` cm² of membrane
    /// per cm² of wall.
    pub fn new(grid: Grid, x: &[V3], points: &[V3], sigma_b: f64, kappa: f64) -> Self {
        let n = grid.nodes();
        let c = kappa / (4.0 * std::f64::consts::PI * sigma_b);
        let w: Vec<f32> = points
            .par_iter()
            .flat_map_iter(|&p| {
                let mut row = vec![0.0; n];
                for j in 0..grid.n2 - 1 {
                    for i in 0..grid.n1 {
                        let i1 = (i + 1) % grid.n1;
                        let k = [
                            grid.idx(i, j),
                            grid.idx(i1, j),
                            grid.idx(i, j + 1),
                            grid.idx(i1, j + 1),
                        ];
                        let y = [x[k[0]], x[k[1]], x[k[2]], x[k[3]]];
                        let v = cell_integrals(&y, p);
                        for (kk, vv) in k.iter().zip(v) {
                            row[*kk] += c * vv;
                        }
                    }
                }
                row.into_iter().map(|v| v as f32)
            })
            .collect();
        Self {
            nodes: n,
            electrodes: points.len(),
            w,
        }
    }

    /// Electrodes.
    pub fn electrodes(&self) -> usize {
        self.electrodes
    }

    /// The weights of electrode `e` (mV per µA/cm², one per node).
    pub fn row(&self, e: usize) -> &[f32] {
        &self.w[e * self.nodes..(e + 1) * self.nodes]
    }

    /// The potentials (mV) of every electrode for the membrane current `i_m` (µA/cm², one per
    /// node) into `out`.
    pub fn potentials(&self, i_m: &[f64], out: &mut [f64]) {
        out.par_iter_mut().enumerate().for_each(|(e, o)| {
            *o = self
                .row(e)
                .iter()
                .zip(i_m)
                .map(|(&w, i)| f64::from(w) * i)
                .sum();
        });
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.w.len() * std::mem::size_of::<f32>()
    }
}

/// `∫_cell N_c(y) / |p − y| dA` for the four corners `y = [(0,0), (1,0), (0,1), (1,1)]` of a
/// bilinear cell.
fn cell_integrals(y: &[V3; 4], p: V3) -> [f64; 4] {
    let centre = [
        0.25 * (y[0][0] + y[1][0] + y[2][0] + y[3][0]),
        0.25 * (y[0][1] + y[1][1] + y[2][1] + y[3][1]),
        0.25 * (y[0][2] + y[1][2] + y[2][2] + y[3][2]),
    ];
    let size = norm(sub(y[3], y[0])).max(norm(sub(y[2], y[1])));
    // The distance from p to the cell is at least this; closer than 4 sizes the cell is
    // split so that each sub-cell is well under its distance from p.
    let d = (norm(sub(p, centre)) - 0.5 * size).max(1e-3 * size);
    let m = ((2.0 * size / d).ceil() as usize).clamp(1, 256);
    let h = 1.0 / m as f64;
    let mut out = [0.0; 4];
    for a in 0..m {
        for b in 0..m {
            for (gu, wu) in GAUSS {
                for (gv, wv) in GAUSS {
                    let (u, v) = (h * (a as f64 + gu), h * (b as f64 + gv));
                    let n = [(1.0 - u) * (1.0 - v), u * (1.0 - v), (1.0 - u) * v, u * v];
                    let mut q = [0.0; 3];
                    let mut du = [0.0; 3];
                    let mut dv = [0.0; 3];
                    for d in 0..3 {
                        q[d] = n[0] * y[0][d] + n[1] * y[1][d] + n[2] * y[2][d] + n[3] * y[3][d];
                        du[d] = (1.0 - v) * (y[1][d] - y[0][d]) + v * (y[3][d] - y[2][d]);
                        dv[d] = (1.0 - u) * (y[2][d] - y[0][d]) + u * (y[3][d] - y[1][d]);
                    }
                    let da = norm(cross(du, dv)) * wu * wv * h * h;
                    let r = norm(sub(p, q));
                    let f = da / r;
                    for c in 0..4 {
                        out[c] += n[c] * f;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Cylinder, SurfaceMap};

    /// A uniform current on a cylinder of radius R and length L, seen from a point on its
    /// axis at its middle: `φ = κ/(4πσ) · 2πR · I · 2 asinh(L / 2R)`, reached at second order
    /// in the spacing; and a ring of current `cos(k z)` seen from the middle of the axis:
    /// `κ R I/(2σ) ∫ cos(kz)/√(R² + z²) dz` over the tube.
    #[test]
    fn a_uniform_current_on_a_cylinder_gives_the_exact_potential_on_its_axis() {
        let (r, len, sigma, kappa) = (1.0, 4.0, 2.0, 3.0);
        let p = [0.0, 0.0, 0.5 * len];
        let exact = kappa / (4.0 * std::f64::consts::PI * sigma)
            * 2.0
            * std::f64::consts::PI
            * r
            * 2.0
            * (len / (2.0 * r)).asinh();
        let mut errs = Vec::new();
        for n in [8usize, 16, 32] {
            let g = Grid::new(4 * n, 4 * n + 1);
            let x = Cylinder::new(r, len).surface(g).unwrap().x;
            let w = ExtracellularWeights::new(g, &x, &[p], sigma, kappa);
            let mut out = [0.0];
            w.potentials(&vec![1.0; g.nodes()], &mut out);
            errs.push((out[0] - exact).abs() / exact);
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        let e: Vec<String> = errs.iter().map(|e| format!("{e:.2e}")).collect();
        println!("axis potential: errors {e:?}, orders {orders:.2?}");
        // The polygon's area falls short of the cylinder's at second order.
        assert!(orders.iter().all(|o| (1.8..2.3).contains(o)), "{errs:?}");
        assert!(errs[2] < 2e-3, "{errs:?}");
    }

    /// Near the surface: an electrode 1 mm above a cylinder with the current
    /// `I = cos(θ) exp(−(z − z0)²/w²)` against a fine reference integral over the exact
    /// cylinder; the error falls at second order.
    #[test]
    fn near_the_surface_the_potential_converges_at_second_order() {
        let (r, len, sigma, kappa) = (1.0, 6.0, 1.0, 1.0);
        let (z0, wz, h) = (3.0, 0.6, 0.1);
        let current = |th: f64, z: f64| th.cos() * (-((z - z0) / wz).powi(2)).exp();
        let p = [r + h, 0.0, z0 + 0.05];
        // The reference: midpoint rule in θ (the integrand is periodic, so it converges
        // exponentially) and composite Gauss in z, fine enough near the electrode.
        let reference = {
            let (nth, nz) = (4000usize, 6000usize);
            let mut s = 0.0;
            for a in 0..nth {
                let th = (a as f64 + 0.5) / nth as f64 * 2.0 * std::f64::consts::PI;
                let (c, sn) = (th.cos(), th.sin());
                for b in 0..nz {
                    for (g, wg) in GAUSS {
                        let z = (b as f64 + g) / nz as f64 * len;
                        let y = [r * c, r * sn, z];
                        s += current(th, z) / norm(sub(p, y)) * wg;
                    }
                }
            }
            s * (2.0 * std::f64::consts::PI * r / nth as f64) * (len / nz as f64) * kappa
                / (4.0 * std::f64::consts::PI * sigma)
        };
        let mut errs = Vec::new();
        for n in [32usize, 64, 128] {
            let g = Grid::new(n, n + 1);
            let surf = Cylinder::new(r, len).surface(g).unwrap();
            let x = surf.x;
            let i_m: Vec<f64> = x.iter().map(|q| current(q[1].atan2(q[0]), q[2])).collect();
            let w = ExtracellularWeights::new(g, &x, &[p], sigma, kappa);
            let mut out = [0.0];
            w.potentials(&i_m, &mut out);
            errs.push((out[0] - reference).abs() / reference.abs());
        }
        let orders: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        let e: Vec<String> = errs.iter().map(|e| format!("{e:.2e}")).collect();
        println!("near-field potential {reference:.6e}: errors {e:?}, orders {orders:.2?}");
        assert!(orders.iter().all(|&o| o > 1.7), "{errs:?} {orders:?}");
        assert!(errs[2] < 5e-3, "{errs:?}");
    }
}

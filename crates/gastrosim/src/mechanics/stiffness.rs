//! The tangent stiffness of the membrane at a state and its spectrum: the analysis behind
//! the well-posedness of a contracting membrane.
//!
//! `K = −∂f/∂x` on the admissible degrees of freedom (every direction of a free node, the
//! end axis of a sliding ring node; clamped nodes have none), by central differences of the
//! nodal forces that the caller evaluates (so that the active forces may be frozen or follow
//! the stretch). The spectrum is that of the linearised undamped dynamics,
//! `K u = ω² M u` with the lumped masses `M`: the eigenvalues of the symmetric part of
//! `M^{−1/2} K M^{−1/2}` (dense, by `faer`). A negative `ω²` is a static instability (the
//! mode grows as `e^{√(−ω²) t}` until the viscosity or the nonlinearity stops it); `ω² ≈ 0`
//! is a mechanism. The antisymmetric part (non-zero only for a non-conservative load) is
//! reported as a norm.

use super::{Membrane, MembraneStepper};
use crate::grid::Grid;
use crate::vec3::{dot, V3};

/// One admissible degree of freedom: a node and the unit direction it may move along.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dof {
    /// Node index.
    pub node: usize,
    /// Unit direction.
    pub dir: V3,
}

/// The admissible degrees of freedom of `mem`, node by node.
pub fn dofs(mem: &Membrane) -> Vec<Dof> {
    let mut out = Vec::new();
    for node in 0..mem.grid.nodes() {
        if mem.is_fixed(node) {
            continue;
        }
        for d in 0..3 {
            let mut e = [0.0; 3];
            e[d] = 1.0;
            let c = mem.constrain(node, e);
            if c == e {
                out.push(Dof { node, dir: e });
            }
        }
        if mem.is_constrained(node) {
            let axis = mem.constrain(node, [1.0, 1.0, 1.0]);
            let n = dot(axis, axis).sqrt();
            if n > 0.0 {
                out.push(Dof {
                    node,
                    dir: axis.map(|a| a / n),
                });
            }
        }
    }
    out
}

/// The lowest modes of the membrane at a state.
#[derive(Debug, Clone)]
pub struct Spectrum {
    /// The degrees of freedom the modes live on.
    pub dofs: Vec<Dof>,
    /// The squared angular frequencies ω² (1/ms²), ascending; only the lowest requested.
    pub omega2: Vec<f64>,
    /// The mode shapes: nodal displacements (unit M-norm) per requested eigenvalue.
    pub modes: Vec<Vec<V3>>,
    /// `‖K − Kᵀ‖_F / ‖K‖_F` of the finite-difference stiffness (0 for a conservative load).
    pub asymmetry: f64,
}

/// The spectrum of `K = −∂f/∂x` at `x` in the mass metric of `mem`, with the forces
/// `force(x, out)` (constrained nodal forces, mN) differentiated by central differences of
/// step `h` (cm); the lowest `count` eigenpairs.
pub fn spectrum(
    mem: &Membrane,
    x: &[V3],
    h: f64,
    count: usize,
    mut force: impl FnMut(&[V3], &mut [V3]),
) -> Result<Spectrum, faer::linalg::evd::EvdError> {
    let dofs = dofs(mem);
    let n = dofs.len();
    let mut k = faer::Mat::<f64>::zeros(n, n);
    let (mut xp, mut fp, mut fm) = (x.to_vec(), vec![[0.0; 3]; x.len()], vec![[0.0; 3]; x.len()]);
    for (c, d) in dofs.iter().enumerate() {
        let x0 = xp[d.node];
        xp[d.node] = crate::vec3::axpy(x0, h, d.dir);
        force(&xp, &mut fp);
        xp[d.node] = crate::vec3::axpy(x0, -h, d.dir);
        force(&xp, &mut fm);
        xp[d.node] = x0;
        for (r, e) in dofs.iter().enumerate() {
            let df = dot(crate::vec3::sub(fp[e.node], fm[e.node]), e.dir);
            k[(r, c)] = -df / (2.0 * h);
        }
    }
    let (mut num, mut den) = (0.0, 0.0);
    for r in 0..n {
        for c in 0..n {
            num += (k[(r, c)] - k[(c, r)]).powi(2);
            den += k[(r, c)].powi(2);
        }
    }
    let asymmetry = if den > 0.0 { (num / den).sqrt() } else { 0.0 };
    // The symmetric part in the mass metric.
    let inv_sqrt_m: Vec<f64> = dofs.iter().map(|d| 1.0 / mem.mass[d.node].sqrt()).collect();
    let a = faer::Mat::<f64>::from_fn(n, n, |r, c| {
        0.5 * (k[(r, c)] + k[(c, r)]) * inv_sqrt_m[r] * inv_sqrt_m[c]
    });
    let evd = a.self_adjoint_eigen(faer::Side::Lower)?;
    let (s, u) = (evd.S(), evd.U());
    let m = count.min(n);
    let omega2: Vec<f64> = (0..m).map(|i| s[i]).collect();
    let modes = (0..m)
        .map(|i| {
            let mut v = vec![[0.0; 3]; x.len()];
            for (r, d) in dofs.iter().enumerate() {
                let a = u[(r, i)] * inv_sqrt_m[r];
                v[d.node] = crate::vec3::axpy(v[d.node], a, d.dir);
            }
            v
        })
        .collect();
    Ok(Spectrum {
        dofs,
        omega2,
        modes,
        asymmetry,
    })
}

/// Relax `s` (in [`super::Mode::Relax`]) under the active forces `ta` from its current
/// positions, at rest, to the equilibrium residual `tol`: `Some(steps)` at equilibrium,
/// `None` when it collapses (some λ_c below 0.5, checked every 500 steps), fails, or does not
/// settle within `max_steps`. The step of a load continuation.
pub fn settle(s: &mut MembraneStepper, ta: &[[f64; 2]], tol: f64, max_steps: u64) -> Option<u64> {
    s.set_active(ta);
    let x = s.positions().to_vec();
    s.place(&x, 0.0);
    for k in 1..=max_steps {
        s.step().ok()?;
        if k % 10 == 0 && s.update_residual() < tol {
            return Some(k);
        }
        if k % 500 == 0 && s.node_fields().lambda_c.iter().any(|&l| l < 0.5) {
            return None;
        }
    }
    None
}

/// How a mode varies between neighbouring nodes: the correlation
/// `Σ u_k·u_neighbour / Σ |u_k|²` around and along the grid. Near −1 a mode alternates from
/// node to node (a zig-zag), near +1 it is smooth.
pub fn neighbour_correlation(grid: Grid, mode: &[V3]) -> [f64; 2] {
    let (mut around, mut along, mut norm_a, mut norm_l) = (0.0, 0.0, 0.0, 0.0);
    for j in 0..grid.n2 {
        for i in 0..grid.n1 {
            let k = grid.idx(i, j);
            let u = mode[k];
            let uu = dot(u, u);
            around += dot(u, mode[grid.idx(i + 1, j)]);
            norm_a += uu;
            if j + 1 < grid.n2 {
                along += dot(u, mode[grid.idx(i, j + 1)]);
                norm_l += uu;
            }
        }
    }
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    [ratio(around, norm_a), ratio(along, norm_l)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanics::{MembraneStepper, Workspace};

    fn spectrum_of(sim: &MembraneStepper, count: usize) -> Spectrum {
        let mem = sim.membrane();
        let mut ws = Workspace::new(mem.grid);
        spectrum(mem, sim.positions(), 1e-6, count, |x, f| {
            mem.forces(x, None, None, sim.time(), &mut ws);
            f.copy_from_slice(&ws.force);
        })
        .unwrap()
    }

    /// An unloaded membrane is nearly a mechanism (no bending term: its softest modes are
    /// nearly inextensional). Inflated, the tension stiffens every mode: the spectrum is
    /// positive and well above the unloaded one, the stiffness symmetric (a conservative
    /// load), the modes M-orthonormal and the lowest one smooth.
    #[test]
    fn an_inflated_tube_is_stable_and_an_unloaded_one_has_mechanisms() {
        let o = [
            "grid.around=12",
            "grid.along=19",
            "material.law=neo-hookean",
        ];
        let more = ["material.wrinkling=none", "pressure.p_kPa=0.03"];
        let o: Vec<&str> = o.into_iter().chain(more).collect();
        let scn = crate::verify::fixtures::scenario(crate::verify::fixtures::TUBE, &o).unwrap();
        let (_, _, rest) = crate::run::setup(&scn).unwrap();
        let at_rest = spectrum_of(&rest, 3);
        let top = spectrum_of(&rest, usize::MAX);
        let largest = *top.omega2.last().unwrap();
        assert!(
            at_rest.omega2[0].abs() < 1e-4 * largest,
            "{:?} vs {largest}",
            at_rest.omega2
        );
        let inflated = crate::verify::fixtures::relax(&scn).unwrap();
        let s = spectrum_of(&inflated, 4);
        let g = inflated.membrane().grid;
        assert_eq!(s.dofs.len(), 3 * g.n1 * (g.n2 - 2));
        assert!(s.asymmetry < 1e-5, "asymmetry {}", s.asymmetry);
        println!(
            "lowest ω² at rest {:?}, inflated {:?}, largest {largest}",
            at_rest.omega2, s.omega2
        );
        assert!(
            s.omega2[0] > 10.0 * at_rest.omega2[0].abs(),
            "{:?}",
            s.omega2
        );
        assert!(s.omega2.windows(2).all(|w| w[0] <= w[1]));
        let mass = &inflated.membrane().mass;
        let dotm = |a: &[V3], b: &[V3]| {
            (0..g.nodes())
                .map(|k| mass[k] * dot(a[k], b[k]))
                .sum::<f64>()
        };
        assert!((dotm(&s.modes[0], &s.modes[0]) - 1.0).abs() < 1e-9);
        assert!(dotm(&s.modes[0], &s.modes[1]).abs() < 1e-9);
        let c = neighbour_correlation(g, &s.modes[0]);
        assert!(c[0] > 0.0 && c[1] > 0.0, "{c:?}");
    }
}

//! Helpers shared by the verification tests.
#![allow(dead_code)]

use gastrosim::geometry::ReferenceSurface;
use gastrosim::scenario::Scenario;
use gastrosim::simulation::Simulation;

/// A cylinder scenario (paper law unless overridden) with the given overrides.
pub fn cylinder(overrides: &[&str]) -> Scenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(gastrosim::verify::TUBE, Some("test"), &o).expect("valid test scenario")
}

/// Relax a scenario to equilibrium (panics if it does not converge).
pub fn relax(scn: &Scenario) -> (ReferenceSurface, Simulation) {
    let sim = gastrosim::verify::relax(scn).expect("relaxation");
    (scn.reference_surface().expect("surface"), sim)
}

/// Ring `j` means: radius (distance from the z axis), λ_c, λ_l, t_c, t_l, T_c, T_l.
pub fn ring_means(sim: &Simulation, j: usize) -> [f64; 7] {
    let g = sim.membrane.grid;
    let nf = sim.membrane.node_fields(&sim.x, None);
    let mut m = [0.0; 7];
    for i in 0..g.n1 {
        let k = g.idx(i, j);
        let p = sim.x[k];
        let vals = [
            (p[0] * p[0] + p[1] * p[1]).sqrt(),
            nf.lambda_c[k],
            nf.lambda_l[k],
            nf.t_cur_c[k],
            nf.t_cur_l[k],
            nf.t_nom_c[k],
            nf.t_nom_l[k],
        ];
        for (a, v) in m.iter_mut().zip(vals) {
            *a += v / g.n1 as f64;
        }
    }
    m
}

/// Solve f(x) = 0 by Newton with numerical derivative (2 unknowns).
pub fn newton2(f: impl Fn([f64; 2]) -> [f64; 2], mut x: [f64; 2]) -> [f64; 2] {
    for _ in 0..100 {
        let r = f(x);
        let h = 1e-7;
        let mut jac = [[0.0; 2]; 2];
        for c in 0..2 {
            let mut xp = x;
            xp[c] += h;
            let rp = f(xp);
            for row in 0..2 {
                jac[row][c] = (rp[row] - r[row]) / h;
            }
        }
        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
        let dx0 = (r[0] * jac[1][1] - r[1] * jac[0][1]) / det;
        let dx1 = (jac[0][0] * r[1] - jac[1][0] * r[0]) / det;
        x = [x[0] - dx0, x[1] - dx1];
        if dx0.abs() + dx1.abs() < 1e-14 {
            break;
        }
    }
    x
}

/// Observed order from errors at successive refinements by 2.
pub fn orders(errors: &[f64]) -> Vec<f64> {
    errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

#[allow(unused_imports)]
pub use gastrosim::verify::closed_tube_state;

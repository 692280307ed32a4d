//! Quick cases of the membrane mechanics.

use super::fixtures::{closed_tube_state, law_of, relax, ring_stretch, scenario, TUBE};
use super::Check;
use crate::geometry::{Cylinder, Sphere, SurfaceMap};
use crate::grid::Grid;
use crate::mechanics::{
    EndCondition, ForceLength, Law, Membrane, MembraneStepper, Miftahof, Pressure, PressureLaw,
    Workspace,
};
use crate::scenario::Scenario;
use crate::vec3::V3;

pub(super) fn cylinder_volume(case: &str) -> Result<Vec<Check>, String> {
    let (r, l) = (1.0, 4.0);
    let exact = std::f64::consts::PI * r * r * l;
    let mut errs = Vec::new();
    for n in [16, 32] {
        let g = Grid::new(n, n / 2 + 1);
        let s = Cylinder::new(r, l).surface(g).map_err(|e| e.to_string())?;
        let v = crate::surface::enclosed_volume_grad(g, &s.x, crate::surface::centroid(&s.x))
            .0
            .abs();
        errs.push((v - exact).abs() / exact);
    }
    Ok(vec![Check::abs(
        case,
        "observed order of the volume error (n = 16 → 32)",
        2.0,
        (errs[0] / errs[1]).log2(),
        0.05,
    )])
}

/// A perturbed sphere zone (10 × 7, R = 3 cm, openings of 1.2 cm, positions perturbed by
/// the relative amplitude `amp`) with its membrane and the forces there: the problem of the
/// force-gradient checks.
pub(crate) struct PerturbedSphere {
    /// The operator.
    pub mem: Membrane,
    /// The perturbed positions.
    pub x: Vec<V3>,
    /// The forces at `x`.
    pub ws: Workspace,
    /// Active forces per node (mN/cm), if any.
    pub active: Option<Vec<[f64; 2]>>,
}

impl PerturbedSphere {
    pub(crate) fn new(law: Law, pressure: PressureLaw, ends: EndCondition, amp: f64) -> Self {
        Self::with_active(law, pressure, ends, amp, false, ForceLength::OFF)
    }

    /// The same with active forces varying from node to node (0–8 mN/cm in each direction)
    /// under the force–length relation `fl`, when `active` is true.
    pub(crate) fn with_active(
        law: Law,
        pressure: PressureLaw,
        ends: EndCondition,
        amp: f64,
        active: bool,
        fl: ForceLength,
    ) -> Self {
        let g = Grid::new(10, 7);
        let surf = Sphere::new(3.0, 1.2).surface(g).expect("sphere");
        let pressure = Pressure {
            law: pressure,
            ramp: 0.0,
        };
        let mut mem = Membrane::new(&surf, law, 1.0, 0.0, [ends; 2], pressure);
        mem.force_length = fl;
        let active = active.then(|| {
            (0..g.nodes())
                .map(|k| {
                    let u = k as f64;
                    [4.0 + 4.0 * (0.37 * u).sin(), 4.0 + 4.0 * (0.91 * u).cos()]
                })
                .collect::<Vec<_>>()
        });
        let x: Vec<V3> = surf
            .x
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let (s, c) = ((k as f64 * 0.731).sin(), (k as f64 * 1.37).cos());
                [
                    p[0] * (1.0 + amp * s),
                    p[1] * (1.0 + amp * c),
                    p[2] + amp * (s - c),
                ]
            })
            .collect();
        let mut ws = Workspace::new(g);
        mem.forces(&x, None, active.as_deref(), 0.0, &mut ws);
        Self { mem, x, ws, active }
    }

    /// max |f − f_FD| / max |f| over the admissible force components, f_FD the central
    /// difference (h = 1e-6 cm) of −(elastic energy + pressure potential + active
    /// potential).
    pub(crate) fn gradient_error(&self) -> f64 {
        let (mem, x) = (&self.mem, &self.x);
        let active = self.active.as_deref();
        let pot = |x: &[V3]| {
            mem.elastic_energy(x)
                + mem.pressure.potential(mem.volume(x))
                + mem.active_potential(x, active)
        };
        let fmax = self
            .ws
            .force
            .iter()
            .flat_map(|f| f.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for k in 0..mem.grid.nodes() {
            for d in 0..3 {
                let mut e = [0.0; 3];
                e[d] = 1.0;
                // Only the admissible components (none on a clamped ring, the axis on a
                // sliding one).
                if mem.constrain(k, e) != e {
                    continue;
                }
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k][d] += h;
                xm[k][d] -= h;
                let fd = -(pot(&xp) - pot(&xm)) / (2.0 * h);
                worst = worst.max((self.ws.force[k][d] - fd).abs() / fmax);
            }
        }
        worst
    }
}

pub(super) fn force_gradient(case: &str) -> Result<Vec<Check>, String> {
    let adiabatic = PressureLaw::Adiabatic {
        p0: 2.0,
        v0: 100.0,
        gamma: 1.41,
    };
    let law = Law::Miftahof(Miftahof::default());
    let p = PerturbedSphere::new(law, adiabatic, EndCondition::Clamped, 0.1);
    Ok(vec![Check::abs(
        case,
        "max |f − f_FD| / max |f|",
        0.0,
        p.gradient_error(),
        1e-6,
    )])
}

pub(super) fn sliding_tube(extra: &[&str]) -> Result<(MembraneStepper, Scenario), String> {
    let mut o = vec!["boundary.start=slide", "boundary.end=slide"];
    o.extend_from_slice(extra);
    let scn = scenario(TUBE, &o)?;
    Ok((relax(&scn)?, scn))
}

pub(super) fn closed_tube(case: &str) -> Result<Vec<Check>, String> {
    let (sim, scn) = sliding_tube(&[])?;
    let m = ring_stretch(&sim, sim.membrane().grid.n2 / 2);
    let exact = closed_tube_state(&law_of(&scn), sim.info().pressure, 0.0);
    Ok(vec![
        Check::abs(case, "λ_c at mid-length (n1 = 32)", exact[0], m[0], 2e-3),
        Check::abs(case, "λ_l at mid-length (n1 = 32)", exact[1], m[1], 2e-3),
    ])
}

pub(super) fn neo_hookean_tube(case: &str) -> Result<Vec<Check>, String> {
    let p = format!("pressure.p_kPa={}", 0.323626 * 10.0 / 100.0);
    let (sim, _) = sliding_tube(&[
        "material.law=neo-hookean",
        "material.mu_h=10",
        "material.wrinkling=none",
        &p,
    ])?;
    let m = ring_stretch(&sim, sim.membrane().grid.n2 / 2);
    Ok(vec![Check::abs(
        case,
        "λθ at mid-length (n1 = 32)",
        1.1,
        m[0],
        3e-3,
    )])
}

//! The membrane operator: reference data and parameters (no state), the nodal forces of a
//! configuration and its diagnostic fields.

use super::bending::BendCentre;
use super::{Bending, ForceLength, Kinematics, Law, LawEval, MembraneLaw, Pressure};
use crate::geometry::ReferenceSurface;
use crate::grid::Grid;
use crate::surface::{self, cell_edges, quad_volume_grad, RefCorner, CORNER_EDGES};
use crate::vec3::{add_to, dot, scale, sub, V3};
use rayon::prelude::*;

/// What happens at an end ring of the tube.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndCondition {
    /// All three displacement components fixed (the paper's clamped cardia and pylorus).
    Clamped,
    /// The ring nodes may slide along the tube's end axis; the other components are fixed.
    Slide,
}

/// The membrane operator: reference data and parameters, no state.
#[derive(Debug, Clone)]
pub struct Membrane {
    /// The grid.
    pub grid: Grid,
    /// Material law.
    pub law: Law,
    /// Viscosity `k` of eq 1 (mN·ms/cm).
    pub viscosity: f64,
    /// Reference corner metrics, per cell.
    pub refc: Vec<[RefCorner; 4]>,
    /// Lumped nodal masses (1e-4 g).
    pub mass: Vec<f64>,
    /// Nodal reference areas (cm²).
    pub area: Vec<f64>,
    /// Origin for the volume sums (reference centroid; for round-off only).
    pub origin: V3,
    /// +1 or −1 so that the enclosed volume of the reference surface is positive.
    pub orientation: f64,
    /// Boundary conditions at the start (j = 0) and end (j = n2−1) rings.
    pub ends: [EndCondition; 2],
    /// Unit axis of each end ring (for [`EndCondition::Slide`]).
    pub end_axis: [V3; 2],
    /// Pressure law.
    pub pressure: Pressure,
    /// The force–length relation of the active forces ([`ForceLength::OFF`]: the paper's).
    pub force_length: ForceLength,
    /// The bending stiffness of the wall (`None`: the paper's pure membrane).
    pub bending: Option<Bending>,
}

/// Active fibre forces `[T^a_c, T^a_l]` per node (mN/cm per reference length, eq 7, at the
/// optimal length: the membrane multiplies them by its [`ForceLength`] factor at each
/// quadrature point), or `None` for a passive membrane.
pub type Active<'a> = Option<&'a [[f64; 2]]>;

/// Scratch buffers of the force evaluation (allocated once, reused every step).
#[derive(Debug, Clone)]
pub struct Workspace {
    /// Elastic + viscous nodal forces.
    pub f_el: Vec<V3>,
    /// Gradient of the enclosed volume.
    pub dv: Vec<V3>,
    /// Total nodal force (after boundary conditions).
    pub force: Vec<V3>,
    /// Per cell row: `[elastic energy, volume, active potential]`.
    row: Vec<[f64; 3]>,
    /// The bending centres (sized on the first evaluation with bending).
    bend: Vec<BendCentre>,
}

impl Workspace {
    /// Buffers for a grid.
    pub fn new(grid: Grid) -> Self {
        let n = grid.nodes();
        Self {
            f_el: vec![[0.0; 3]; n],
            dv: vec![[0.0; 3]; n],
            force: vec![[0.0; 3]; n],
            row: vec![[0.0; 3]; grid.n2 - 1],
            bend: Vec::new(),
        }
    }
}

/// Scalars produced by one force evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ForceInfo {
    /// Enclosed volume (cm³).
    pub volume: f64,
    /// Pressure (mN/cm²).
    pub pressure: f64,
    /// Elastic energy (mN·cm).
    pub elastic_energy: f64,
    /// Potential of the active forces at their current values,
    /// `Φ_a = Σ_q w_q (T^a_c G(λ_c) + T^a_l G(λ_l))` (mN·cm, `G` of the [`ForceLength`];
    /// `G(λ) = λ` without it): the active force is `−∂Φ_a/∂x` at fixed `T^a`, so the work of
    /// the active forces over a step with frozen `T^a` is `−ΔΦ_a`.
    pub active_potential: f64,
}

/// One quadrature corner evaluated: the law plus the viscous fibre forces.
#[derive(Debug, Clone, Copy, Default)]
pub struct CornerState {
    /// Law output (energy, metric stress, wrinkled flag), with viscous stresses added to `s`.
    pub law: LawEval,
    /// Fibre stretches `(λ_c, λ_l)`.
    pub lambda: [f64; 2],
    /// The viscous parts `k λ̇_α` of the nominal fibre forces (mN/cm; 0 without velocities).
    pub viscous: [f64; 2],
}

impl CornerState {
    /// Nominal fibre forces `(T_c, T_l)` per unit reference length (mN/cm).
    #[inline]
    pub fn nominal(&self, r: &RefCorner) -> [f64; 2] {
        [
            2.0 * self.lambda[0] * r.a11 * self.law.s[0],
            2.0 * self.lambda[1] * r.a22 * self.law.s[1],
        ]
    }
}

/// Evaluate one corner: metric from its edges `c` (circumferential) and `l` (longitudinal),
/// the law, the active forces `active · f(λ)` of the force–length relation `fl`, and the
/// viscous term `k λ̇` from the edge velocities (`None` = no viscosity).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn eval_corner(
    law: &Law,
    k: f64,
    r: &RefCorner,
    c: V3,
    l: V3,
    vel: Option<(V3, V3)>,
    active: [f64; 2],
    fl: ForceLength,
) -> CornerState {
    let kin = Kinematics::new([dot(c, c), dot(l, l), dot(c, l)], r);
    let mut e = law.eval(&kin, r);
    let [lc, ll] = kin.lambda;
    // Extra nominal fibre forces T (viscous k λ̇, active T^a f(λ)) enter S^αα as
    // T/(2 λ_α A_αα).
    let (mut tc, mut tl) = if fl.is_on() {
        (active[0] * fl.factor(lc), active[1] * fl.factor(ll))
    } else {
        (active[0], active[1])
    };
    let mut viscous = [0.0; 2];
    if let Some((cd, ld)) = vel {
        // λ̇_c = (c·ċ)/(λ_c A11).
        viscous = [
            k * dot(c, cd) * r.inv_a11 / lc,
            k * dot(l, ld) * r.inv_a22 / ll,
        ];
        tc += viscous[0];
        tl += viscous[1];
    }
    if tc != 0.0 || tl != 0.0 {
        e.s[0] += 0.5 * tc * r.inv_a11 / lc;
        e.s[1] += 0.5 * tl * r.inv_a22 / ll;
    }
    CornerState {
        law: e,
        lambda: kin.lambda,
        viscous,
    }
}

impl Membrane {
    /// Build the operator on a reference surface.
    pub fn new(
        surf: &ReferenceSurface,
        law: Law,
        rho0: f64,
        viscosity: f64,
        ends: [EndCondition; 2],
        pressure: Pressure,
    ) -> Self {
        let grid = surf.grid;
        let refc = surface::reference_corners(grid, &surf.x);
        let area = surface::nodal_areas(grid, &surf.x);
        let mass = area.iter().map(|a| rho0 * a).collect();
        let origin = surface::centroid(&surf.x);
        let (v, _) = surface::enclosed_volume_grad(grid, &surf.x, origin);
        let orientation = if v >= 0.0 { 1.0 } else { -1.0 };
        Self {
            grid,
            law,
            viscosity,
            refc,
            mass,
            area,
            origin,
            orientation,
            ends,
            end_axis: surf.end_axis,
            pressure,
            force_length: ForceLength::OFF,
            bending: None,
        }
    }

    /// Enclosed volume (cm³) of configuration `x`.
    pub fn volume(&self, x: &[V3]) -> f64 {
        self.orientation * surface::enclosed_volume_grad(self.grid, x, self.origin).0
    }

    /// Is node `k` fully fixed?
    #[inline]
    pub fn is_fixed(&self, k: usize) -> bool {
        let j = k / self.grid.n1;
        (j == 0 && self.ends[0] == EndCondition::Clamped)
            || (j == self.grid.n2 - 1 && self.ends[1] == EndCondition::Clamped)
    }

    /// Is node `k` on an end ring (clamped or sliding, so not fully free)?
    #[inline]
    pub fn is_constrained(&self, k: usize) -> bool {
        let j = k / self.grid.n1;
        j == 0 || j == self.grid.n2 - 1
    }

    /// Project a nodal vector onto the admissible motions of node `k`.
    #[inline(always)]
    pub fn constrain(&self, k: usize, f: V3) -> V3 {
        let j = k / self.grid.n1;
        let end = if j == 0 {
            0
        } else if j == self.grid.n2 - 1 {
            1
        } else {
            return f;
        };
        match self.ends[end] {
            EndCondition::Clamped => [0.0; 3],
            EndCondition::Slide => {
                let d = self.end_axis[end];
                scale(dot(f, d), d)
            }
        }
    }

    /// Elastic energy of configuration `x` (mN·cm: membrane and bending), serially.
    pub fn elastic_energy(&self, x: &[V3]) -> f64 {
        let g = self.grid;
        let mut e = 0.0;
        for j in 0..g.n2 - 1 {
            for i in 0..g.n1 {
                let ed = cell_edges(&surface::gather(&g, x, i, j));
                for (q, r) in self.refc[i + g.n1 * j].iter().enumerate() {
                    let (ci, li) = CORNER_EDGES[q];
                    let a = [
                        dot(ed[ci], ed[ci]),
                        dot(ed[2 + li], ed[2 + li]),
                        dot(ed[ci], ed[2 + li]),
                    ];
                    e += 0.25 * r.sqrt_a * self.law.eval(&Kinematics::new(a, r), r).w;
                }
            }
        }
        e + self.bending.as_ref().map_or(0.0, |b| b.energy(x))
    }

    /// Evaluate all nodal forces at positions `x`, velocities `v` (for the viscous term;
    /// `None` skips it) and active forces `active` at time `t` (ms). Writes `ws.force`
    /// (constrained total force), `ws.f_el` and `ws.dv`; allocation free; the result is bitwise
    /// independent of the number of threads (fixed colouring of cell rows, fixed summation
    /// order).
    pub fn forces(
        &self,
        x: &[V3],
        v: Option<&[V3]>,
        active: Active,
        t: f64,
        ws: &mut Workspace,
    ) -> ForceInfo {
        let g = self.grid;
        let n1 = g.n1;
        let ncr = g.n2 - 1;
        ws.f_el.par_iter_mut().for_each(|f| *f = [0.0; 3]);
        ws.dv.par_iter_mut().for_each(|f| *f = [0.0; 3]);
        let k = if v.is_some() && self.viscosity != 0.0 {
            self.viscosity
        } else {
            0.0
        };
        let vel = if k != 0.0 { v } else { None };
        // Two colours of cell rows: row j touches node rows j and j+1 only.
        for phase in 0..2 {
            let (f_el, dv, row) = if phase == 0 {
                (&mut ws.f_el[..], &mut ws.dv[..], &mut ws.row[..])
            } else {
                (&mut ws.f_el[n1..], &mut ws.dv[n1..], &mut ws.row[1..])
            };
            f_el.par_chunks_mut(2 * n1)
                .zip(dv.par_chunks_mut(2 * n1))
                .zip(row.par_chunks_mut(2))
                .enumerate()
                .for_each(|(c, ((fch, dch), rch))| {
                    let j = 2 * c + phase;
                    if j >= ncr || fch.len() < 2 * n1 {
                        return;
                    }
                    rch[0] = self.cell_row(j, x, vel, active, k, fch, dch);
                });
        }
        let mut elastic = 0.0;
        let mut volume = 0.0;
        let mut active = 0.0;
        for r in &ws.row {
            elastic += r[0];
            volume += r[1];
            active += r[2];
        }
        if let Some(b) = &self.bending {
            elastic += b.add_forces(x, &mut ws.f_el, &mut ws.bend);
        }
        // End caps (serial: one ring each).
        for start in [true, false] {
            volume += self.orientation
                * surface::cap_volume_grad(&g, x, self.origin, start, self.orientation, &mut ws.dv);
        }
        let p = self.pressure.pressure(volume, t);
        let (f_el, dv) = (&ws.f_el, &ws.dv);
        ws.force.par_iter_mut().enumerate().for_each(|(n, f)| {
            let tot = crate::vec3::axpy(f_el[n], p, dv[n]);
            *f = self.constrain(n, tot);
        });
        ForceInfo {
            volume,
            pressure: p,
            elastic_energy: elastic,
            active_potential: active,
        }
    }

    /// One cell row `j`: add its forces into node rows j, j+1 (`fch`, `dch` start at node row
    /// j) and return `[elastic energy, oriented volume, active potential]` of the row.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn cell_row(
        &self,
        j: usize,
        x: &[V3],
        v: Option<&[V3]>,
        active: Active,
        k: f64,
        fch: &mut [V3],
        dch: &mut [V3],
    ) -> [f64; 3] {
        let g = self.grid;
        let n1 = g.n1;
        let mut energy = 0.0;
        let mut active_pot = 0.0;
        let mut vol = 0.0;
        let o = self.origin;
        for i in 0..n1 {
            let nodes = g.cell_nodes(i, j);
            let p = nodes.map(|n| x[n]);
            let e = cell_edges(&p);
            let ev = v.map(|v| cell_edges(&nodes.map(|n| v[n])));
            let mut ge = [[0.0; 3]; 4]; // dE/d[c0, c1, l0, l1]
            for (q, r) in self.refc[i + n1 * j].iter().enumerate() {
                let (ci, li) = CORNER_EDGES[q];
                let (c, l) = (e[ci], e[2 + li]);
                let act = active.map_or([0.0; 2], |a| a[nodes[surface::CORNER_NODE[q]]]);
                let cs = eval_corner(
                    &self.law,
                    k,
                    r,
                    c,
                    l,
                    ev.map(|ev| (ev[ci], ev[2 + li])),
                    act,
                    self.force_length,
                );
                let w = 0.25 * r.sqrt_a;
                energy += w * cs.law.w;
                let fl = &self.force_length;
                active_pot +=
                    w * (act[0] * fl.potential(cs.lambda[0]) + act[1] * fl.potential(cs.lambda[1]));
                let s = cs.law.s;
                add_to(
                    &mut ge[ci],
                    scale(w, crate::vec3::add(scale(2.0 * s[0], c), scale(s[2], l))),
                );
                add_to(
                    &mut ge[2 + li],
                    scale(w, crate::vec3::add(scale(2.0 * s[1], l), scale(s[2], c))),
                );
            }
            // Local node slots within the two rows.
            let i1 = if i + 1 == n1 { 0 } else { i + 1 };
            let slots = [i, i1, n1 + i, n1 + i1];
            let fl = [
                crate::vec3::add(ge[0], ge[2]),
                crate::vec3::add(scale(-1.0, ge[0]), ge[3]),
                sub(ge[1], ge[2]),
                scale(-1.0, crate::vec3::add(ge[1], ge[3])),
            ];
            let (vq, gq) = quad_volume_grad(&p.map(|pp| sub(pp, o)));
            vol += vq;
            for a in 0..4 {
                add_to(&mut fch[slots[a]], fl[a]);
                add_to(&mut dch[slots[a]], scale(self.orientation, gq[a]));
            }
        }
        [energy, self.orientation * vol, active_pot]
    }
}

impl Membrane {
    /// Call `f(node, corner, λ_c, λ_l)` for every quadrature corner at `x`, cell row by cell
    /// row (serial, a fixed order).
    fn for_each_corner_stretch(&self, x: &[V3], mut f: impl FnMut(usize, &RefCorner, f64, f64)) {
        let g = self.grid;
        for j in 0..g.n2 - 1 {
            for i in 0..g.n1 {
                let nodes = g.cell_nodes(i, j);
                let e = cell_edges(&nodes.map(|m| x[m]));
                for (q, r) in self.refc[i + g.n1 * j].iter().enumerate() {
                    let (ci, li) = CORNER_EDGES[q];
                    let lc = (dot(e[ci], e[ci]) * r.inv_a11).sqrt();
                    let ll = (dot(e[2 + li], e[2 + li]) * r.inv_a22).sqrt();
                    f(nodes[surface::CORNER_NODE[q]], r, lc, ll);
                }
            }
        }
    }

    /// The active potential `Φ_a = Σ_q w_q (T^a_c G(λ_c) + T^a_l G(λ_l))` at `x` with the
    /// active forces `active` (mN·cm; 0 when passive). Serial, no allocation.
    pub fn active_potential(&self, x: &[V3], active: Active) -> f64 {
        let Some(act) = active else {
            return 0.0;
        };
        let mut s = 0.0;
        let fl = self.force_length;
        self.for_each_corner_stretch(x, |k, r, lc, ll| {
            let a = act[k];
            s += 0.25 * r.sqrt_a * (a[0] * fl.potential(lc) + a[1] * fl.potential(ll));
        });
        s
    }

    /// Nodal fibre stretches `[λ_c, λ_l]` at `x` (means of the corners at each node) into
    /// `out` (no allocation; serial).
    pub fn node_stretches(&self, x: &[V3], out: &mut [[f64; 2]]) {
        out.iter_mut().for_each(|o| *o = [0.0; 2]);
        self.for_each_corner_stretch(x, |k, _, lc, ll| {
            out[k][0] += lc;
            out[k][1] += ll;
        });
        // Interior nodes have 4 corners, end-ring nodes 2.
        for (k, o) in out.iter_mut().enumerate() {
            let c = if self.is_constrained(k) { 2.0 } else { 4.0 };
            o[0] /= c;
            o[1] /= c;
        }
    }
}

/// Per-node diagnostic fields of a configuration (averages of the corners at each node).
#[derive(Debug, Clone, Default)]
pub struct NodeFields {
    /// Circumferential stretch λ_c (1).
    pub lambda_c: Vec<f64>,
    /// Longitudinal stretch λ_l (1).
    pub lambda_l: Vec<f64>,
    /// Total circumferential membrane force per reference length (mN/cm), eq 1.
    pub t_nom_c: Vec<f64>,
    /// Total longitudinal membrane force per reference length (mN/cm).
    pub t_nom_l: Vec<f64>,
    /// Circumferential force per current length (mN/cm).
    pub t_cur_c: Vec<f64>,
    /// Longitudinal force per current length (mN/cm).
    pub t_cur_l: Vec<f64>,
    /// The viscous parts `[k λ̇_c, k λ̇_l]` of the nominal forces (mN/cm), when the fields
    /// were evaluated with velocities.
    pub viscous: Option<[Vec<f64>; 2]>,
    /// 1 where at least half of the node's corners are wrinkled.
    pub wrinkled: Vec<i32>,
    /// Reference-area fraction of wrinkled corners over the whole surface.
    pub wrinkled_fraction: f64,
}

impl Membrane {
    /// Nodal diagnostic fields at `x`, `v` with the active forces `active`.
    pub fn node_fields(&self, x: &[V3], v: Option<&[V3]>, active: Active) -> NodeFields {
        let g = self.grid;
        let n = g.nodes();
        let mut acc = vec![[0.0f64; 10]; n]; // lc, ll, Tc, Tl, tc, tl, wrinkled, count, Tv_c, Tv_l
        let k = if v.is_some() { self.viscosity } else { 0.0 };
        let mut wr_area = 0.0;
        let mut tot_area = 0.0;
        for j in 0..g.n2 - 1 {
            for i in 0..g.n1 {
                let nodes = g.cell_nodes(i, j);
                let e = cell_edges(&nodes.map(|m| x[m]));
                let ev = v.map(|v| cell_edges(&nodes.map(|m| v[m])));
                for (q, r) in self.refc[i + g.n1 * j].iter().enumerate() {
                    let (ci, li) = CORNER_EDGES[q];
                    let act = active.map_or([0.0; 2], |a| a[nodes[surface::CORNER_NODE[q]]]);
                    let cs = eval_corner(
                        &self.law,
                        k,
                        r,
                        e[ci],
                        e[2 + li],
                        ev.map(|ev| (ev[ci], ev[2 + li])),
                        act,
                        self.force_length,
                    );
                    let t = cs.nominal(r);
                    let a = &mut acc[nodes[surface::CORNER_NODE[q]]];
                    a[0] += cs.lambda[0];
                    a[1] += cs.lambda[1];
                    a[2] += t[0];
                    a[3] += t[1];
                    // Area ratio J = √a/√A; force per current length t_α = T_α λ_α / J.
                    let (c, l) = (e[ci], e[2 + li]);
                    let det_a = (dot(c, c) * dot(l, l) - dot(c, l).powi(2)).max(0.0);
                    let jac = det_a.sqrt() / r.sqrt_a;
                    a[4] += t[0] * cs.lambda[0] / jac;
                    a[5] += t[1] * cs.lambda[1] / jac;
                    a[6] += cs.law.wrinkled as u8 as f64;
                    a[7] += 1.0;
                    a[8] += cs.viscous[0];
                    a[9] += cs.viscous[1];
                    tot_area += r.sqrt_a;
                    if cs.law.wrinkled {
                        wr_area += r.sqrt_a;
                    }
                }
            }
        }
        let col = |c: usize| acc.iter().map(|a| a[c] / a[7]).collect::<Vec<_>>();
        NodeFields {
            lambda_c: col(0),
            lambda_l: col(1),
            t_nom_c: col(2),
            t_nom_l: col(3),
            t_cur_c: col(4),
            t_cur_l: col(5),
            viscous: v.map(|_| [col(8), col(9)]),
            wrinkled: acc.iter().map(|a| (a[6] >= 0.5 * a[7]) as i32).collect(),
            wrinkled_fraction: if tot_area > 0.0 {
                wr_area / tot_area
            } else {
                0.0
            },
        }
    }
}

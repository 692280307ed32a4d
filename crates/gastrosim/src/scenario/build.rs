//! Building the physics objects a scenario describes: the grid and the reference surface,
//! the membrane operator, the cell model, the tissue, the probe nodes. Units are converted
//! to the internal system here (`docs/model.md`).

use super::error::{invalid, param_error};
use super::schema::{CellKind, EndKind, GeometryKind, GridSpec, Location, PressureKind, TimeMode};
use super::{Scenario, ScenarioError};
use crate::electro::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use crate::electro::hh1952::Hh1952;
use crate::electro::nagumo::Nagumo;
use crate::electro::nonlocal::{NonlocalOperator, NonlocalParams};
use crate::electro::single_cell::StimulusTrain;
use crate::electro::smooth_muscle::SmoothMuscle;
use crate::electro::{
    Cell, CellError, CellModel, Layer, LayerKind, Pacemaker, Preconditioner, Propagation, Tissue,
};
use crate::geometry::{self, Band, ReferenceSurface, Sides};
use crate::grid::Grid;
use crate::mechanics::{Bending, EndCondition, Membrane, Pressure, PressureLaw};
use crate::transfer::{ElectroGrid, GridTransfer};
use crate::units;
use crate::vec3::{norm, sub, V3};

impl Scenario {
    /// Build the reference surface (resolving the grid size).
    pub fn reference_surface(&self) -> Result<ReferenceSurface, ScenarioError> {
        let grid = self.resolved_grid()?;
        self.surface_on(grid)
    }

    /// Grid size after applying `spacing_cm` (measured on a coarse sampling of the surface).
    pub fn resolved_grid(&self) -> Result<Grid, ScenarioError> {
        let g = &self.grid;
        let (mut n1, mut n2) = (g.around, g.along);
        if let Some(h) = g.spacing_cm {
            if n1.is_none() || n2.is_none() {
                let probe = self.surface_on(Grid::new(96, 96))?;
                let (circ, merid) = extents(&probe);
                n1 = n1.or(Some(((circ / h).ceil() as usize).max(Grid::MIN_AROUND)));
                n2 = n2.or(Some(((merid / h).ceil() as usize + 1).max(Grid::MIN_ALONG)));
            }
        }
        let (n1, n2) = (n1.unwrap_or(64), n2.unwrap_or(64));
        if n1 > 8192 || n2 > 8192 {
            return Err(invalid(
                "grid.spacing_cm",
                g.spacing_cm.unwrap_or(0.0),
                format!("gives a {n1} × {n2} grid; at most 8192 per direction"),
            ));
        }
        Ok(Grid::new(n1, n2))
    }

    /// The implicit solves' preconditioner: `electro.preconditioner`, with `auto` resolved
    /// (the ring solver on an undeformed surface of revolution, where it is exact for the
    /// local operator and about 1/6 of a V-cycle's cost; multigrid otherwise).
    pub fn preconditioner(&self) -> Preconditioner {
        use super::schema::PreconditionerChoice as C;
        match self
            .electro
            .as_ref()
            .map(|e| e.preconditioner)
            .unwrap_or_default()
        {
            C::Multigrid => Preconditioner::Multigrid,
            C::Ring => Preconditioner::Ring,
            C::Auto => {
                if self.geometry.kind != GeometryKind::Stomach
                    && self.time.mode != TimeMode::Electromechanical
                {
                    Preconditioner::Ring
                } else {
                    Preconditioner::Multigrid
                }
            }
        }
    }

    /// The scenario with the grid written out as node counts.
    pub fn resolved(&self) -> Result<Scenario, ScenarioError> {
        let g = self.resolved_grid()?;
        let mut s = self.clone();
        s.grid = GridSpec {
            around: Some(g.n1),
            along: Some(g.n2),
            spacing_cm: self.grid.spacing_cm,
            electro_refinement: self.grid.electro_refinement,
        };
        Ok(s)
    }

    fn surface_on(&self, grid: Grid) -> Result<ReferenceSurface, ScenarioError> {
        let geo = &self.geometry;
        let bands: Vec<Band> = match &geo.bands {
            Some(b) => b
                .iter()
                .map(|b| Band {
                    name: b.name.clone(),
                    upto: b.upto,
                })
                .collect(),
            None if geo.kind == GeometryKind::Stomach => stomach_bands(),
            None => geometry::thirds(),
        };
        let sides = if geo.quadrants.unwrap_or(geo.kind == GeometryKind::Stomach) {
            Sides::Quadrants
        } else {
            Sides::None
        };
        let s = match geo.kind {
            GeometryKind::Cylinder => geometry::build(
                &geometry::Cylinder {
                    radius: geo.radius_cm.unwrap_or(1.0),
                    length: geo.length_cm.unwrap_or(1.0),
                },
                grid,
                &bands,
                sides,
            )?,
            GeometryKind::Sphere => geometry::build(
                &geometry::Sphere {
                    radius: geo.radius_cm.unwrap_or(1.0),
                    opening: geo.opening_radius_cm.unwrap_or(0.5),
                },
                grid,
                &bands,
                sides,
            )?,
            GeometryKind::Revolution => {
                let prof = geo
                    .profile_cm
                    .clone()
                    .unwrap_or_default()
                    .into_iter()
                    .map(|p| (p[0], p[1]))
                    .collect();
                geometry::build(&geometry::Revolution::new(prof)?, grid, &bands, sides)?
            }
            GeometryKind::Stomach => {
                let nodes = geo
                    .nodes_mm
                    .clone()
                    .unwrap_or_else(|| geometry::DEFAULT_STOMACH_NODES_MM.to_vec());
                geometry::build(&geometry::StomachShape::new(&nodes)?, grid, &bands, sides)?
            }
        };
        Ok(s)
    }

    /// The membrane operator on a reference surface (internal units).
    pub fn membrane(&self, surf: &ReferenceSurface) -> Membrane {
        let end = |k: EndKind| match k {
            EndKind::Clamped => EndCondition::Clamped,
            EndKind::Slide => EndCondition::Slide,
        };
        let p = &self.pressure;
        let mut mem = Membrane::new(
            surf,
            self.material.law(),
            self.material.rho0_g_per_cm2 * units::G_PER_CM2,
            self.material.k_mn_s_per_cm * units::MN_S_PER_CM,
            [end(self.boundary.start), end(self.boundary.end)],
            Pressure {
                law: PressureLaw::Constant { p: 0.0 },
                ramp: p.ramp_s * units::SECOND,
            },
        );
        mem.bending = Bending::new(surf, &mem.law, self.material.wall_thickness_cm);
        let v_ref = mem.volume(&surf.x);
        mem.pressure.law = match p.law {
            PressureKind::Constant => PressureLaw::Constant {
                p: p.p_kpa * units::KPA,
            },
            PressureKind::Adiabatic => PressureLaw::Adiabatic {
                p0: p.p_kpa * units::KPA,
                v0: p.v0_ml.map(|v| v / units::ML).unwrap_or(v_ref),
                gamma: p.gamma,
            },
        };
        mem
    }

    /// The cell model of the scenario.
    pub fn cell(&self) -> Result<Cell, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        build_cell(e.model, &e.smooth_muscle, &e.hh1952, &e.nagumo, "electro.")
    }

    /// The electrical layers' own grid, when `grid.electro_refinement = r > 1`: the same
    /// parametrisation as `surf` on the grid refined by `r`, and the transfers between the
    /// two ([`crate::transfer`]).
    pub fn electro_grid(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Option<ElectroGrid>, ScenarioError> {
        let r = self.grid.electro_refinement.unwrap_or(1);
        if r <= 1 {
            return Ok(None);
        }
        let fine = self.surface_on(GridTransfer::refine(surf.grid, r))?;
        let transfer = GridTransfer::new(surf.grid, r, fine.nodal_areas());
        Ok(Some(ElectroGrid {
            surface: fine,
            transfer,
        }))
    }

    /// Build the tissue on the surface `x` (positions, cm) of `surf`.
    pub fn tissue(&self, surf: &ReferenceSurface, x: &[V3]) -> Result<Tissue<Cell>, ScenarioError> {
        self.tissue_on(surf, None, x)
    }

    /// Build the tissue a run of this scenario would build on its reference surface `surf`:
    /// on the electrical grid of its own when the scenario has one (electromechanical runs),
    /// else on `surf` (so that a check meets the errors the run would give).
    pub fn reference_tissue(&self, surf: &ReferenceSurface) -> Result<Tissue<Cell>, ScenarioError> {
        if self.time.mode != super::schema::TimeMode::Electromechanical {
            return self.tissue(surf, &surf.x);
        }
        match self.electro_grid(surf)? {
            None => self.tissue(surf, &surf.x),
            Some(g) => self.tissue_on(surf, Some(&g), &g.surface.x),
        }
    }

    /// Build the tissue on the electrical grid: `surf` itself when `electro` is `None`,
    /// otherwise `electro`'s refined grid, with `x` the positions (cm) on that grid.
    /// Pacemakers are located on the mechanics surface `surf` and take the electrical nodes
    /// within their radius of their centre; a pacemaker with no node within its radius
    /// stimulates the one electrical node at its centre (whose area is 1/r² of a mechanics
    /// node's).
    pub fn tissue_on(
        &self,
        surf: &ReferenceSurface,
        electro: Option<&ElectroGrid>,
        x: &[V3],
    ) -> Result<Tissue<Cell>, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        let cell = self.cell()?;
        let esurf = electro.map_or(surf, |g| &g.surface);
        let fine_of = |k: usize| electro.map_or(k, |g| g.transfer.fine_of(k));
        let grid = esurf.grid;
        let layers: Vec<Layer<Cell>> = e
            .layers
            .iter()
            .map(|&name| {
                let spec = match name {
                    LayerKind::Circular => e.circular,
                    LayerKind::Longitudinal => e.longitudinal,
                };
                let prop = if spec.nonlocal {
                    let fibre = name.fibre();
                    let l0 = SurfaceDiffusion::new(
                        grid,
                        x,
                        Conductivity {
                            fibre,
                            along: spec.sigma_o_along,
                            across: spec.sigma_o_across,
                        },
                    );
                    // Directions 1 = around, 2 = along.
                    let (i, o) = match fibre {
                        FibreDirection::Around => (
                            [spec.sigma_i_along, spec.sigma_i_across],
                            [spec.sigma_o_along, spec.sigma_o_across],
                        ),
                        FibreDirection::Along => (
                            [spec.sigma_i_across, spec.sigma_i_along],
                            [spec.sigma_o_across, spec.sigma_o_along],
                        ),
                    };
                    let (h1, h2) = mean_spacings(grid, x);
                    let p = NonlocalParams {
                        n1: grid.n1,
                        n2: grid.n2,
                        h1,
                        h2,
                        sigma_i: i,
                        sigma_o: o,
                    };
                    // The operator's parameters are derived (spacings, conductivity pairs),
                    // not scenario keys: its errors are named after the layer.
                    let nonlocal = NonlocalOperator::new(&p).map_err(|m| {
                        invalid(
                            &format!("electro.{}", name.name()),
                            "(the nonlocal operator)",
                            m.to_string(),
                        )
                    })?;
                    Propagation::Bidomain {
                        l0,
                        nonlocal: Box::new(nonlocal),
                        psi: vec![0.0; grid.nodes()],
                        npsi: vec![0.0; grid.nodes()],
                    }
                } else {
                    Propagation::Local(SurfaceDiffusion::new(grid, x, spec.effective(name.fibre())))
                };
                Ok(Layer::new(name, grid, cell.clone(), prop))
            })
            .collect::<Result<_, ScenarioError>>()?;
        let mut pacemakers = Vec::new();
        for (k, p) in self.pacemakers.iter().enumerate() {
            let centre = p.at.resolve(surf, &format!("pacemaker[{k}]"))?;
            let c = surf.x[centre];
            let mut nodes: Vec<usize> = (0..grid.nodes())
                .filter(|&n| norm(sub(esurf.x[n], c)) <= p.radius_cm)
                .collect();
            if nodes.is_empty() {
                nodes.push(fine_of(centre));
            }
            let layer = e.layers.iter().position(|&l| l == p.layer).unwrap_or(0);
            let train = StimulusTrain {
                amplitude: p.amplitude_ua_per_cm2,
                duration: p.duration_ms,
                count: p.count,
                period: if p.count > 1 {
                    p.period_ms
                } else {
                    p.duration_ms
                },
                start: p.start_ms,
            };
            train
                .validate()
                .map_err(|m| param_error(&format!("pacemaker[{k}]"), &m))?;
            pacemakers.push(Pacemaker {
                layer,
                nodes,
                train,
            });
        }
        let threshold = self.activation_threshold(&cell);
        Ok(
            Tissue::new(layers, pacemakers, e.dt_ms, e.propagation_safety, threshold)
                .with_scheme_and_tolerance(
                    e.propagation_scheme,
                    crate::krylov::Tolerance {
                        relative: e.implicit_tolerance,
                        max_iterations: e.implicit_max_iterations,
                    },
                )
                .with_preconditioner(self.preconditioner())
                .with_splitting(e.splitting)
                .with_lookup_tables(e.lookup_tables),
        )
    }

    /// The activation threshold of the layers (mV; 1 for Nagumo's 0–1 variable: 0.5):
    /// `electro.activation_threshold_mV`, else `cell`'s resting potential +
    /// `electro.activation_rise_mV`.
    pub fn activation_threshold(&self, cell: &Cell) -> f64 {
        let e = self.electro.clone().unwrap_or_default();
        e.activation_threshold_mv.unwrap_or(match e.model {
            CellKind::Nagumo => 0.5,
            _ => cell.resting_state()[0] + e.activation_rise_mv,
        })
    }

    /// Probe names and nodes.
    pub fn probe_nodes(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Vec<(String, usize)>, ScenarioError> {
        self.probes
            .iter()
            .enumerate()
            .map(|(k, p)| Ok((p.name.clone(), p.at.resolve(surf, &format!("probe[{k}]"))?)))
            .collect()
    }
}

/// Build a cell model from its parameter tables; errors name `{prefix}{table}.{key}`.
pub(crate) fn build_cell(
    model: CellKind,
    sm: &crate::electro::smooth_muscle::SmoothMuscleParams,
    hh: &crate::electro::hh1952::Hh1952Params,
    nagumo: &crate::electro::nagumo::NagumoParams,
    prefix: &str,
) -> Result<Cell, ScenarioError> {
    let err = |table: &str| {
        let key = format!("{prefix}{table}");
        move |e: CellError| match e {
            CellError::Params(p) => param_error(&key, &p),
            other => invalid(&key, "(the parameters)", other.to_string()),
        }
    };
    Ok(match model {
        CellKind::SmoothMuscle => {
            Cell::SmoothMuscle(SmoothMuscle::new(*sm).map_err(err("smooth_muscle"))?)
        }
        CellKind::Hh1952 => Cell::Hh1952(Hh1952::new(*hh).map_err(err("hh1952"))?),
        CellKind::Nagumo => {
            nagumo
                .validate()
                .map_err(|p| param_error(&format!("{prefix}nagumo"), &p))?;
            Cell::Nagumo(Nagumo { p: *nagumo })
        }
    })
}

impl Location {
    /// The node index on `surf`.
    pub fn resolve(&self, surf: &ReferenceSurface, key: &str) -> Result<usize, ScenarioError> {
        let g = surf.grid;
        if let Some(name) = &self.region {
            let r = surf
                .region_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| {
                    invalid(
                        &format!("{key}.region"),
                        name,
                        format!(
                            "is not a region; available: {}",
                            surf.region_names.join(", ")
                        ),
                    )
                })?;
            let members: Vec<usize> = (0..g.nodes())
                .filter(|&k| surf.region[k] as usize == r)
                .collect();
            let mut c = [0.0; 3];
            for &k in &members {
                crate::vec3::add_to(&mut c, surf.x[k]);
            }
            let c = crate::vec3::scale(1.0 / members.len().max(1) as f64, c);
            return members
                .iter()
                .copied()
                .min_by(|&a, &b| norm(sub(surf.x[a], c)).total_cmp(&norm(sub(surf.x[b], c))))
                .ok_or_else(|| {
                    invalid(
                        &format!("{key}.region"),
                        name,
                        "has no nodes on this grid".into(),
                    )
                });
        }
        if let Some([i, j]) = self.node {
            if i >= g.n1 || j >= g.n2 {
                return Err(invalid(
                    &format!("{key}.node"),
                    format!("[{i}, {j}]"),
                    format!("outside the {} × {} grid", g.n1, g.n2),
                ));
            }
            return Ok(g.idx(i, j));
        }
        let [a, s] = self.at_deg_cm.unwrap_or([0.0, 0.0]);
        let smax = *surf.s2_cm.last().unwrap_or(&0.0);
        if !(0.0..=smax).contains(&s) {
            return Err(invalid(
                &format!("{key}.at_deg_cm"),
                format!("[{a}, {s}]"),
                format!("outside the surface: the along-coordinate must be in [0, {smax:.3}] cm"),
            ));
        }
        let i = ((a.rem_euclid(360.0) / 360.0 * g.n1 as f64).round() as usize) % g.n1;
        let j = (0..g.n2)
            .min_by(|&x, &y| {
                (surf.s2_cm[x] - s)
                    .abs()
                    .total_cmp(&(surf.s2_cm[y] - s).abs())
            })
            .unwrap_or(0);
        Ok(g.idx(i, j))
    }
}

/// Default stomach bands (fractions of the centreline length from the cardia).
pub fn stomach_bands() -> Vec<Band> {
    [
        ("cardia", 0.10),
        ("fundus", 0.30),
        ("body", 0.66),
        ("antrum", 0.92),
        ("pylorus", 1.0),
    ]
    .iter()
    .map(|(n, u)| Band {
        name: n.to_string(),
        upto: *u,
    })
    .collect()
}

/// Largest ring circumference and mean meridian length of a surface (cm).
fn extents(s: &ReferenceSurface) -> (f64, f64) {
    let g = s.grid;
    let mut circ: f64 = 0.0;
    for j in 0..g.n2 {
        let c: f64 = (0..g.n1)
            .map(|i| crate::vec3::norm(crate::vec3::sub(s.x[g.idx(i + 1, j)], s.x[g.idx(i, j)])))
            .sum();
        circ = circ.max(c);
    }
    let mut mer = 0.0;
    for i in 0..g.n1 {
        for j in 0..g.n2 - 1 {
            mer += crate::vec3::norm(crate::vec3::sub(s.x[g.idx(i, j + 1)], s.x[g.idx(i, j)]));
        }
    }
    (circ, mer / g.n1 as f64)
}

/// Mean edge lengths around and along (cm): the frozen spacings of the nonlocal operator.
fn mean_spacings(grid: crate::grid::Grid, x: &[V3]) -> (f64, f64) {
    let (mut a, mut b) = (0.0, 0.0);
    for j in 0..grid.n2 {
        for i in 0..grid.n1 {
            a += norm(sub(x[grid.idx(i + 1, j)], x[grid.idx(i, j)]));
            if j + 1 < grid.n2 {
                b += norm(sub(x[grid.idx(i, j + 1)], x[grid.idx(i, j)]));
            }
        }
    }
    (
        a / grid.nodes() as f64,
        b / (grid.n1 * (grid.n2 - 1)) as f64,
    )
}

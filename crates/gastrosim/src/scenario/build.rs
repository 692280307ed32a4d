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
use crate::model::ProbeSite;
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
                if matches!(
                    self.geometry.kind,
                    GeometryKind::Cylinder | GeometryKind::Revolution | GeometryKind::Sphere
                ) && self.time.mode != TimeMode::Electromechanical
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
            None if geo.anatomy() => stomach_bands(),
            None => geometry::thirds(),
        };
        let sides = if geo.quadrants.unwrap_or(geo.anatomy()) {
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
            GeometryKind::Mesh => {
                let mesh = self.mesh_surface()?;
                let mut s = geometry::build(&mesh, grid, &bands, sides)?;
                let (around, along) = mean_spacings(s.grid, &s.x);
                mesh.check_spacing(around.min(along))
                    .map_err(|e| self.mesh_error(e))?;
                if let Some((region, mut names)) = mesh.label_regions(&s.x) {
                    if let Some(given) = &geo.region_names {
                        if given.len() != names.len() {
                            return Err(invalid(
                                "geometry.region_names",
                                format!("{} names", given.len()),
                                format!(
                                    "the labels of geometry.region_array are {} values ({}): give one name each, in increasing order of the label",
                                    names.len(),
                                    names.join(", ")
                                ),
                            ));
                        }
                        names = given.clone();
                    }
                    s.region = region;
                    s.region_names = names;
                }
                s
            }
        };
        Ok(s)
    }

    /// The parametrised mesh of a `kind = "mesh"` geometry.
    pub fn mesh_surface(&self) -> Result<geometry::MeshSurface, ScenarioError> {
        let geo = &self.geometry;
        let file = geo.file.as_deref().unwrap_or_default();
        let unit = geo.units.unwrap_or_default().cm();
        let mesh = match file.strip_prefix("builtin:") {
            Some(name) => crate::meshfile::builtin_mesh(name, unit),
            None => crate::meshfile::read_mesh(std::path::Path::new(file), unit),
        }
        .map_err(|e| invalid("geometry.file", file, e.why))?;
        geometry::MeshSurface::new(
            &mesh,
            &geometry::MeshOptions {
                start: geo.start_cm,
                angle_origin: geo.angle_origin_cm,
                levels: None,
                anatomy: geo.anatomy(),
                region_array: geo.region_array.clone(),
            },
        )
        .map_err(|e| self.mesh_error(e))
    }

    fn mesh_error(&self, e: geometry::MeshError) -> ScenarioError {
        use geometry::MeshError as E;
        let geo = &self.geometry;
        match &e {
            E::OriginOnAxis { .. } => invalid(
                "geometry.angle_origin_cm",
                format!("{:?}", geo.angle_origin_cm.unwrap_or_default()),
                e.to_string().replacen("geometry.angle_origin_cm ", "", 1),
            ),
            E::NoRegionArray { .. } | E::BadLabel { .. } => invalid(
                "geometry.region_array",
                geo.region_array.clone().unwrap_or_default(),
                e.to_string()
                    .split_once(": ")
                    .map(|(_, r)| r.to_string())
                    .unwrap_or_default(),
            ),
            _ => invalid(
                "geometry.file",
                geo.file.as_deref().unwrap_or_default(),
                e.to_string(),
            ),
        }
    }

    /// `geometry.file` made absolute against `dir` (the scenario file's folder), so that the
    /// resolved scenario written to an output folder still finds it.
    pub fn resolve_paths(&mut self, dir: &std::path::Path) {
        if let Some(f) = &self.geometry.file {
            if f.starts_with("builtin:") {
                return;
            }
            let p = std::path::Path::new(f);
            if p.is_relative() {
                let joined = dir.join(p);
                let abs = std::fs::canonicalize(&joined).unwrap_or(joined);
                self.geometry.file = Some(abs.display().to_string());
            }
        }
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
        build_cell(
            e.model,
            &e.smooth_muscle,
            &e.hh1952,
            &e.nagumo,
            &e.aliev2000,
            "electro.",
        )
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

    /// The electrical grid of its own a run of this scenario puts its layers on: that of
    /// [`Self::electro_grid`] in an electromechanical run, none otherwise (a frozen run's
    /// layers live on the reference surface itself).
    pub fn run_electro_grid(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Option<ElectroGrid>, ScenarioError> {
        if self.time.mode != super::schema::TimeMode::Electromechanical {
            return Ok(None);
        }
        self.electro_grid(surf)
    }

    /// Build the tissue a run of this scenario would build on its reference surface `surf`:
    /// on the electrical grid of its own when the scenario has one (electromechanical runs),
    /// else on `surf` (so that a check meets the errors the run would give).
    pub fn reference_tissue(&self, surf: &ReferenceSurface) -> Result<Tissue<Cell>, ScenarioError> {
        match self.run_electro_grid(surf)? {
            None => self.tissue(surf, &surf.x),
            Some(g) => self.tissue_on(surf, Some(&g), &g.surface.x),
        }
    }

    /// Build the tissue on the electrical grid: `surf` itself when `electro` is `None`,
    /// otherwise `electro`'s refined grid, with `x` the positions (cm) on that grid.
    /// A pacemaker's centre is its position on the electrical grid's reference surface
    /// ([`Location::point`]: a point given by angle and along-coordinate is taken where it
    /// is, not at a node; a `node` is the mechanics grid's), so that it does not move when
    /// only the mechanics grid is refined. It stimulates the electrical nodes within its
    /// radius of that centre; with none within its radius, the electrical node nearest the
    /// centre.
    pub fn tissue_on(
        &self,
        surf: &ReferenceSurface,
        electro: Option<&ElectroGrid>,
        x: &[V3],
    ) -> Result<Tissue<Cell>, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        let cell = self.cell()?;
        let icc_cell = self.icc_cell()?;
        let esurf = electro.map_or(surf, |g| &g.surface);
        let grid = esurf.grid;
        // The nodes of each `[[electro.regional]]` entry.
        let mut regional: Vec<Vec<usize>> = Vec::new();
        for (k, r) in e.regional.iter().enumerate() {
            let key = format!("electro.regional[{k}]");
            let nodes = match (&r.region, r.at_deg_cm, r.radius_cm, r.along_cm) {
                (Some(name), None, None, None) => {
                    region_nodes(esurf, name, &format!("{key}.region"))?
                }
                (None, None, None, Some([from, to])) => {
                    let nodes: Vec<usize> = (0..grid.nodes())
                        .filter(|&n| (from..=to).contains(&esurf.s2_cm[grid.ij(n).1]))
                        .collect();
                    let rings = nodes.len() / grid.n1;
                    // A conductivity factor acts on the cells between rings, each with
                    // the mean factor of its nodes: one ring alone gives no cell the factor.
                    let need = if r.conductivity_factor.is_some() {
                        2
                    } else {
                        1
                    };
                    if rings < need {
                        return Err(invalid(
                                &format!("{key}.along_cm"),
                                format!("[{from}, {to}]"),
                                format!(
                                    "holds {rings} ring(s) of the layers' grid; a conductivity factor needs at least 2 (it acts on the cells between rings): widen it or refine grid.along"
                                ),
                            ));
                    }
                    nodes
                }
                (None, Some(at), Some(radius), None) => {
                    let c = Location {
                        at_deg_cm: Some(at),
                        ..Default::default()
                    }
                    .point(esurf, &key)?;
                    let nodes: Vec<usize> = (0..grid.nodes())
                        .filter(|&n| norm(sub(esurf.x[n], c)) <= radius)
                        .collect();
                    if nodes.is_empty() {
                        return Err(invalid(
                            &format!("{key}.radius_cm"),
                            radius,
                            "holds no node of the layers' grid".into(),
                        ));
                    }
                    nodes
                }
                _ => {
                    return Err(invalid(
                        &key,
                        "(its place)",
                        "needs exactly one of `region`, `at_deg_cm` with `radius_cm`, `along_cm`"
                            .into(),
                    ))
                }
            };
            regional.push(nodes);
        }
        // The nodes where the ICC network is absent (`absent = true`; it wins over the
        // other entries).
        let mut absent: Vec<usize> = e
            .regional
            .iter()
            .zip(&regional)
            .filter(|(r, _)| r.absent)
            .flat_map(|(_, nodes)| nodes.iter().copied())
            .collect();
        absent.sort_unstable();
        absent.dedup();
        // The conductivity factor per node of a layer (None: 1 everywhere); 0 where absent.
        let conductivity_factors = |kind: LayerKind| -> Option<Vec<f64>> {
            let mut f: Option<Vec<f64>> = None;
            for (r, nodes) in e.regional.iter().zip(&regional) {
                if let (Some(c), true) = (r.conductivity_factor, r.applies_to(kind)) {
                    let f = f.get_or_insert_with(|| vec![1.0; grid.nodes()]);
                    for &n in nodes {
                        f[n] = c;
                    }
                }
            }
            if kind == LayerKind::Icc && !absent.is_empty() {
                let f = f.get_or_insert_with(|| vec![1.0; grid.nodes()]);
                for &n in &absent {
                    f[n] = 0.0;
                }
            }
            f
        };
        let mut layers: Vec<Layer<Cell>> = e
            .layers
            .iter()
            .map(|&name| {
                let spec = e.layer_spec(name);
                let factors = conductivity_factors(name);
                if let (true, Some(_)) = (spec.nonlocal, &factors) {
                    let k = e
                        .regional
                        .iter()
                        .position(|r| {
                            (r.conductivity_factor.is_some() || r.absent) && r.applies_to(name)
                        })
                        .unwrap_or(0);
                    let what = if e.regional.get(k).is_some_and(|r| r.absent) {
                        "absent"
                    } else {
                        "conductivity_factor"
                    };
                    return Err(invalid(
                        &format!("electro.regional[{k}].{what}"),
                        "(set)",
                        format!("the {name} layer's nonlocal term has constant coefficients: set electro.{name}.nonlocal = false, or leave the layer out of `layers`"),
                    ));
                }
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
                    let sigma = spec.effective(name.fibre());
                    Propagation::Local(match &factors {
                        None => SurfaceDiffusion::new(grid, x, sigma),
                        Some(f) => SurfaceDiffusion::with_node_factors(grid, x, sigma, f),
                    })
                };
                let model = if name == LayerKind::Icc {
                    icc_cell.clone()
                } else {
                    cell.clone()
                };
                let mut layer = Layer::new(name, grid, model, prop);
                // The ICC network starts at the start of its silent phase, when it oscillates
                // (docs/model.md, "The ICC network and its coupling").
                if let (LayerKind::Icc, Cell::Aliev2000(c)) = (name, &icc_cell) {
                    if let Some(y) = c.silent_phase_start() {
                        layer.set_state_everywhere(&y);
                    }
                }
                Ok(layer)
            })
            .collect::<Result<_, ScenarioError>>()?;
        for (r, nodes) in e.regional.iter().zip(&regional) {
            if let Some(rate) = r.rate {
                for layer in layers.iter_mut() {
                    if r.applies_to(layer.kind()) {
                        layer.set_rate(nodes, rate);
                    }
                }
            }
        }
        if !absent.is_empty() {
            for layer in layers.iter_mut().filter(|l| l.kind() == LayerKind::Icc) {
                layer.set_rate(&absent, 0.0);
            }
        }
        let mut pacemakers = Vec::new();
        for (k, p) in self.pacemakers.iter().enumerate() {
            let key = format!("pacemaker[{k}]");
            let c = match p.at.node {
                Some(_) => surf.x[p.at.resolve(surf, &key)?],
                None => p.at.point(esurf, &key)?,
            };
            let distance = |n: usize| norm(sub(esurf.x[n], c));
            let mut nodes: Vec<usize> = (0..grid.nodes())
                .filter(|&n| distance(n) <= p.radius_cm)
                .collect();
            if nodes.is_empty() {
                let nearest =
                    (0..grid.nodes()).min_by(|&a, &b| distance(a).total_cmp(&distance(b)));
                nodes.extend(nearest);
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
        let icc = e.layers.iter().position(|&l| l == LayerKind::Icc);
        let links: Vec<(usize, usize, f64)> = match icc {
            Some(i) if e.icc_coupling_ms_per_cm2 > 0.0 => (0..e.layers.len())
                .filter(|&l| l != i)
                .map(|l| (i, l, e.icc_coupling_ms_per_cm2))
                .collect(),
            _ => Vec::new(),
        };
        let mut tissue = Tissue::new(layers, pacemakers, e.dt_ms, e.propagation_safety, threshold);
        if let Some(i) = icc {
            let t = e
                .activation_threshold_mv
                .unwrap_or(e.icc_cell.phi_rest_mv + 0.5 * e.icc_cell.amplitude_mv);
            tissue = tissue.with_layer_threshold(i, t);
        }
        Ok(tissue
            .with_coupling(&links)
            .with_uncoupled_nodes(&absent)
            .with_scheme_and_tolerance(
                e.propagation_scheme,
                crate::krylov::Tolerance {
                    relative: e.implicit_tolerance,
                    max_iterations: e.implicit_max_iterations,
                },
            )
            .with_preconditioner(self.preconditioner())
            .with_splitting(e.splitting)
            .with_lookup_tables(e.lookup_tables))
    }

    /// The ICC network's cell (`[electro.icc_cell]`).
    pub fn icc_cell(&self) -> Result<Cell, ScenarioError> {
        let e = self.electro.clone().unwrap_or_default();
        Ok(Cell::Aliev2000(
            crate::electro::aliev2000::Aliev2000::new(e.icc_cell)
                .map_err(|p| param_error("electro.icc_cell", &p))?,
        ))
    }

    /// The activation threshold of the layers (mV; 1 for Nagumo's 0–1 variable: 0.5):
    /// `electro.activation_threshold_mV`, else `cell`'s resting potential +
    /// `electro.activation_rise_mV`; for the slow-wave cell (whose oscillating form has no
    /// rest), half-way up its span, `phi_rest_mV + amplitude_mV/2`.
    pub fn activation_threshold(&self, cell: &Cell) -> f64 {
        let e = self.electro.clone().unwrap_or_default();
        e.activation_threshold_mv.unwrap_or(match e.model {
            CellKind::Nagumo => 0.5,
            CellKind::Aliev2000 => e.aliev2000.phi_rest_mv + 0.5 * e.aliev2000.amplitude_mv,
            _ => cell.resting_state()[0] + e.activation_rise_mv,
        })
    }

    /// Probe names and sites: the node of `surf` nearest each probe's position, for the
    /// membrane's quantities, and the node of the run's electrical grid
    /// ([`Self::run_electro_grid`]) nearest it, for the layers' (a `node` given by indices is
    /// the mechanics grid's, and its electrical node the same point).
    pub fn probe_sites(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Vec<(String, ProbeSite)>, ScenarioError> {
        let egrid = if self.probes.is_empty() {
            None
        } else {
            self.run_electro_grid(surf)?
        };
        self.probes
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let key = format!("probe[{k}]");
                let node = p.at.resolve(surf, &key)?;
                let electrical = match &egrid {
                    None => node,
                    Some(g) if p.at.node.is_some() => g.transfer.fine_of(node),
                    Some(g) => p.at.resolve(&g.surface, &key)?,
                };
                Ok((p.name.clone(), ProbeSite { node, electrical }))
            })
            .collect()
    }
}

/// Build a cell model from its parameter tables; errors name `{prefix}{table}.{key}`.
pub(crate) fn build_cell(
    model: CellKind,
    sm: &crate::electro::smooth_muscle::SmoothMuscleParams,
    hh: &crate::electro::hh1952::Hh1952Params,
    nagumo: &crate::electro::nagumo::NagumoParams,
    aliev: &crate::electro::aliev2000::Aliev2000Params,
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
        CellKind::Aliev2000 => Cell::Aliev2000(
            crate::electro::aliev2000::Aliev2000::new(*aliev)
                .map_err(|p| param_error(&format!("{prefix}aliev2000"), &p))?,
        ),
    })
}

/// The point (cm) of `surf` at angle `a` (deg) and along-coordinate `s` (cm), interpolated
/// bilinearly between the four nodes around it.
pub(crate) fn surface_point(surf: &ReferenceSurface, a: f64, s: f64) -> V3 {
    let g = surf.grid;
    let u = a.rem_euclid(360.0) / 360.0 * g.n1 as f64;
    let i0 = u.floor() as usize % g.n1;
    let fu = u - u.floor();
    let s2 = &surf.s2_cm;
    let j0 = s2
        .partition_point(|&v| v <= s)
        .saturating_sub(1)
        .min(g.n2.saturating_sub(2));
    let j1 = (j0 + 1).min(g.n2 - 1);
    let span = s2[j1] - s2[j0];
    let fs = if span > 0.0 {
        ((s - s2[j0]) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut p = [0.0; 3];
    for (i, wi) in [(i0, 1.0 - fu), (i0 + 1, fu)] {
        for (j, wj) in [(j0, 1.0 - fs), (j1, fs)] {
            crate::vec3::add_to(&mut p, crate::vec3::scale(wi * wj, surf.x[g.idx(i, j)]));
        }
    }
    p
}

impl Location {
    /// The position (cm) on `surf`: for `at_deg_cm` the point at that angle and
    /// along-coordinate, interpolated bilinearly between the four nodes around it (second
    /// order in the spacing, so that it does not move with the grid); otherwise the node
    /// that [`Self::resolve`] gives.
    pub fn point(&self, surf: &ReferenceSurface, key: &str) -> Result<V3, ScenarioError> {
        let k = self.resolve(surf, key)?;
        let (Some([a, s]), None, None) = (self.at_deg_cm, &self.region, self.node) else {
            return Ok(surf.x[k]);
        };
        Ok(surface_point(surf, a, s))
    }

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

/// The nodes of `surf` in `name`: a region, or a band (`antrum`: every region whose name is
/// `antrum` or starts with `antrum-`); an error names `key` and lists the regions.
pub(crate) fn region_nodes(
    surf: &ReferenceSurface,
    name: &str,
    key: &str,
) -> Result<Vec<usize>, ScenarioError> {
    let prefix = format!("{name}-");
    let ids: Vec<usize> = surf
        .region_names
        .iter()
        .enumerate()
        .filter(|(_, n)| *n == name || n.starts_with(&prefix))
        .map(|(r, _)| r)
        .collect();
    if ids.is_empty() {
        return Err(invalid(
            key,
            name,
            format!(
                "is not a region or a band; regions: {}",
                surf.region_names.join(", ")
            ),
        ));
    }
    let nodes: Vec<usize> = (0..surf.grid.nodes())
        .filter(|&k| ids.contains(&(surf.region[k] as usize)))
        .collect();
    if nodes.is_empty() {
        return Err(invalid(key, name, "has no nodes on this grid".into()));
    }
    Ok(nodes)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(name: &str, set: &[String]) -> Scenario {
        Scenario::builtin(name, set).unwrap().resolved().unwrap()
    }

    /// The message with which built-in `name` under `set` is refused (resolved, and its
    /// tissue built).
    fn refusal(name: &str, set: &[&str]) -> String {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Scenario::builtin(name, &set)
            .and_then(|s| s.resolved())
            .and_then(|s| {
                let surf = s.reference_surface()?;
                s.reference_tissue(&surf).map(|_| ())
            })
            .unwrap_err()
            .to_string()
    }

    /// `slow-waves` gives each band its ICC rate factor (later entries override earlier
    /// ones), the muscle layer none, couples the two layers, and a region or layer that does
    /// not exist is refused with its key.
    #[test]
    fn regional_rates_by_band_and_region_and_their_errors() {
        let set = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let scn = scenario("slow-waves", &set(&["grid.around=32", "grid.along=32"]));
        let surf = scn.reference_surface().unwrap();
        let t = scn.reference_tissue(&surf).unwrap();
        let (icc, muscle) = (&t.layers()[0], &t.layers()[1]);
        assert_eq!(icc.kind(), LayerKind::Icc);
        assert!(muscle.rates().is_empty());
        let name = |k: usize| surf.region_names[surf.region[k] as usize].as_str();
        let pacemaker = Location {
            at_deg_cm: Some([0.0, 8.0]),
            ..Default::default()
        }
        .point(&surf, "p")
        .unwrap();
        let mut in_disc = 0;
        for k in 0..surf.grid.nodes() {
            let want = match name(k) {
                _ if norm(sub(surf.x[k], pacemaker)) <= 2.0 => {
                    in_disc += 1;
                    1.0
                }
                n if n.starts_with("body") => 0.8,
                n if n.starts_with("antrum") => 0.7,
                n if n.starts_with("pylorus") => 0.65,
                _ => 0.6,
            };
            assert_eq!(icc.rates()[k], want, "node {k} in {}", name(k));
        }
        assert!(in_disc >= 4, "{in_disc} nodes in the pacemaker disc");
        // The block ring of `slow-waves-block` (along 13.0–13.5 cm) on both layers.
        let scn = scenario(
            "slow-waves-block",
            &set(&["grid.around=32", "grid.along=256"]),
        );
        let surf = scn.reference_surface().unwrap();
        let mut t = scn.reference_tissue(&surf).unwrap();
        let g = surf.grid;
        let s2 = &surf.s2_cm;
        // Rings with every neighbour inside the block, and rings 2 cm before it.
        let inner: Vec<usize> = (1..g.n2 - 1)
            .filter(|&j| s2[j - 1] >= 13.0 && s2[j + 1] <= 13.5)
            .collect();
        let before: Vec<usize> = (1..g.n2 - 1)
            .filter(|&j| (11.0..=11.5).contains(&s2[j]))
            .collect();
        assert!(
            !inner.is_empty() && !before.is_empty(),
            "{inner:?} {before:?}"
        );
        let phi: Vec<f64> = (0..g.nodes()).map(|k| s2[g.ij(k).1].powi(2)).collect();
        let mut out = vec![0.0; g.nodes()];
        for layer in t.layers_mut() {
            layer.transmembrane_current(&phi, &mut out);
            let mean = |rings: &[usize]| {
                let v: Vec<f64> = rings
                    .iter()
                    .flat_map(|&j| (0..g.n1).map(move |i| g.idx(i, j)))
                    .map(|k| out[k].abs())
                    .collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            let ratio = mean(&inner) / mean(&before);
            assert!(ratio < 0.05, "{}: block/outside {ratio}", layer.kind());
        }
        let t = scn.reference_tissue(&surf).unwrap();
        let g = t.coupling().unwrap().generator();
        assert_eq!(g, &[-0.01, 0.01, 0.01, -0.01]);
        for (key, value, says) in [
            (
                "electro.regional[2].region",
                "\"corpus\"",
                "is not a region or a band",
            ),
            (
                "electro.regional[0].layers",
                "[\"longitudinal\"]",
                "is not a simulated layer",
            ),
            ("electro.regional[1].rate", "0", "must be in (0, 100]"),
        ] {
            let dotted = key.replace('[', ".").replace(']', "");
            let e = refusal("slow-waves", &[&format!("{dotted}={value}")]);
            assert!(e.contains(key) && e.contains(says), "{key}: {e}");
        }
        // Refused: a layer twice, the dimensionless Nagumo cell beside the ICC, a rate factor
        // whose steps exceed the cell's accuracy limit, a block ring one ring wide.
        for (scn, set_to, key, says) in [
            (
                "slow-waves",
                "electro.layers=[\"icc\", \"circular\", \"icc\"]",
                "electro.layers",
                "lists a layer twice",
            ),
            (
                "slow-waves",
                "electro.model=\"nagumo\"",
                "electro.model",
                "dimensionless",
            ),
            (
                "slow-waves",
                "electro.regional.5.rate=100",
                "electro.dt_ms",
                "at the rate factor 100",
            ),
            (
                "slow-waves-block",
                "electro.regional.6.along_cm=[13.0, 13.05]",
                "electro.regional[6].along_cm",
                "needs at least 2",
            ),
        ] {
            let e = refusal(scn, &[set_to]);
            assert!(e.contains(key) && e.contains(says), "{set_to}: {e}");
        }
    }

    /// `slow-waves-depletion`: in the antrum the ICC layer is absent (rate 0, no current
    /// through it, no coupling), everywhere else it is as in `slow-waves`; `absent` on a
    /// muscle layer or with a factor is refused with its key.
    #[test]
    fn icc_depletion_cuts_the_network_out_of_the_antrum() {
        let set = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let small = set(&["grid.around=32", "grid.along=32"]);
        let scn = scenario("slow-waves-depletion", &small);
        let surf = scn.reference_surface().unwrap();
        let mut t = scn.reference_tissue(&surf).unwrap();
        let reference = scenario("slow-waves", &small)
            .reference_tissue(&surf)
            .unwrap();
        let g = surf.grid;
        let name = |k: usize| surf.region_names[surf.region[k] as usize].as_str();
        let antrum: Vec<bool> = (0..g.nodes())
            .map(|k| name(k).starts_with("antrum"))
            .collect();
        assert!(antrum.iter().filter(|&&a| a).count() >= 20);
        let (icc, ref_icc) = (&t.layers()[0], &reference.layers()[0]);
        for (k, &in_antrum) in antrum.iter().enumerate() {
            let want = if in_antrum { 0.0 } else { ref_icc.rates()[k] };
            assert_eq!(icc.rates()[k], want, "node {k} in {}", name(k));
        }
        assert_eq!(t.coupling().unwrap().cut(), antrum.as_slice());
        // No ICC current reaches an antral node, and the muscle's operator is untouched.
        let phi: Vec<f64> = (0..g.nodes()).map(|k| (k as f64 * 0.37).sin()).collect();
        let (mut out, mut want) = (vec![0.0; g.nodes()], vec![0.0; g.nodes()]);
        t.layers_mut()[0].transmembrane_current(&phi, &mut out);
        for k in (0..g.nodes()).filter(|&k| antrum[k]) {
            assert_eq!(out[k], 0.0, "ICC current at antral node {k}");
        }
        let mut reference = reference;
        t.layers_mut()[1].transmembrane_current(&phi, &mut out);
        reference.layers_mut()[1].transmembrane_current(&phi, &mut want);
        assert_eq!(out, want);
        // One step: the antral ICC keep their state, the muscle there is not pulled by them.
        let before = t.layers()[0].phi().to_vec();
        t.step().unwrap();
        for k in (0..g.nodes()).filter(|&k| antrum[k]) {
            assert_eq!(t.layers()[0].phi()[k], before[k]);
        }
        for (set_to, key, says) in [
            (
                "electro.regional.6.layers=[\"circular\"]",
                "electro.regional[6].layers",
                "only the ICC network can be absent",
            ),
            (
                "electro.regional.6.rate=0.5",
                "electro.regional[6].absent",
                "takes no `rate`",
            ),
            (
                // (the two entries with an ICC conductivity factor moved to the muscle)
                "electro.icc.nonlocal=true;electro.regional.2.layers=[\"circular\"];electro.regional.3.layers=[\"circular\"]",
                "electro.regional[6].absent",
                "constant coefficients",
            ),
        ] {
            let sets: Vec<&str> = set_to.split(';').collect();
            let e = refusal("slow-waves-depletion", &sets);
            assert!(e.contains(key) && e.contains(says), "{set_to}: {e}");
        }
    }

    #[test]
    fn a_point_by_angle_and_along_position_is_between_the_nodes_not_at_one() {
        let scn = scenario("cylinder", &[]);
        let surf = scn.reference_surface().unwrap();
        let g = surf.grid;
        let at = |a: f64, s: f64| Location {
            at_deg_cm: Some([a, s]),
            ..Default::default()
        };
        let close = |p: V3, q: V3| norm(sub(p, q)) < 1e-12;
        let (i, j) = (3, 5);
        let (a, s) = (surf.s1_deg[i], surf.s2_cm[j]);
        assert!(close(
            at(a, s).point(&surf, "p").unwrap(),
            surf.x[g.idx(i, j)]
        ));
        // Half-way between two rings: the mid-point of the two nodes (the cylinder is
        // straight along), not either node.
        let mid = 0.5 * (surf.s2_cm[j] + surf.s2_cm[j + 1]);
        let p = at(a, mid).point(&surf, "p").unwrap();
        let m = crate::vec3::scale(
            0.5,
            crate::vec3::add(surf.x[g.idx(i, j)], surf.x[g.idx(i, j + 1)]),
        );
        assert!(close(p, m), "{p:?} {m:?}");
        // A quarter of a column spacing before the seam: 1/4 of the last column, 3/4 of the
        // first.
        let a = 360.0 - 0.25 * 360.0 / g.n1 as f64;
        let p = at(a, s).point(&surf, "p").unwrap();
        let q = crate::vec3::add(
            crate::vec3::scale(0.25, surf.x[g.idx(g.n1 - 1, j)]),
            crate::vec3::scale(0.75, surf.x[g.idx(0, j)]),
        );
        assert!(close(p, q), "{p:?} {q:?}");
        // The end rings and a position outside the surface.
        let smax = *surf.s2_cm.last().unwrap();
        assert!(close(
            at(0.0, smax).point(&surf, "p").unwrap(),
            surf.x[g.idx(0, g.n2 - 1)]
        ));
        assert!(close(at(0.0, 0.0).point(&surf, "p").unwrap(), surf.x[0]));
        let e = at(0.0, smax + 1.0).point(&surf, "probe[2]").unwrap_err();
        assert!(e.to_string().contains("probe[2].at_deg_cm"), "{e}");
    }

    /// The §5.2 default's pacemakers (at 7.5 cm, between rings of every grid here) and
    /// probes, on one 64 × 65 electrical grid reached from three mechanics grids: the same
    /// electrical nodes stimulated and recorded. Located on the mechanics grid, as before,
    /// the pacemakers sat on the ring at 7.70 cm (17 rings) or 7.35 cm (33 rings).
    #[test]
    fn pacemakers_and_probes_do_not_move_when_only_the_mechanics_grid_is_refined() {
        let levels = [(16, 17, 4), (32, 33, 2), (64, 65, 1)];
        let mut seen: Option<(Vec<Vec<usize>>, Vec<usize>)> = None;
        for (around, along, r) in levels {
            let set = [
                format!("grid.around={around}"),
                format!("grid.along={along}"),
                format!("grid.electro_refinement={r}"),
            ];
            let scn = scenario("electromechanical", &set);
            let surf = scn.reference_surface().unwrap();
            let tissue = scn.reference_tissue(&surf).unwrap();
            assert_eq!(tissue.layers()[0].phi().len(), 64 * 65);
            let stimulated: Vec<Vec<usize>> = tissue
                .pacemakers()
                .iter()
                .map(|p| p.nodes.clone())
                .collect();
            let probes: Vec<usize> = scn
                .probe_sites(&surf)
                .unwrap()
                .iter()
                .map(|(_, s)| s.electrical)
                .collect();
            assert!(stimulated.iter().all(|n| !n.is_empty()));
            assert!(!probes.is_empty());
            match &seen {
                None => seen = Some((stimulated, probes)),
                Some((st, pr)) => {
                    assert_eq!(&stimulated, st, "pacemakers at {around} × {along}");
                    assert_eq!(&probes, pr, "probes at {around} × {along}");
                }
            }
        }
    }
}

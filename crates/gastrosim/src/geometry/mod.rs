//! Reference (undeformed) surfaces on the tube grid.
//!
//! Every surface is a map `(θ, t) ↦ X` from the angle around (θ ∈ [0, 2π), periodic; node
//! `i` at θ = 2π i / n1) and an along-parameter `t ∈ [0, 1]` (ring `j`) to a point in cm.
//! Fibres follow the grid lines: the circular layer along θ (s̃1), the longitudinal layer
//! along t (s̃2). Rings are placed at equal *mean meridian arc length*, so cells are close to
//! square wherever the cross-section changes fast (the fundus dome, sphere caps).

pub mod mesh;
mod spline;
mod stomach;

pub use mesh::{MeshError, MeshOptions, MeshSurface, TriMesh};
pub use stomach::{StomachShape, DEFAULT_STOMACH_NODES_MM};

use crate::grid::Grid;
use crate::vec3::{cross, dot, norm, sub, V3};
use std::f64::consts::PI;

/// A named band of the along-coordinate: nodes with along-fraction `≤ upto` (and above the
/// previous band) belong to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Band name, e.g. `"body"`.
    pub name: String,
    /// Upper bound of the band as a fraction of the along-coordinate, in (0, 1].
    pub upto: f64,
}

/// How regions are formed from bands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sides {
    /// One region per band.
    None,
    /// Each band crossed with greater/lesser curvature (cos θ ≥ 0 → greater) and
    /// anterior/posterior (sin θ ≥ 0 → anterior): four regions per band.
    Quadrants,
}

/// The reference surface with everything derived from it that later stages need.
#[derive(Debug, Clone)]
pub struct ReferenceSurface {
    /// The grid.
    pub grid: Grid,
    /// Reference node positions (cm), index `i + n1·j`.
    pub x: Vec<V3>,
    /// Around-coordinate of each column: angle from the θ = 0 line (deg).
    pub s1_deg: Vec<f64>,
    /// Along-coordinate of each ring (cm): centreline / axial arc length from the start ring.
    pub s2_cm: Vec<f64>,
    /// Region id of each node.
    pub region: Vec<u16>,
    /// Region names, indexed by id.
    pub region_names: Vec<String>,
    /// Unit axis of each end ring (start, end), pointing from the start to the end of the
    /// tube: the direction a sliding end ring may move along.
    pub end_axis: [V3; 2],
    /// The coordinates and ends in words, for figures.
    pub words: SurfaceWords,
}

/// A surface's coordinates and end rings in words: the stomach's anatomy, or the plain
/// words of a cylinder, sphere or surface of revolution (`docs/naming.md`, rule 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SurfaceWords {
    /// Axis label of the angle around (deg).
    pub around: &'static str,
    /// Axis label of the distance along (cm).
    pub along: &'static str,
    /// Where the angle starts, for captions (`0° = …`).
    pub angle_origin: &'static str,
    /// The end rings (t = 0, t = 1).
    pub ends: [&'static str; 2],
}

impl SurfaceWords {
    /// The words of a surface without anatomy.
    pub const PLAIN: Self = Self {
        around: "angle from the start meridian (deg)",
        along: "distance along the axis from the start ring (cm)",
        angle_origin: "start meridian",
        ends: ["start ring", "end ring"],
    };
    /// The stomach's words.
    pub const STOMACH: Self = Self {
        around: "angle from the greater curvature (deg)",
        along: "distance along the centreline from the cardia (cm)",
        angle_origin: "greater curvature",
        ends: ["cardia", "pylorus"],
    };
}

/// Errors found while building a reference surface.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// The mapped surface folds over itself or degenerates.
    #[error("geometry folds or degenerates at ring {ring} of {rings} (node {node}): {why}")]
    Folded {
        /// Ring index.
        ring: usize,
        /// Number of rings.
        rings: usize,
        /// Node index around.
        node: usize,
        /// Explanation.
        why: String,
    },
    /// The meridian profile of a surface of revolution is unusable.
    #[error("profile {value}: {why}")]
    Profile {
        /// The profile as given.
        value: String,
        /// What is wrong.
        why: String,
    },
    /// The scaffold nodes of the stomach shape are unusable.
    #[error("{count} stomach nodes: {why}")]
    StomachNodes {
        /// Number of nodes given.
        count: usize,
        /// What is wrong.
        why: String,
    },
}

/// A parametric surface `(θ, t) ↦ X` with its own axis-length measure.
pub trait SurfaceMap: Sync {
    /// Point at angle `theta` (rad) and along-parameter `t ∈ [0, 1]`.
    fn point(&self, theta: f64, t: f64) -> V3;
    /// Along-coordinate (cm) reported for parameter `t` (centreline or axial arc length).
    fn along_cm(&self, t: f64) -> f64;
    /// Along-fraction in [0, 1] used to assign bands (defaults to `along_cm / along_cm(1)`).
    fn along_fraction(&self, t: f64) -> f64 {
        self.along_cm(t) / self.along_cm(1.0)
    }
    /// The coordinates and ends in words.
    fn words(&self) -> SurfaceWords {
        SurfaceWords::PLAIN
    }
    /// The surface on `grid` with the three regions `proximal`, `middle`, `distal`
    /// ([`build`] with [`thirds`] and no sides).
    fn surface(&self, grid: Grid) -> Result<ReferenceSurface, GeometryError>
    where
        Self: Sized,
    {
        build(self, grid, &thirds(), Sides::None)
    }
}

/// Sample a map on the grid, with rings at equal mean meridian arc length.
pub fn build<M: SurfaceMap>(
    map: &M,
    grid: Grid,
    bands: &[Band],
    sides: Sides,
) -> Result<ReferenceSurface, GeometryError> {
    let (n1, n2) = (grid.n1, grid.n2);
    let ts = equal_meridian_parameters(map, n2);
    let thetas: Vec<f64> = (0..n1).map(|i| 2.0 * PI * i as f64 / n1 as f64).collect();
    let mut x = Vec::with_capacity(grid.nodes());
    for &t in &ts {
        for &th in &thetas {
            x.push(map.point(th, t));
        }
    }
    let s2_cm: Vec<f64> = ts.iter().map(|&t| map.along_cm(t)).collect();
    let s1_deg: Vec<f64> = thetas.iter().map(|t| t.to_degrees()).collect();

    // Regions.
    let mut region_names = Vec::new();
    for b in bands {
        match sides {
            Sides::None => region_names.push(b.name.clone()),
            Sides::Quadrants => {
                for side in [
                    "greater-anterior",
                    "greater-posterior",
                    "lesser-anterior",
                    "lesser-posterior",
                ] {
                    region_names.push(format!("{}-{}", b.name, side));
                }
            }
        }
    }
    let mut region = vec![0u16; grid.nodes()];
    for (j, &t) in ts.iter().enumerate() {
        let f = map.along_fraction(t);
        let band = bands
            .iter()
            .position(|b| f <= b.upto + 1e-12)
            .unwrap_or(bands.len() - 1);
        for (i, &th) in thetas.iter().enumerate() {
            let id = match sides {
                Sides::None => band,
                Sides::Quadrants => {
                    // Half-open quarter turns, so every node has exactly one side.
                    let eps = 1e-12;
                    let greater = th < 0.5 * PI - eps || th >= 1.5 * PI - eps;
                    let anterior = th < PI - eps;
                    band * 4
                        + match (greater, anterior) {
                            (true, true) => 0,
                            (true, false) => 1,
                            (false, true) => 2,
                            (false, false) => 3,
                        }
                }
            };
            region[i + n1 * j] = id as u16;
        }
    }

    let ring_centre = |j: usize| -> V3 {
        let mut c = [0.0; 3];
        for i in 0..n1 {
            crate::vec3::add_to(&mut c, x[i + n1 * j]);
        }
        crate::vec3::scale(1.0 / n1 as f64, c)
    };
    let c0 = ring_centre(0);
    let c1 = ring_centre(1);
    let cm = ring_centre(n2 - 2);
    let ce = ring_centre(n2 - 1);
    let unit = |v: V3| crate::vec3::scale(1.0 / norm(v).max(1e-300), v);
    let end_axis = [unit(sub(c1, c0)), unit(sub(ce, cm))];

    let surf = ReferenceSurface {
        grid,
        x,
        s1_deg,
        s2_cm,
        region,
        region_names,
        end_axis,
        words: map.words(),
    };
    surf.check_orientation()?;
    Ok(surf)
}

/// Parameters `t_j` (j = 0..n2) such that the mean meridian arc length between rings is equal.
pub(crate) fn equal_meridian_parameters<M: SurfaceMap>(map: &M, n2: usize) -> Vec<f64> {
    const SAMPLES: usize = 4096;
    const ANGLES: usize = 48;
    let mut cum = vec![0.0; SAMPLES + 1];
    let mut prev: Vec<V3> = (0..ANGLES)
        .map(|a| map.point(2.0 * PI * a as f64 / ANGLES as f64, 0.0))
        .collect();
    for s in 1..=SAMPLES {
        let t = s as f64 / SAMPLES as f64;
        let mut len = 0.0;
        for (a, p) in prev.iter_mut().enumerate() {
            let q = map.point(2.0 * PI * a as f64 / ANGLES as f64, t);
            len += norm(sub(q, *p));
            *p = q;
        }
        cum[s] = cum[s - 1] + len / ANGLES as f64;
    }
    let total = cum[SAMPLES];
    let mut ts = Vec::with_capacity(n2);
    let mut s = 0;
    for j in 0..n2 {
        let target = total * j as f64 / (n2 - 1) as f64;
        while s < SAMPLES && cum[s + 1] < target {
            s += 1;
        }
        let t = if j == 0 {
            0.0
        } else if j == n2 - 1 {
            1.0
        } else {
            let seg = (cum[s + 1] - cum[s]).max(1e-300);
            (s as f64 + ((target - cum[s]) / seg).clamp(0.0, 1.0)) / SAMPLES as f64
        };
        ts.push(t);
    }
    ts
}

impl ReferenceSurface {
    /// Check that every cell corner has a normal pointing away from its ring's centre and a
    /// non-degenerate metric: a folded or inside-out surface is rejected.
    fn check_orientation(&self) -> Result<(), GeometryError> {
        let g = self.grid;
        let (n1, n2) = (g.n1, g.n2);
        for j in 0..n2 {
            let mut c = [0.0; 3];
            for i in 0..n1 {
                crate::vec3::add_to(&mut c, self.x[g.idx(i, j)]);
            }
            let c = crate::vec3::scale(1.0 / n1 as f64, c);
            for i in 0..n1 {
                let k = g.idx(i, j);
                let e1 = sub(self.x[g.idx(i + 1, j)], self.x[g.idx(i + n1 - 1, j)]);
                let e2 = if j + 1 < n2 {
                    sub(self.x[g.idx(i, j + 1)], self.x[k])
                } else {
                    sub(self.x[k], self.x[g.idx(i, j - 1)])
                };
                let n = cross(e1, e2);
                let area = norm(n);
                let scale = norm(e1) * norm(e2);
                if area.is_nan() || area <= 1e-9 * scale || !area.is_finite() {
                    return Err(GeometryError::Folded {
                        ring: j,
                        rings: n2,
                        node: i,
                        why: "degenerate cell (zero area)".into(),
                    });
                }
                if dot(n, sub(self.x[k], c)) <= 0.0 {
                    return Err(GeometryError::Folded {
                        ring: j,
                        rings: n2,
                        node: i,
                        why: "surface normal points inwards: a cross-section is wider than the centreline's radius of curvature, or the profile turns back".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Reference area (cm²) attributed to each node: a quarter of each adjacent cell's
    /// corner-quadrature area (the same measure as the energy of [`crate::mechanics`]).
    pub fn nodal_areas(&self) -> Vec<f64> {
        crate::surface::nodal_areas(self.grid, &self.x)
    }

    /// Enclosed volume (cm³) of the reference surface, caps included.
    pub fn volume(&self) -> f64 {
        crate::surface::enclosed_volume_grad(self.grid, &self.x, crate::surface::centroid(&self.x))
            .0
            .abs()
    }
}

/// A circular cylinder of radius `r` and length `l` along +z, starting at z = 0.
#[derive(Debug, Clone, Copy)]
pub struct Cylinder {
    /// Radius (cm).
    pub radius: f64,
    /// Length (cm).
    pub length: f64,
}

impl Cylinder {
    /// A cylinder of `radius` and `length` (cm).
    pub fn new(radius: f64, length: f64) -> Self {
        Self { radius, length }
    }
}

impl SurfaceMap for Cylinder {
    fn point(&self, theta: f64, t: f64) -> V3 {
        [
            self.radius * theta.cos(),
            self.radius * theta.sin(),
            self.length * t,
        ]
    }
    fn along_cm(&self, t: f64) -> f64 {
        self.length * t
    }
}

/// A surface of revolution about +z from a piecewise-linear meridian profile `(z, r)` (cm),
/// interpolated linearly in meridian arc length.
#[derive(Debug, Clone)]
pub struct Revolution {
    profile: Vec<(f64, f64)>,
    cum: Vec<f64>,
}

impl Revolution {
    /// Build from at least two `(z, r)` points with `r > 0` and distinct consecutive points.
    pub fn new(profile: Vec<(f64, f64)>) -> Result<Self, GeometryError> {
        let bad = |why: &str| GeometryError::Profile {
            value: format!("{profile:?}"),
            why: why.into(),
        };
        if profile.len() < 2 {
            return Err(bad("needs at least two [z, r] points"));
        }
        if profile
            .iter()
            .any(|&(z, r)| !z.is_finite() || !r.is_finite() || r <= 0.0)
        {
            return Err(bad("every z must be finite and every r finite and > 0"));
        }
        let mut cum = vec![0.0];
        for w in profile.windows(2) {
            let d = ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt();
            if d <= 0.0 {
                return Err(bad("consecutive points must differ"));
            }
            cum.push(cum.last().unwrap() + d);
        }
        Ok(Self { profile, cum })
    }
    fn zr(&self, t: f64) -> (f64, f64) {
        let s = t.clamp(0.0, 1.0) * self.cum.last().unwrap();
        let k = self
            .cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.cum.len() - 1);
        let f = (s - self.cum[k - 1]) / (self.cum[k] - self.cum[k - 1]);
        let (a, b) = (self.profile[k - 1], self.profile[k]);
        (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    }
}

impl SurfaceMap for Revolution {
    fn point(&self, theta: f64, t: f64) -> V3 {
        let (z, r) = self.zr(t);
        [r * theta.cos(), r * theta.sin(), z]
    }
    fn along_cm(&self, t: f64) -> f64 {
        t.clamp(0.0, 1.0) * self.cum.last().unwrap()
    }
}

/// A sphere of radius `radius` about the origin with two polar openings of radius
/// `opening` (the clamped rings), parameterised by polar angle.
#[derive(Debug, Clone, Copy)]
pub struct Sphere {
    /// Sphere radius (cm).
    pub radius: f64,
    /// Radius of the two polar openings (cm), `0 < opening < radius`.
    pub opening: f64,
}

impl Sphere {
    /// A sphere of `radius` with polar openings of `opening` (cm).
    pub fn new(radius: f64, opening: f64) -> Self {
        Self { radius, opening }
    }
    /// Polar angle of the start ring.
    pub fn phi0(&self) -> f64 {
        (self.opening / self.radius).asin()
    }
    /// Exact volume enclosed by the sphere zone and the two flat caps (cm³).
    pub fn exact_volume(&self) -> f64 {
        let h = self.radius * self.phi0().cos();
        PI * (2.0 * self.radius * self.radius * h - 2.0 * h.powi(3) / 3.0)
    }
    /// Exact area of the sphere zone (cm², caps excluded).
    pub fn exact_area(&self) -> f64 {
        let h = self.radius * self.phi0().cos();
        2.0 * PI * self.radius * 2.0 * h
    }
}

impl SurfaceMap for Sphere {
    fn point(&self, theta: f64, t: f64) -> V3 {
        let p0 = self.phi0();
        let phi = p0 + t * (PI - 2.0 * p0);
        let r = self.radius * phi.sin();
        [r * theta.cos(), r * theta.sin(), -self.radius * phi.cos()]
    }
    fn along_cm(&self, t: f64) -> f64 {
        t * self.radius * (PI - 2.0 * self.phi0())
    }
}

/// Three equal bands (`proximal`, `middle`, `distal`) for tubes without anatomy.
pub fn thirds() -> Vec<Band> {
    vec![
        Band {
            name: "proximal".into(),
            upto: 1.0 / 3.0,
        },
        Band {
            name: "middle".into(),
            upto: 2.0 / 3.0,
        },
        Band {
            name: "distal".into(),
            upto: 1.0,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_rings_equally_spaced_and_regions_assigned() {
        let g = Grid::new(16, 10);
        let s = Cylinder::new(2.0, 9.0).surface(g).unwrap();
        for j in 0..10 {
            assert!((s.x[g.idx(3, j)][2] - j as f64).abs() < 1e-9);
        }
        assert_eq!(s.region_names, vec!["proximal", "middle", "distal"]);
        assert_eq!(s.region[g.idx(0, 0)], 0);
        assert_eq!(s.region[g.idx(0, 5)], 1);
        assert_eq!(s.region[g.idx(0, 9)], 2);
        assert!((s.end_axis[0][2] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn inside_out_surface_is_rejected() {
        // A profile that turns back on itself makes the normals point inwards.
        let rev = Revolution::new(vec![(0.0, 1.0), (1.0, 3.0), (0.2, 3.5), (3.0, 1.0)]).unwrap();
        let err = rev.surface(Grid::new(16, 40)).unwrap_err();
        assert!(matches!(err, GeometryError::Folded { .. }), "{err}");
    }

    #[test]
    fn quadrant_regions_cover_four_sides() {
        let g = Grid::new(8, 4);
        let s = build(
            &Cylinder {
                radius: 1.0,
                length: 1.0,
            },
            g,
            &thirds(),
            Sides::Quadrants,
        )
        .unwrap();
        assert_eq!(s.region_names.len(), 12);
        // θ = 0 (greater, anterior), θ = 90° anterior, 180° lesser, 270° posterior.
        assert_eq!(
            s.region_names[s.region[g.idx(0, 1)] as usize],
            "proximal-greater-anterior"
        );
        assert_eq!(
            s.region_names[s.region[g.idx(3, 1)] as usize],
            "proximal-lesser-anterior"
        );
        assert_eq!(
            s.region_names[s.region[g.idx(5, 1)] as usize],
            "proximal-lesser-posterior"
        );
        assert_eq!(
            s.region_names[s.region[g.idx(7, 1)] as usize],
            "proximal-greater-posterior"
        );
    }
}

//! A triangulated tube (a segmentation's surface, another tool's mesh) as a [`SurfaceMap`].
//!
//! The parametrisation, in the order it is built (`docs/geometry.md`):
//!
//! 1. the checks of [`topology`]: one connected, orientable, manifold surface with two
//!    boundary loops (the start ring and the end ring) and no handles, oriented outwards;
//! 2. the along-coordinate `u`: harmonic, `Δu = 0` with the cotangent Laplacian, `u = 0` on
//!    the start loop and `u = 1` on the end loop. On a surface of annulus type such a
//!    function has no critical point, so each level set `u = c` is one closed loop;
//! 3. `levels + 1` level loops `u = k / levels`, each traced through the triangles it crosses
//!    (the two end loops are the boundary loops), run in the direction `∇u × n`;
//! 4. the centreline through the loops' centroids, and on each loop the angle origin: where
//!    the loop crosses the half-plane from its centroid towards the greater curvature. That
//!    direction is the in-plane normal of the centreline's best-fit plane on its convex side,
//!    or, with a landmark point, the landmark's direction from the centroid;
//! 5. the angle around each loop proportional to arc length from the origin, so that a map
//!    point `(θ, t)` is the point a fraction `θ / 2π` of the way around the loop at `u = t`
//!    (linear between neighbouring loops).
//!
//! [`crate::geometry::build`] then places the grid's rings at equal mean meridian arc length
//! as for every other surface.

mod harmonic;
mod tessellate;
mod topology;

pub use tessellate::{tessellate, Tessellation};

use super::{SurfaceMap, SurfaceWords};
use crate::vec3::{add_to, axpy, cross, dot, norm, scale, sub, V3};
use std::f64::consts::PI;

/// A triangle mesh: vertex positions (cm) and triangles as vertex indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (cm).
    pub vertices: Vec<V3>,
    /// Triangles, three vertex indices each.
    pub triangles: Vec<[usize; 3]>,
    /// Per-vertex scalar arrays of the file (name, one value per vertex), e.g. region labels.
    pub point_data: Vec<(String, Vec<f64>)>,
}

/// The most triangles a mesh may have (a dense segmentation has 10⁵–10⁶).
pub const MAX_TRIANGLES: usize = 4_000_000;

/// What is wrong with a mesh, in words that say where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// No triangles.
    #[error("the mesh has no triangles")]
    Empty,
    /// Too many triangles.
    #[error("the mesh has {triangles} triangles; at most {MAX_TRIANGLES} (decimate it, e.g. with ParaView's Decimate filter)")]
    TooLarge {
        /// Number of triangles.
        triangles: usize,
    },
    /// A triangle names a vertex that does not exist.
    #[error("triangle {triangle} names vertex {index}, but the mesh has {vertices} vertices (counting from 0)")]
    BadIndex {
        /// Triangle (file order, from 0).
        triangle: usize,
        /// The index it names.
        index: usize,
        /// Number of vertices.
        vertices: usize,
    },
    /// A vertex has a non-finite coordinate.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// Vertex (file order, from 0).
        vertex: usize,
    },
    /// A triangle has no area.
    #[error("triangle {triangle} (vertices {corners:?}) is degenerate: area {area_cm2:.3e} cm² (remove it, e.g. with MeshLab's 'Remove Zero Area Faces')")]
    Degenerate {
        /// Triangle (file order, from 0).
        triangle: usize,
        /// Its area (cm²).
        area_cm2: f64,
        /// Its vertices (file order).
        corners: [usize; 3],
    },
    /// An edge with more than two triangles.
    #[error("non-manifold edge {edge}: shared by {triangles} triangles (at most 2)")]
    NonManifoldEdge {
        /// The edge's two vertices in words.
        edge: String,
        /// Number of triangles on it.
        triangles: usize,
    },
    /// A vertex where the surface pinches (two boundary arcs meet).
    #[error("non-manifold {vertex}: more than one boundary arc passes through it")]
    NonManifoldVertex {
        /// The vertex in words.
        vertex: String,
    },
    /// The surface cannot be oriented (a Möbius band, or a fold through itself).
    #[error("the surface is not orientable: triangle {triangle} and its neighbour {neighbour} cannot both face out")]
    NotOrientable {
        /// Triangle (file order, from 0).
        triangle: usize,
        /// A neighbour (file order, from 0).
        neighbour: usize,
    },
    /// Inverted triangles: their normals point the other way from their neighbours'.
    #[error("{count} triangle(s) are inverted against their neighbours (the first: triangle {first}); make the normals consistent, e.g. with MeshLab's 'Re-Orient all faces coherently'")]
    Inverted {
        /// How many.
        count: usize,
        /// The first (file order, from 0).
        first: usize,
    },
    /// More than one connected piece.
    #[error("the mesh has {} connected components (triangles in each: {sizes:?}); keep the stomach only, e.g. with ParaView's Connectivity filter", .sizes.len())]
    Components {
        /// Triangles in each component, largest first.
        sizes: Vec<usize>,
    },
    /// Not two boundary loops.
    #[error("not a tube: {}", describe_loops(.loops))]
    NotATube {
        /// Vertices on each boundary loop.
        loops: Vec<usize>,
    },
    /// Two boundary loops but handles.
    #[error("not a tube: two openings, but the Euler characteristic is {euler} (a tube has 0: the surface has handles or tunnels)")]
    Handles {
        /// V − E + F.
        euler: i64,
    },
    /// The harmonic solve failed.
    #[error("the harmonic along-coordinate: {why}")]
    Harmonic {
        /// What failed.
        why: String,
    },
    /// A level set of the harmonic coordinate is not one loop.
    #[error("the level u = {level:.4} of the harmonic along-coordinate is {loops} loops, not one: the mesh has obtuse triangles that break the discrete maximum principle there (remesh it isotropically, e.g. with MeshLab's 'Remeshing: Isotropic Explicit Remeshing')")]
    Saddle {
        /// The level.
        level: f64,
        /// Number of loops found.
        loops: usize,
    },
    /// No greater curvature to find.
    #[error("the tube's centreline is straight (its bend is {bend:.2e} of its length), so there is no greater curvature to start the angle at: give geometry.angle_origin_cm, a point on the side where the angle starts")]
    Straight {
        /// Second over first principal extent of the centreline.
        bend: f64,
    },
    /// The landmark does not give a direction.
    #[error("geometry.angle_origin_cm lies on the centreline at the level u = {level:.3}: it must be off to one side of every cross-section")]
    OriginOnAxis {
        /// The level.
        level: f64,
    },
    /// The region array is not in the file.
    #[error("geometry.region_array = {name}: the file has no such per-vertex array (it has: {available})")]
    NoRegionArray {
        /// The name asked for.
        name: String,
        /// The arrays the file has.
        available: String,
    },
    /// A region label is not an integer.
    #[error("geometry.region_array = {name}: vertex {vertex} has the label {value}, not an integer in 0 … 65535")]
    BadLabel {
        /// The array.
        name: String,
        /// Vertex (file order, from 0).
        vertex: usize,
        /// Its value.
        value: f64,
    },
    /// Long triangles crossing too many levels.
    #[error("the mesh's triangles cross {crossings} level loops in all (at most {MAX_CROSSINGS}): it has long, thin triangles spanning the tube; remesh it isotropically (e.g. MeshLab's 'Remeshing: Isotropic Explicit Remeshing')")]
    TooManyCrossings {
        /// Level crossings of all triangles.
        crossings: u64,
    },
    /// The mesh is too coarse for the grid.
    #[error("the mesh is too coarse for the grid: its median edge is {median_edge_cm:.3} cm against a grid spacing of {spacing_cm:.3} cm (at most {MAX_EDGE_PER_SPACING} × the spacing; refine the mesh, e.g. with MeshLab's 'Subdivision Surfaces: Loop', or use a coarser grid)")]
    TooCoarse {
        /// Median edge of the mesh (cm).
        median_edge_cm: f64,
        /// The grid's smaller mean spacing (cm).
        spacing_cm: f64,
    },
}

/// The most level crossings (triangle × level) traced: 3·10⁷, about 2 GB of segments.
pub const MAX_CROSSINGS: u64 = 30_000_000;

/// The longest median mesh edge allowed, in grid spacings.
pub const MAX_EDGE_PER_SPACING: f64 = 1.5;

fn describe_loops(loops: &[usize]) -> String {
    match loops.len() {
        0 => "the surface is closed (no boundary loop); cut it open at the cardia and at the pylorus, e.g. with ParaView's Clip filter".into(),
        1 => "the surface has one opening; a tube has two (the cardia and the pylorus)".into(),
        n => format!(
            "the surface has {n} openings (vertices on each: {loops:?}); a tube has two, the cardia and the pylorus: close the others (holes), e.g. with MeshLab's 'Close Holes'"
        ),
    }
}

/// How the mesh is parametrised.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshOptions {
    /// A point (cm) near the start ring: the boundary loop whose centroid is nearer is the
    /// start. Default: the loop with the lowest-numbered vertex.
    pub start: Option<V3>,
    /// A point (cm) on the side where the angle starts. Default: the convex side of the
    /// centreline's bend (the greater curvature).
    pub angle_origin: Option<V3>,
    /// Number of level loops (default 1024).
    pub levels: Option<usize>,
    /// Use the stomach's words (cardia, pylorus, greater curvature).
    pub anatomy: bool,
    /// Take the regions from this per-vertex array of integer labels.
    pub region_array: Option<String>,
}

/// What the parametrisation found, for the log.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReport {
    /// Vertices used.
    pub vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Median edge length (cm).
    pub median_edge_cm: f64,
    /// Centreline length (cm).
    pub centreline_cm: f64,
    /// How the angle origin was found, in words.
    pub angle_origin: String,
}

impl MeshReport {
    /// The report in one line.
    pub fn line(&self) -> String {
        format!(
            "{} vertices, {} triangles, median edge {:.3} cm, centreline {:.2} cm; angle origin: {}",
            self.vertices, self.triangles, self.median_edge_cm, self.centreline_cm, self.angle_origin
        )
    }
}

/// One level loop: points, cumulative arc length (closed), and the arc length of θ = 0.
#[derive(Debug, Clone)]
struct Level {
    pts: Vec<V3>,
    cum: Vec<f64>,
    origin: f64,
}

impl Level {
    fn new(pts: Vec<V3>) -> Self {
        let n = pts.len();
        let mut cum = Vec::with_capacity(n + 1);
        cum.push(0.0);
        for k in 0..n {
            let d = norm(sub(pts[(k + 1) % n], pts[k]));
            cum.push(cum[k] + d);
        }
        Self {
            pts,
            cum,
            origin: 0.0,
        }
    }
    fn length(&self) -> f64 {
        *self.cum.last().unwrap()
    }
    /// The point at arc length `s` (any real; wraps).
    fn at_arc(&self, s: f64) -> V3 {
        let len = self.length();
        let s = s.rem_euclid(len);
        let k = self
            .cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.pts.len())
            - 1;
        let seg = self.cum[k + 1] - self.cum[k];
        let f = if seg > 0.0 {
            (s - self.cum[k]) / seg
        } else {
            0.0
        };
        let (a, b) = (self.pts[k], self.pts[(k + 1) % self.pts.len()]);
        axpy(a, f, sub(b, a))
    }
    fn at_angle(&self, theta: f64) -> V3 {
        self.at_arc(self.origin + theta.rem_euclid(2.0 * PI) / (2.0 * PI) * self.length())
    }
    /// Arc-length-weighted centroid.
    fn centroid(&self) -> V3 {
        let n = self.pts.len();
        let mut c = [0.0; 3];
        for k in 0..n {
            let (a, b) = (self.pts[k], self.pts[(k + 1) % n]);
            add_to(&mut c, scale(0.5 * norm(sub(b, a)), crate::vec3::add(a, b)));
        }
        scale(1.0 / self.length().max(1e-300), c)
    }
}

/// A parametrised triangulated tube.
#[derive(Debug, Clone)]
pub struct MeshSurface {
    levels: Vec<Level>,
    along: Vec<f64>,
    median_edge: f64,
    anatomy: bool,
    report: MeshReport,
    /// The vertices and their labels, when the regions come from a label array.
    labelled: Option<(Vec<V3>, Vec<u16>)>,
}

impl MeshSurface {
    /// Check and parametrise `mesh`.
    pub fn new(mesh: &TriMesh, opts: &MeshOptions) -> Result<Self, MeshError> {
        if mesh.triangles.len() > MAX_TRIANGLES {
            return Err(MeshError::TooLarge {
                triangles: mesh.triangles.len(),
            });
        }
        let tube = topology::check(mesh, opts.start)?;
        let labelled = match &opts.region_array {
            None => None,
            Some(name) => Some(labels(mesh, &tube, name)?),
        };
        let u = harmonic::along_coordinate(&tube)?;
        let m = opts.levels.unwrap_or(1024).max(2);
        let mut levels = trace_levels(&tube, &u, m)?;
        let centres: Vec<V3> = levels.iter().map(Level::centroid).collect();
        let mut along = vec![0.0];
        for k in 1..centres.len() {
            along.push(along[k - 1] + norm(sub(centres[k], centres[k - 1])));
        }
        let words = place_origins(&mut levels, &centres, opts.angle_origin)?;
        let report = MeshReport {
            vertices: tube.vertices.len(),
            triangles: tube.triangles.len(),
            median_edge_cm: tube.median_edge,
            centreline_cm: *along.last().unwrap(),
            angle_origin: words,
        };
        Ok(Self {
            levels,
            along,
            median_edge: tube.median_edge,
            anatomy: opts.anatomy,
            report,
            labelled,
        })
    }

    /// The regions of the grid nodes `x` from the file's labels (the label of the nearest
    /// vertex; regions named `label-<value>` in increasing order of the value), or `None`
    /// without a label array.
    pub fn label_regions(&self, x: &[V3]) -> Option<(Vec<u16>, Vec<String>)> {
        let (verts, labels) = self.labelled.as_ref()?;
        let mut values: Vec<u16> = labels.clone();
        values.sort_unstable();
        values.dedup();
        let names = values.iter().map(|v| format!("label-{v}")).collect();
        let index = |l: u16| values.binary_search(&l).unwrap_or(0) as u16;
        let near = Nearest::new(verts, self.median_edge);
        Some((
            x.iter().map(|p| index(labels[near.find(*p)])).collect(),
            names,
        ))
    }

    /// What the parametrisation found.
    pub fn report(&self) -> &MeshReport {
        &self.report
    }

    /// Refuse a grid whose spacing (the smaller of the mean spacings around and along, cm)
    /// is much finer than the mesh's edges: the grid would resolve the facets.
    pub fn check_spacing(&self, spacing_cm: f64) -> Result<(), MeshError> {
        if self.median_edge > MAX_EDGE_PER_SPACING * spacing_cm {
            return Err(MeshError::TooCoarse {
                median_edge_cm: self.median_edge,
                spacing_cm,
            });
        }
        Ok(())
    }

    fn level_at(&self, t: f64) -> (usize, f64) {
        let m = self.levels.len() - 1;
        let x = t.clamp(0.0, 1.0) * m as f64;
        let k = (x.floor() as usize).min(m - 1);
        (k, x - k as f64)
    }
}

impl SurfaceMap for MeshSurface {
    fn point(&self, theta: f64, t: f64) -> V3 {
        let (k, f) = self.level_at(t);
        let a = self.levels[k].at_angle(theta);
        let b = self.levels[k + 1].at_angle(theta);
        axpy(a, f, sub(b, a))
    }
    fn along_cm(&self, t: f64) -> f64 {
        let (k, f) = self.level_at(t);
        self.along[k] + f * (self.along[k + 1] - self.along[k])
    }
    fn words(&self) -> SurfaceWords {
        if self.anatomy {
            SurfaceWords::STOMACH
        } else {
            SurfaceWords::PLAIN
        }
    }
}

/// The loops `u = k / m`, k = 0..=m: the boundary loops at the ends, traced loops between,
/// every one running along `∇u × n`.
fn trace_levels(tube: &Tube, u: &[f64], m: usize) -> Result<Vec<Level>, MeshError> {
    let x = &tube.vertices;
    // Segments (level, from-edge, to-edge, from-point).
    type Key = (usize, usize);
    // Count the crossings before allocating for them.
    let range = |tri: &[usize; 3]| {
        let uv = tri.map(|v| u[v]);
        let lo = uv.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = uv.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let k0 = ((lo * m as f64).floor() as i64).max(1);
        let k1 = ((hi * m as f64).floor() as i64 + 1).min(m as i64 - 1);
        (k0, k1)
    };
    let crossings: u64 = tube
        .triangles
        .iter()
        .map(|t| {
            let (k0, k1) = range(t);
            (k1 - k0 + 1).max(0) as u64
        })
        .sum();
    if crossings > MAX_CROSSINGS {
        return Err(MeshError::TooManyCrossings { crossings });
    }
    let mut segs: Vec<(usize, Key, Key, V3)> = Vec::with_capacity(crossings as usize);
    for tri in &tube.triangles {
        // One level either side of the range: whether a level crosses is decided below by
        // the same comparison `u ≥ k / m` for both triangles of an edge, not by `u · m`.
        let (k0, k1) = range(tri);
        if k1 < k0 {
            continue;
        }
        for k in k0..=k1 {
            let level = k as f64 / m as f64;
            // Walking the (outward, counter-clockwise) triangle, the loop enters it on the edge
            // that leaves the side u ≥ level and leaves it on the edge that returns: that runs
            // along ∇u × n, decided by the comparisons alone, so that a segment of zero length
            // (a vertex exactly on the level) is oriented like its neighbours.
            let (mut from, mut to) = (None, None);
            for e in 0..3 {
                let (p, q) = (tri[e], tri[(e + 1) % 3]);
                let (ap, aq) = (u[p] >= level, u[q] >= level);
                if ap != aq {
                    let f = (level - u[p]) / (u[q] - u[p]);
                    let cut = ((p.min(q), p.max(q)), axpy(x[p], f, sub(x[q], x[p])));
                    if ap {
                        from = Some(cut);
                    } else {
                        to = Some(cut);
                    }
                }
            }
            let (Some(from), Some(to)) = (from, to) else {
                continue;
            };
            segs.push((k as usize, from.0, to.0, from.1));
        }
    }
    segs.sort_unstable_by_key(|p| (p.0, p.1));

    let mut levels = Vec::with_capacity(m + 1);
    levels.push(Level::new(tube.loops[0].iter().map(|&v| x[v]).collect()));
    let mut lo = 0;
    for k in 1..m {
        let mut hi = lo;
        while hi < segs.len() && segs[hi].0 == k {
            hi += 1;
        }
        let level = &segs[lo..hi];
        let loops_err = |loops| MeshError::Saddle {
            level: k as f64 / m as f64,
            loops,
        };
        if level.is_empty() {
            return Err(loops_err(0));
        }
        let mut pts = Vec::with_capacity(level.len());
        let mut s = 0;
        loop {
            pts.push(level[s].3);
            let to = level[s].2;
            match level.binary_search_by(|p| p.1.cmp(&to)) {
                Ok(n) => s = n,
                Err(_) => return Err(loops_err(2)),
            }
            if s == 0 || pts.len() > level.len() {
                break;
            }
        }
        if pts.len() != level.len() {
            // The first loop does not hold every segment: count the loops.
            let mut seen = vec![false; level.len()];
            let mut loops = 0;
            for first in 0..level.len() {
                if seen[first] {
                    continue;
                }
                loops += 1;
                let mut s = first;
                while !seen[s] {
                    seen[s] = true;
                    let to = level[s].2;
                    s = level.binary_search_by(|p| p.1.cmp(&to)).unwrap_or(first);
                }
            }
            return Err(loops_err(loops.max(2)));
        }
        levels.push(Level::new(pts));
        lo = hi;
    }
    // The end loop's boundary edges run against ∇u × n.
    levels.push(Level::new(
        tube.loops[1].iter().rev().map(|&v| x[v]).collect(),
    ));
    Ok(levels)
}

/// Put each loop's angle origin where it crosses the half-plane from its centroid towards
/// the greater curvature (or the landmark); returns how the direction was found, in words.
fn place_origins(
    levels: &mut [Level],
    centres: &[V3],
    landmark: Option<V3>,
) -> Result<String, MeshError> {
    let n = centres.len();
    let unit = |v: V3| scale(1.0 / norm(v).max(1e-300), v);
    let tangents: Vec<V3> = (0..n)
        .map(|k| {
            unit(sub(
                centres[(k + 1).min(n - 1)],
                centres[k.saturating_sub(1)],
            ))
        })
        .collect();
    let (dirs, words): (Vec<V3>, String) = match landmark {
        Some(p) => {
            // The landmark's direction at the level nearest to it, carried along the
            // centreline without twist (each level's direction is the previous one made
            // perpendicular to the tangent): on a bent tube the landmark seen from a far
            // level could lie on the other side.
            let k0 = (0..n)
                .min_by(|&a, &b| norm(sub(p, centres[a])).total_cmp(&norm(sub(p, centres[b]))))
                .unwrap_or(0);
            let r = sub(p, centres[k0]);
            let d0 = axpy(r, -dot(r, tangents[k0]), tangents[k0]);
            if norm(d0) <= 1e-9 * norm(r).max(1e-300) {
                return Err(MeshError::OriginOnAxis {
                    level: k0 as f64 / (n - 1) as f64,
                });
            }
            let mut dirs = vec![[0.0; 3]; n];
            dirs[k0] = unit(d0);
            let carry = |d: V3, t: V3| {
                let e = axpy(d, -dot(d, t), t);
                if norm(e) > 1e-12 {
                    unit(e)
                } else {
                    d
                }
            };
            for k in k0 + 1..n {
                dirs[k] = carry(dirs[k - 1], tangents[k]);
            }
            for k in (0..k0).rev() {
                dirs[k] = carry(dirs[k + 1], tangents[k]);
            }
            (
                dirs,
                format!(
                    "towards geometry.angle_origin_cm = ({:.3}, {:.3}, {:.3}) cm",
                    p[0], p[1], p[2]
                ),
            )
        }
        None => {
            let (normal, bend) = bend_plane(centres);
            if bend < 0.02 {
                return Err(MeshError::Straight { bend });
            }
            let mut dirs: Vec<V3> = tangents.iter().map(|&t| unit(cross(normal, t))).collect();
            // The centreline turns towards the lesser curvature: the greater lies opposite.
            let mut turn = 0.0;
            for k in 1..n - 1 {
                turn += dot(dirs[k], sub(tangents[k + 1], tangents[k - 1]));
            }
            let mut normal = normal;
            if turn > 0.0 {
                for d in &mut dirs {
                    *d = scale(-1.0, *d);
                }
                normal = scale(-1.0, normal);
            }
            (
                dirs,
                format!(
                    "the convex side of the centreline's bend (greater curvature), in the plane with normal ({:.3}, {:.3}, {:.3})",
                    normal[0], normal[1], normal[2]
                ),
            )
        }
    };
    for k in 0..n {
        let (c, d, t) = (centres[k], dirs[k], tangents[k]);
        let m = cross(t, d);
        let lv = &mut levels[k];
        let np = lv.pts.len();
        let mut best: Option<(f64, f64)> = None; // (projection on d, arc length)
        for i in 0..np {
            let (a, b) = (lv.pts[i], lv.pts[(i + 1) % np]);
            let (ga, gb) = (dot(sub(a, c), m), dot(sub(b, c), m));
            if (ga <= 0.0) != (gb <= 0.0) {
                let f = ga / (ga - gb);
                let q = axpy(a, f, sub(b, a));
                let proj = dot(sub(q, c), d);
                let s = lv.cum[i] + f * (lv.cum[i + 1] - lv.cum[i]);
                if proj > 0.0 && best.is_none_or(|(p, _)| proj > p) {
                    best = Some((proj, s));
                }
            }
        }
        // A loop that never crosses the half-plane (a strongly bent cross-section): start at
        // its point furthest along the direction.
        lv.origin = match best {
            Some((_, s)) => s,
            None => {
                let i = (0..np)
                    .max_by(|&i, &j| dot(lv.pts[i], d).total_cmp(&dot(lv.pts[j], d)))
                    .unwrap();
                lv.cum[i]
            }
        };
    }
    Ok(words)
}

/// The normal of the centreline's best-fit plane, and its bend: the second principal extent
/// over the first (0 for a straight line).
fn bend_plane(centres: &[V3]) -> (V3, f64) {
    let n = centres.len() as f64;
    let mut mean = [0.0; 3];
    for &c in centres {
        add_to(&mut mean, c);
    }
    let mean = scale(1.0 / n, mean);
    let mut cov = [[0.0; 3]; 3];
    for &c in centres {
        let r = sub(c, mean);
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += r[i] * r[j] / n;
            }
        }
    }
    let a = faer::Mat::<f64>::from_fn(3, 3, |i, j| cov[i][j]);
    match a.self_adjoint_eigen(faer::Side::Lower) {
        Ok(evd) => {
            // Eigenvalues in ascending order.
            let s = evd.S();
            let u = evd.U();
            let l = [s[0].max(0.0), s[1].max(0.0), s[2].max(0.0)];
            let normal = [u[(0, 0)], u[(1, 0)], u[(2, 0)]];
            (normal, (l[1] / l[2].max(1e-300)).sqrt())
        }
        Err(_) => ([0.0, 0.0, 1.0], 0.0),
    }
}

use topology::Tube;

/// The labels of the tube's vertices from the file's array `name`.
fn labels(mesh: &TriMesh, tube: &Tube, name: &str) -> Result<(Vec<V3>, Vec<u16>), MeshError> {
    let values = mesh
        .point_data
        .iter()
        .find(|(n, v)| n == name && v.len() == mesh.vertices.len())
        .map(|(_, v)| v)
        .ok_or_else(|| MeshError::NoRegionArray {
            name: name.to_string(),
            available: if mesh.point_data.is_empty() {
                "none".into()
            } else {
                mesh.point_data
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        })?;
    let mut out = Vec::with_capacity(tube.vertices.len());
    for &v in &tube.original_index {
        let value = values[v];
        if !(value.fract() == 0.0 && (0.0..=65535.0).contains(&value)) {
            return Err(MeshError::BadLabel {
                name: name.to_string(),
                vertex: v,
                value,
            });
        }
        out.push(value as u16);
    }
    Ok((tube.vertices.clone(), out))
}

/// Nearest-vertex queries on a uniform bucket grid of about one mesh edge.
struct Nearest<'a> {
    pts: &'a [V3],
    cell: f64,
    buckets: std::collections::HashMap<[i64; 3], Vec<usize>>,
}

impl<'a> Nearest<'a> {
    fn new(pts: &'a [V3], edge: f64) -> Self {
        let cell = edge.max(1e-9);
        let mut buckets: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
        for (k, p) in pts.iter().enumerate() {
            buckets.entry(Self::key(*p, cell)).or_default().push(k);
        }
        Self { pts, cell, buckets }
    }
    fn key(p: V3, cell: f64) -> [i64; 3] {
        p.map(|c| (c / cell).floor() as i64)
    }
    /// The nearest vertex: shells of buckets around the query's, widened until the best
    /// found is nearer than anything outside the shells searched.
    fn find(&self, p: V3) -> usize {
        let c = Self::key(p, self.cell);
        let mut best = (f64::INFINITY, 0);
        for r in 0i64..=4096 {
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        if let Some(list) = self.buckets.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &k in list {
                                let d = norm(sub(self.pts[k], p));
                                if d < best.0 {
                                    best = (d, k);
                                }
                            }
                        }
                    }
                }
            }
            // Anything outside shell r is at least r cells away.
            if best.0 <= r as f64 * self.cell {
                return best.1;
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests;

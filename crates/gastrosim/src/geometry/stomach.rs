//! A parametric human stomach: a planar centreline with elliptical cross-sections.
//!
//! The default nodes follow ABI's scaffold "Human 1" (scaffoldmaker) as listed in the model
//! notes (§5), with one node added before the fundus for the cardia opening, so that the
//! tube runs cardia → fundus → body → antrum → pylorus and both ends are rings of ≈ 1 cm
//! radius (the clamped cardia and pylorus). Centre `(x, y)` is interpolated by a natural cubic
//! spline in chord length `u`; the radii by monotone PCHIP in `u`. The cross-section at `u` is
//!
//! `X(θ, u) = c(u) + a(u) cos θ N(u) + b(u) sin θ e_z`,
//!
//! with `N` the in-plane normal towards the greater curvature, `a` the in-plane radius and `b`
//! the antero-posterior radius; θ = 0 is the greater curvature, θ = 90° anterior (+z),
//! θ = 180° the lesser curvature.

use super::spline::{NaturalCubic, Pchip};
use super::{GeometryError, SurfaceMap};
use crate::units::MM;
use crate::vec3::V3;

/// Default stomach nodes: `[x, y, a, b]` in mm (centre, in-plane radius towards the greater
/// curvature, antero-posterior radius). Node 0 is the added cardia, 30 mm beyond the fundus
/// node against the centreline direction and 10 mm towards the lesser curvature; nodes 1–7
/// are the scaffold's nodes 0 (fundus) … 6 (pylorus). A larger offset towards the lesser
/// curvature bends the centreline so sharply above the fundus that the rings crowd on the
/// lesser side (an offset of 15 mm gives longitudinal edges of 5 % of the mean there; this
/// choice keeps the smallest at 25 %, at the incisura).
pub const DEFAULT_STOMACH_NODES_MM: [[f64; 4]; 8] = [
    [74.6, 103.7, 10.0, 10.0],
    [70.8, 72.3, 41.7, 38.7],
    [51.1, 30.7, 38.2, 41.4],
    [27.8, 2.7, 33.8, 40.9],
    [-0.3, -5.8, 25.7, 32.3],
    [-26.5, -2.9, 20.6, 22.1],
    [-40.6, 7.4, 15.4, 17.6],
    [-48.1, 21.0, 9.3, 10.5],
];

/// The parametric stomach surface.
#[derive(Debug, Clone)]
pub struct StomachShape {
    cx: NaturalCubic,
    cy: NaturalCubic,
    ra: Pchip,
    rb: Pchip,
    total: f64,
    arclen: Vec<(f64, f64)>, // (u, centreline arc length) samples
}

impl StomachShape {
    /// Build from nodes `[x, y, a, b]` in mm (at least three; radii > 0; consecutive centres
    /// distinct).
    pub fn new(nodes_mm: &[[f64; 4]]) -> Result<Self, GeometryError> {
        let bad = |why: &str| GeometryError::StomachNodes {
            count: nodes_mm.len(),
            why: why.into(),
        };
        if nodes_mm.len() < 3 {
            return Err(bad("needs at least three [x, y, a, b] nodes"));
        }
        if nodes_mm.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad("every value must be finite"));
        }
        if nodes_mm.iter().any(|n| n[2] <= 0.0 || n[3] <= 0.0) {
            return Err(bad("radii a and b must be > 0"));
        }
        let mut u = vec![0.0];
        for w in nodes_mm.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt() * MM;
            if d <= 0.0 {
                return Err(bad("consecutive centres must differ"));
            }
            u.push(u.last().unwrap() + d);
        }
        let col = |c: usize| nodes_mm.iter().map(|n| n[c] * MM).collect::<Vec<_>>();
        let cx = NaturalCubic::new(&u, &col(0));
        let cy = NaturalCubic::new(&u, &col(1));
        let ra = Pchip::new(&u, &col(2));
        let rb = Pchip::new(&u, &col(3));
        let umax = *u.last().unwrap();
        // Centreline arc length as a function of u, by fine sampling.
        let n = 4000;
        let mut arclen = Vec::with_capacity(n + 1);
        let mut s = 0.0;
        let mut prev = (cx.eval(0.0), cy.eval(0.0));
        arclen.push((0.0, 0.0));
        for k in 1..=n {
            let uu = umax * k as f64 / n as f64;
            let p = (cx.eval(uu), cy.eval(uu));
            s += ((p.0 - prev.0).powi(2) + (p.1 - prev.1).powi(2)).sqrt();
            prev = p;
            arclen.push((uu, s));
        }
        Ok(Self {
            cx,
            cy,
            ra,
            rb,
            total: umax,
            arclen,
        })
    }

    /// Centreline length (cm).
    pub fn centreline_length(&self) -> f64 {
        self.arclen.last().unwrap().1
    }

    fn frame(&self, u: f64) -> ([f64; 2], [f64; 2]) {
        let h = 1e-5 * self.total;
        let (u0, u1) = ((u - h).max(0.0), (u + h).min(self.total));
        let tx = self.cx.eval(u1) - self.cx.eval(u0);
        let ty = self.cy.eval(u1) - self.cy.eval(u0);
        let l = (tx * tx + ty * ty).sqrt();
        let t = [tx / l, ty / l];
        // Left normal of the direction of travel: towards the greater curvature.
        (t, [-t[1], t[0]])
    }
}

impl SurfaceMap for StomachShape {
    fn words(&self) -> super::SurfaceWords {
        super::SurfaceWords::STOMACH
    }
    fn point(&self, theta: f64, t: f64) -> V3 {
        let u = t.clamp(0.0, 1.0) * self.total;
        let (_, n) = self.frame(u);
        let (a, b) = (self.ra.eval(u), self.rb.eval(u));
        let (c, s) = (theta.cos(), theta.sin());
        [
            self.cx.eval(u) + a * c * n[0],
            self.cy.eval(u) + a * c * n[1],
            b * s,
        ]
    }
    fn along_cm(&self, t: f64) -> f64 {
        let u = t.clamp(0.0, 1.0) * self.total;
        let k = self
            .arclen
            .partition_point(|&(uu, _)| uu <= u)
            .clamp(1, self.arclen.len() - 1);
        let (a, b) = (self.arclen[k - 1], self.arclen[k]);
        a.1 + (u - a.0) / (b.0 - a.0) * (b.1 - a.1)
    }
}

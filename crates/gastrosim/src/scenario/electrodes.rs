//! `[[electrodes]]` → electrode arrays on the reference surface.

use super::build::surface_point;
use super::error::invalid;
use super::schema::ElectrodeArraySpec;
use super::{Scenario, ScenarioError};
use crate::electro::extracellular::ElectrodeArray;
use crate::geometry::ReferenceSurface;
use crate::vec3::{axpy, cross, dot, norm, scale, sub, V3};

/// The largest memory the weights of all arrays may take (bytes).
const MAX_WEIGHT_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

impl Scenario {
    /// The electrode arrays of `[[electrodes]]` on `surf` (the layers' surface). Each array
    /// is centred at its `at_deg_cm`; its rows are `spacing_mm` apart along the surface's
    /// meridian through the centre, and each row's electrodes `spacing_mm` apart around its
    /// ring, measured on the surface; each electrode sits `height_mm` off the surface along
    /// the outward normal.
    pub fn electrode_arrays(
        &self,
        surf: &ReferenceSurface,
    ) -> Result<Vec<ElectrodeArray>, ScenarioError> {
        let total: usize = self.electrodes.iter().map(|a| a.rows * a.columns).sum();
        let bytes = total as f64 * surf.grid.nodes() as f64 * 4.0;
        if bytes > MAX_WEIGHT_BYTES {
            return Err(invalid(
                "electrodes",
                format!("{total} electrodes"),
                format!(
                    "need {:.1} GiB of weights on the {}-node grid (at most 4 GiB): fewer electrodes or a coarser grid",
                    bytes / MAX_WEIGHT_BYTES * 4.0,
                    surf.grid.nodes()
                ),
            ));
        }
        self.electrodes
            .iter()
            .enumerate()
            .map(|(k, a)| array(surf, a, &format!("electrodes[{k}]")))
            .collect()
    }
}

fn array(
    surf: &ReferenceSurface,
    a: &ElectrodeArraySpec,
    key: &str,
) -> Result<ElectrodeArray, ScenarioError> {
    let smax = *surf.s2_cm.last().unwrap_or(&0.0);
    let [a0, s0] = a.at_deg_cm;
    let outside = |what: String| {
        invalid(
            &format!("{key}.at_deg_cm"),
            format!("[{a0}, {s0}]"),
            format!("{what}: the array must lie on the surface (along 0 … {smax:.2} cm); move it or use fewer rows or a smaller spacing"),
        )
    };
    if !(0.0..=smax).contains(&s0) {
        return Err(outside("is off the surface".into()));
    }
    let d = 0.1 * a.spacing_mm; // cm
    let mut points = Vec::with_capacity(a.rows * a.columns);
    let mut feet = Vec::with_capacity(a.rows * a.columns);
    for r in 0..a.rows {
        let along = (r as f64 - 0.5 * (a.rows as f64 - 1.0)) * d;
        let s = march_along(surf, a0, s0, along, smax)
            .ok_or_else(|| outside(format!("row {} falls off an end ring", r + 1)))?;
        for c in 0..a.columns {
            let around = (c as f64 - 0.5 * (a.columns as f64 - 1.0)) * d;
            let ang = march_around(surf, a0, s, around).ok_or_else(|| {
                outside(format!("row {} is shorter around than the array", r + 1))
            })?;
            let p = surface_point(surf, ang, s);
            let n = outward_normal(surf, ang, s, smax);
            feet.push(p);
            points.push(axpy(p, 0.1 * a.height_mm, n));
        }
    }
    Ok(ElectrodeArray {
        name: a.name.clone(),
        rows: a.rows,
        columns: a.columns,
        spacing: d,
        points,
        feet,
        sigma_b: a.sigma_ms_per_cm,
        kappa: a.membrane_area_ratio,
    })
}

/// The parameter reached from `start` by the surface distance `dist` (cm, signed) along the
/// curve `point(u)`, in steps of `step` in u; `None` once more than `max_travel` of u is
/// used up or `point` leaves the surface (returns `None`).
fn march(
    point: impl Fn(f64) -> Option<V3>,
    start: f64,
    dist: f64,
    step: f64,
    max_travel: f64,
) -> Option<f64> {
    let sign = dist.signum();
    let (mut left, mut u, mut p) = (dist.abs(), start, point(start)?);
    while left > 0.0 {
        let next = u + sign * step;
        if (next - start).abs() > max_travel {
            return None;
        }
        let q = point(next)?;
        let l = norm(sub(q, p));
        if l >= left {
            return Some(u + sign * step * left / l.max(f64::MIN_POSITIVE));
        }
        left -= l;
        (u, p) = (next, q);
    }
    Some(u)
}

/// The along-coordinate reached from `(a, s)` by the surface distance `dist` (cm, signed)
/// along the meridian of angle `a` (steps of 2e-3 cm, far below any spacing of interest);
/// `None` past an end ring.
fn march_along(surf: &ReferenceSurface, a: f64, s: f64, dist: f64, smax: f64) -> Option<f64> {
    let point = |u: f64| (0.0..=smax).contains(&u).then(|| surface_point(surf, a, u));
    march(point, s, dist, 2e-3, f64::INFINITY)
}

/// The angle reached from `(a, s)` by the surface distance `dist` (cm, signed) around the
/// ring of along-coordinate `s` (steps of 0.01°); `None` when that is more than half the ring.
fn march_around(surf: &ReferenceSurface, a: f64, s: f64, dist: f64) -> Option<f64> {
    march(|u| Some(surface_point(surf, u, s)), a, dist, 0.01, 180.0)
}

/// The unit normal of the surface at `(a, s)`, pointing away from its ring's centroid.
fn outward_normal(surf: &ReferenceSurface, a: f64, s: f64, smax: f64) -> V3 {
    let (e, h) = (0.5, 0.02_f64.min(0.5 * smax));
    let ta = sub(surface_point(surf, a + e, s), surface_point(surf, a - e, s));
    let (lo, hi) = ((s - h).max(0.0), (s + h).min(smax));
    let ts = sub(surface_point(surf, a, hi), surface_point(surf, a, lo));
    let n = cross(ta, ts);
    let n = scale(1.0 / norm(n).max(f64::MIN_POSITIVE), n);
    // The ring's centroid, from points around it.
    let mut c = [0.0; 3];
    for k in 0..36 {
        crate::vec3::add_to(
            &mut c,
            scale(1.0 / 36.0, surface_point(surf, 10.0 * k as f64, s)),
        );
    }
    let p = surface_point(surf, a, s);
    if dot(n, sub(p, c)) < 0.0 {
        scale(-1.0, n)
    } else {
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cylinder(set: &[&str]) -> (Scenario, ReferenceSurface) {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let s = Scenario::builtin("cylinder", &set)
            .unwrap()
            .resolved()
            .unwrap();
        let surf = s.reference_surface().unwrap();
        (s, surf)
    }

    /// On a cylinder the electrodes are `spacing` apart along and around (on the surface),
    /// `height` off it, centred at the requested point; an array too long is refused.
    #[test]
    fn an_array_on_a_cylinder_has_its_spacing_and_height() {
        let (mut scn, surf) = cylinder(&[]);
        let radius = norm([surf.x[0][0], surf.x[0][1], 0.0]);
        let len = *surf.s2_cm.last().unwrap();
        scn.electrodes = vec![ElectrodeArraySpec {
            name: "a".into(),
            at_deg_cm: [90.0, 0.5 * len],
            rows: 3,
            columns: 4,
            spacing_mm: 5.0,
            height_mm: 2.0,
            sigma_ms_per_cm: 2.0,
            membrane_area_ratio: 1.0,
            every_ms: 10.0,
        }];
        let arr = scn.electrode_arrays(&surf).unwrap().remove(0);
        assert_eq!(arr.points.len(), 12);
        for (p, f) in arr.points.iter().zip(&arr.feet) {
            let rf = norm([f[0], f[1], 0.0]);
            let rp = norm([p[0], p[1], 0.0]);
            // The foot is on the polygon of the grid, the electrode 2 mm outside it.
            assert!((rf - radius).abs() < 1e-2 * radius, "{rf}");
            assert!((rp - rf - 0.2).abs() < 1e-3, "height {}", rp - rf);
        }
        // Rows 0.5 cm apart along the axis, columns 0.5 cm apart around (as arcs of chords).
        let z: Vec<f64> = (0..3).map(|r| arr.feet[r * 4][2]).collect();
        assert!(
            (z[1] - z[0] - 0.5).abs() < 1e-6 && (z[2] - z[1] - 0.5).abs() < 1e-6,
            "{z:?}"
        );
        assert!((z[1] - 0.5 * len).abs() < 1e-9);
        let gap = norm(sub(arr.feet[1], arr.feet[0]));
        assert!((gap - 0.5).abs() < 5e-3, "{gap}");
        assert_eq!(arr.label(5), "r2c2");
        scn.electrodes[0].rows = 64;
        scn.electrodes[0].spacing_mm = 50.0;
        let e = scn.electrode_arrays(&surf).unwrap_err().to_string();
        assert!(
            e.contains("electrodes[0].at_deg_cm") && e.contains("falls off"),
            "{e}"
        );
    }
}

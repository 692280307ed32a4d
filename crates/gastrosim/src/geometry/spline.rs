//! One-dimensional interpolants used by the parametric geometries.

/// Natural cubic spline through `(u_k, y_k)` with strictly increasing `u`.
#[derive(Debug, Clone)]
pub struct NaturalCubic {
    u: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>, // second derivatives at the knots
}

impl NaturalCubic {
    /// Build the spline (at least two knots).
    pub fn new(u: &[f64], y: &[f64]) -> Self {
        let n = u.len();
        let mut m = vec![0.0; n];
        if n > 2 {
            // Tridiagonal system for the interior second derivatives (Thomas algorithm).
            let mut a = vec![0.0; n];
            let mut b = vec![0.0; n];
            let mut c = vec![0.0; n];
            let mut d = vec![0.0; n];
            for k in 1..n - 1 {
                let h0 = u[k] - u[k - 1];
                let h1 = u[k + 1] - u[k];
                a[k] = h0;
                b[k] = 2.0 * (h0 + h1);
                c[k] = h1;
                d[k] = 6.0 * ((y[k + 1] - y[k]) / h1 - (y[k] - y[k - 1]) / h0);
            }
            for k in 2..n - 1 {
                let w = a[k] / b[k - 1];
                b[k] -= w * c[k - 1];
                d[k] -= w * d[k - 1];
            }
            m[n - 2] = d[n - 2] / b[n - 2];
            for k in (1..n - 2).rev() {
                m[k] = (d[k] - c[k] * m[k + 1]) / b[k];
            }
        }
        Self {
            u: u.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    /// Value at `x` (clamped to the knot range).
    pub fn eval(&self, x: f64) -> f64 {
        let n = self.u.len();
        let x = x.clamp(self.u[0], self.u[n - 1]);
        let k = self.u.partition_point(|&v| v <= x).clamp(1, n - 1);
        let (u0, u1) = (self.u[k - 1], self.u[k]);
        let h = u1 - u0;
        let a = (u1 - x) / h;
        let b = (x - u0) / h;
        a * self.y[k - 1]
            + b * self.y[k]
            + ((a * a * a - a) * self.m[k - 1] + (b * b * b - b) * self.m[k]) * h * h / 6.0
    }
}

/// Monotone piecewise-cubic Hermite interpolant (Fritsch–Carlson), free of overshoot: radii
/// stay between their knot values.
#[derive(Debug, Clone)]
pub struct Pchip {
    u: Vec<f64>,
    y: Vec<f64>,
    d: Vec<f64>,
}

impl Pchip {
    /// Build the interpolant (at least two knots, `u` strictly increasing).
    pub fn new(u: &[f64], y: &[f64]) -> Self {
        let n = u.len();
        let del: Vec<f64> = (0..n - 1)
            .map(|k| (y[k + 1] - y[k]) / (u[k + 1] - u[k]))
            .collect();
        let mut d = vec![0.0; n];
        if n == 2 {
            d[0] = del[0];
            d[1] = del[0];
        } else {
            for k in 1..n - 1 {
                if del[k - 1] * del[k] > 0.0 {
                    let h0 = u[k] - u[k - 1];
                    let h1 = u[k + 1] - u[k];
                    let w1 = 2.0 * h1 + h0;
                    let w2 = h1 + 2.0 * h0;
                    d[k] = (w1 + w2) / (w1 / del[k - 1] + w2 / del[k]);
                }
            }
            d[0] = end_slope(u[1] - u[0], u[2] - u[1], del[0], del[1]);
            d[n - 1] = end_slope(
                u[n - 1] - u[n - 2],
                u[n - 2] - u[n - 3],
                del[n - 2],
                del[n - 3],
            );
        }
        Self {
            u: u.to_vec(),
            y: y.to_vec(),
            d,
        }
    }

    /// Value at `x` (clamped to the knot range).
    pub fn eval(&self, x: f64) -> f64 {
        let n = self.u.len();
        let x = x.clamp(self.u[0], self.u[n - 1]);
        let k = self.u.partition_point(|&v| v <= x).clamp(1, n - 1);
        let h = self.u[k] - self.u[k - 1];
        let s = (x - self.u[k - 1]) / h;
        let h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s);
        let h10 = s * (1.0 - s) * (1.0 - s);
        let h01 = s * s * (3.0 - 2.0 * s);
        let h11 = s * s * (s - 1.0);
        h00 * self.y[k - 1] + h10 * h * self.d[k - 1] + h01 * self.y[k] + h11 * h * self.d[k]
    }
}

fn end_slope(h0: f64, h1: f64, del0: f64, del1: f64) -> f64 {
    let d = ((2.0 * h0 + h1) * del0 - h0 * del1) / (h0 + h1);
    if d * del0 <= 0.0 {
        0.0
    } else if del0 * del1 <= 0.0 && d.abs() > 3.0 * del0.abs() {
        3.0 * del0
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn splines_interpolate_knots_and_reproduce_lines() {
        let u = [0.0, 1.0, 2.5, 4.0];
        let y = [1.0, 3.0, 6.0, 9.0];
        let s = NaturalCubic::new(&u, &y);
        let p = Pchip::new(&u, &y);
        for k in 0..4 {
            assert!((s.eval(u[k]) - y[k]).abs() < 1e-12);
            assert!((p.eval(u[k]) - y[k]).abs() < 1e-12);
        }
        let line = NaturalCubic::new(&[0.0, 1.0, 3.0], &[0.0, 2.0, 6.0]);
        assert!((line.eval(2.2) - 4.4).abs() < 1e-12);
        // PCHIP does not overshoot a step.
        let step = Pchip::new(&[0.0, 1.0, 2.0, 3.0], &[0.0, 0.0, 1.0, 1.0]);
        for k in 0..=300 {
            let v = step.eval(k as f64 / 100.0);
            assert!((-1e-12..=1.0 + 1e-12).contains(&v));
        }
    }
}

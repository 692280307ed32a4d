//! Lookup tables of a cell step's potential-dependent coefficients at a fixed time step, as
//! openCARP's LIMPET generates them: the Rush–Larsen update of gate η over `dt` with the rates
//! frozen at φ is `η ← a(φ) + b(φ) η` with `b = e^{−dt(α+β)}`, `a = η∞ (1 − b)`, so one table
//! row per potential holds `(a, b)` of every gate, and a step costs a linear interpolation
//! instead of the exponentials of the rates and of the update.
//!
//! A table covers `[v_min, v_max]` at spacing `dv`; a potential outside it (or not finite)
//! makes [`StepTable::lookup`] return `false` and the model falls back to the exact formulas,
//! so a table changes accuracy, never the range of validity. The interpolation error is
//! `dv²/8 · max|f''|` per coefficient; its effect on the conduction velocity is measured in the
//! tests and in `docs/verification.md`.

/// Most coefficients per row.
pub const MAX_COLUMNS: usize = 8;

/// One table: the coefficients of a step of `dt` at potentials `v_min + k dv`.
#[derive(Debug, Clone, PartialEq)]
pub struct StepTable {
    dt: f64,
    v_min: f64,
    inv_dv: f64,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl StepTable {
    /// Tabulate `f(φ) → [coefficients; cols]` for a step of `dt` (ms) on `[v_min, v_max]`
    /// (mV) at spacing `dv` (mV).
    pub fn build(
        dt: f64,
        v_min: f64,
        v_max: f64,
        dv: f64,
        cols: usize,
        f: impl Fn(f64) -> [f64; MAX_COLUMNS],
    ) -> Self {
        let rows = ((v_max - v_min) / dv).ceil() as usize + 1;
        let mut data = Vec::with_capacity(rows * cols);
        for k in 0..rows {
            let row = f(v_min + k as f64 * dv);
            data.extend_from_slice(&row[..cols]);
        }
        Self {
            dt,
            v_min,
            inv_dv: 1.0 / dv,
            rows,
            cols,
            data,
        }
    }

    /// The step the table is for (ms).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        8 * self.data.len()
    }

    /// Interpolate the coefficients at `v` into `out`; `false` (and `out` untouched) outside
    /// the table.
    #[inline(always)]
    pub fn lookup(&self, v: f64, out: &mut [f64; MAX_COLUMNS]) -> bool {
        match self.cols {
            6 => self.lookup_n::<6>(v, out),
            8 => self.lookup_n::<8>(v, out),
            c => {
                let x = (v - self.v_min) * self.inv_dv;
                if !(x >= 0.0 && x < (self.rows - 1) as f64) {
                    return false;
                }
                let k = x as usize;
                let w = x - k as f64;
                let (lo, hi) = (
                    &self.data[k * c..k * c + c],
                    &self.data[k * c + c..k * c + 2 * c],
                );
                for ((o, &a), &b) in out.iter_mut().zip(lo).zip(hi) {
                    *o = a + w * (b - a);
                }
                true
            }
        }
    }

    /// [`Self::lookup`] for a table of `C` columns (unrolled).
    #[inline(always)]
    fn lookup_n<const C: usize>(&self, v: f64, out: &mut [f64; MAX_COLUMNS]) -> bool {
        let x = (v - self.v_min) * self.inv_dv;
        // Also false for NaN.
        if !(x >= 0.0 && x < (self.rows - 1) as f64) {
            return false;
        }
        let k = x as usize;
        let w = x - k as f64;
        let Some(rows) = self.data.get(k * C..k * C + 2 * C) else {
            return false;
        };
        for c in 0..C {
            out[c] = rows[c] + w * (rows[C + c] - rows[c]);
        }
        true
    }
}

/// The tables of one model, one per time step it is used with (a Strang step uses `dt/2`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepTables {
    tables: Vec<StepTable>,
}

impl StepTables {
    /// The table for a step of exactly `dt`, if one was built.
    #[inline(always)]
    pub fn get(&self, dt: f64) -> Option<&StepTable> {
        self.tables.iter().find(|t| t.dt == dt)
    }

    /// Add a table (replacing one for the same step).
    pub fn insert(&mut self, t: StepTable) {
        self.tables.retain(|o| o.dt != t.dt);
        self.tables.push(t);
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.tables.iter().map(StepTable::bytes).sum()
    }
}

/// The range (mV) and spacing (mV) of the cell models' tables.
pub const V_MIN: f64 = -150.0;
/// Upper end of the tables (mV).
pub const V_MAX: f64 = 150.0;
/// Spacing of the tables (mV).
pub const DV: f64 = 0.05;

/// The first six table columns of a Hodgkin–Huxley-type cell: `(a, b)` of m, h and n over
/// `dt` from the rates `r` at one potential.
pub fn hh_gate_columns(r: &super::cell::GateRates, dt: f64) -> [f64; MAX_COLUMNS] {
    let mut c = [0.0; MAX_COLUMNS];
    (c[0], c[1]) = rush_larsen_coefficients(r.alpha_m, r.beta_m, dt);
    (c[2], c[3]) = rush_larsen_coefficients(r.alpha_h, r.beta_h, dt);
    (c[4], c[5]) = rush_larsen_coefficients(r.alpha_n, r.beta_n, dt);
    c
}

/// The Rush–Larsen coefficients `(a, b)` of a gate with rates `alpha`, `beta` over `dt`.
#[inline]
pub fn rush_larsen_coefficients(alpha: f64, beta: f64, dt: f64) -> (f64, f64) {
    let s = alpha + beta;
    let b = (-dt * s).exp();
    (alpha / s * (1.0 - b), b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_linearly_and_refuses_outside_the_range() {
        let t = StepTable::build(0.1, -10.0, 10.0, 0.5, 2, |v| {
            let mut r = [0.0; MAX_COLUMNS];
            r[0] = 2.0 * v + 1.0;
            r[1] = v * v;
            r
        });
        let mut o = [0.0; MAX_COLUMNS];
        assert!(t.lookup(0.3, &mut o));
        assert!((o[0] - 1.6).abs() < 1e-14, "linear data exact: {}", o[0]);
        // v² between 0 and 0.5: interpolation error ≤ dv²/8 · 2 = 0.0625.
        assert!((o[1] - 0.09).abs() <= 0.0625 && (o[1] - 0.15).abs() < 1e-14);
        assert!(!t.lookup(10.0, &mut o));
        assert!(!t.lookup(-10.1, &mut o));
        assert!(!t.lookup(f64::NAN, &mut o));
        let mut ts = StepTables::default();
        ts.insert(t.clone());
        assert!(ts.get(0.1).is_some() && ts.get(0.05).is_none());
    }
}

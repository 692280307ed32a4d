//! Solution verification by Richardson extrapolation: the observed order of convergence and
//! Roache's grid convergence index (GCI), by the procedure of Celik et al. (2008), "Procedure
//! for estimation and reporting of uncertainty due to discretization in CFD applications",
//! J. Fluids Eng. 130, 078001 — the procedure ASME V&V 20 recommends. Written by hand: it
//! is a few formulas, and no crate provides it.
//!
//! With three solutions `φ1, φ2, φ3` on steps `h1 < h2 < h3` (fine to coarse), `r21 = h2/h1`,
//! `r32 = h3/h2`, `ε21 = φ2 − φ1`, `ε32 = φ3 − φ2`, `s = sign(ε32/ε21)`:
//!
//! ```text
//! p = |ln|ε32/ε21| + q(p)| / ln r21,   q(p) = ln((r21^p − s)/(r32^p − s))   (fixed point)
//! φ_ext = (r21^p φ1 − φ2)/(r21^p − 1)
//! e_a = |(φ1 − φ2)/φ1|,   GCI_fine = 1.25 e_a/(r21^p − 1)      (Fs = 1.25 with three levels)
//! ```
//!
//! The convergence ratio `R = ε21/ε32` classifies the triplet: `0 < R < 1` monotone
//! convergence, `−1 < R < 0` oscillatory convergence, `|R| ≥ 1` divergence (no order and no
//! GCI are reported then). With two levels the order is not observed: the formal order is
//! assumed, with the safety factor `Fs = 3`.
//!
//! [`estimate`] is Celik's procedure as published. [`estimate_bounded`], which `gastrosim
//! converge` reports, bounds the order that enters the GCI by the formal order `p_f` of the
//! scheme, as Roy (2005, "Review of code and solution verification procedures for
//! computational simulation", J. Comput. Phys. 205, 131–156; Oberkampf & Roy 2010, §8.7)
//! recommends: `Fs = 1.25` and `p = p_f` when `|p − p_f| ≤ 0.1 p_f`, otherwise `Fs = 3` and
//! `p = min(max(p, 0.5), p_f)`. An observed order far above the formal one means that the
//! coarse level is outside the asymptotic range, and Celik's GCI would then be far too small
//! (an order of 10 divides it by `r^10`).

use serde::Serialize;

/// How a sequence of solutions behaves under refinement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Behaviour {
    /// `0 < R < 1`.
    Monotone,
    /// `−1 < R < 0`.
    Oscillatory,
    /// `|R| ≥ 1`: the differences do not shrink.
    Diverging,
    /// The finer difference is zero (to round-off): nothing to extrapolate.
    Converged,
    /// Two levels: the order is assumed, not observed.
    Assumed,
}

/// The refinement estimate of one output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// Classification of the sequence.
    pub behaviour: Behaviour,
    /// Observed (or, with two levels, assumed) order `p`; `None` when diverging.
    pub order: Option<f64>,
    /// Richardson-extrapolated value `φ_ext`.
    pub extrapolated: Option<f64>,
    /// Relative difference of the two finest solutions `e_a = |(φ1 − φ2)/φ1|`.
    pub relative_difference: f64,
    /// The fine-grid GCI, relative to `|φ1|` (a fraction: 0.05 = 5 %).
    pub gci: Option<f64>,
    /// The fine-grid GCI in the output's unit, `Fs |φ1 − φ2|/(r21^p − 1)`.
    pub gci_abs: Option<f64>,
    /// The order `p` that entered the GCI (the observed one in Celik's procedure).
    pub gci_order: Option<f64>,
    /// The safety factor `Fs` of the GCI.
    pub safety_factor: f64,
}

/// Iterations of the fixed point for `p`.
const MAX_ITER: usize = 200;

/// The estimate from solutions `phi` on steps `h`, both ordered fine to coarse (2 or 3
/// levels; `h` strictly increasing). `formal_order` is used with two levels only.
pub fn estimate(h: &[f64], phi: &[f64], formal_order: f64) -> Option<Estimate> {
    if h.len() != phi.len() || !(2..=3).contains(&h.len()) {
        return None;
    }
    if h.windows(2)
        .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        || phi.iter().any(|v| !v.is_finite())
    {
        return None;
    }
    let r21 = h[1] / h[0];
    let e21 = phi[1] - phi[0];
    let scale = phi
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let rel = |d: f64| {
        if phi[0] != 0.0 {
            (d / phi[0]).abs()
        } else {
            f64::INFINITY
        }
    };
    let tiny = 1e-12 * scale;
    if e21.abs() <= tiny {
        return Some(Estimate {
            behaviour: Behaviour::Converged,
            order: None,
            extrapolated: Some(phi[0]),
            relative_difference: 0.0,
            gci: Some(0.0),
            gci_abs: Some(0.0),
            gci_order: None,
            safety_factor: 1.25,
        });
    }
    let with = |behaviour, p: f64, fs: f64| {
        let rp = r21.powf(p);
        let gci_abs = fs * e21.abs() / (rp - 1.0);
        Estimate {
            behaviour,
            order: Some(p),
            extrapolated: Some((rp * phi[0] - phi[1]) / (rp - 1.0)),
            relative_difference: rel(e21),
            gci: Some(rel(gci_abs)),
            gci_abs: Some(gci_abs),
            gci_order: Some(p),
            safety_factor: fs,
        }
    };
    if h.len() == 2 {
        return Some(with(Behaviour::Assumed, formal_order, 3.0));
    }
    let r32 = h[2] / h[1];
    let e32 = phi[2] - phi[1];
    let ratio = e21 / e32;
    if e32.abs() <= tiny || ratio.abs() >= 1.0 {
        return Some(Estimate {
            behaviour: Behaviour::Diverging,
            order: None,
            extrapolated: None,
            relative_difference: rel(e21),
            gci: None,
            gci_abs: None,
            gci_order: None,
            safety_factor: 1.25,
        });
    }
    let s = ratio.signum();
    let lr = (e32 / e21).abs().ln();
    let mut p = lr / r21.ln();
    for _ in 0..MAX_ITER {
        let q = ((r21.powf(p) - s) / (r32.powf(p) - s)).ln();
        let next = (lr + q).abs() / r21.ln();
        if !next.is_finite() {
            break;
        }
        let done = (next - p).abs() < 1e-12 * p.abs().max(1.0);
        p = next;
        if done {
            break;
        }
    }
    let behaviour = if s > 0.0 {
        Behaviour::Monotone
    } else {
        Behaviour::Oscillatory
    };
    Some(with(behaviour, p, 1.25))
}

/// Celik's estimate with the order in the GCI bounded by the formal order `formal_order`
/// (Roy 2005; see the module notes). The observed order and the extrapolated value are
/// Celik's.
pub fn estimate_bounded(h: &[f64], phi: &[f64], formal_order: f64) -> Option<Estimate> {
    let mut e = estimate(h, phi, formal_order)?;
    let observed = match (e.behaviour, e.order) {
        (Behaviour::Monotone | Behaviour::Oscillatory, Some(p)) => p,
        _ => return Some(e),
    };
    let (p, fs) = if (observed - formal_order).abs() <= 0.1 * formal_order {
        (formal_order, 1.25)
    } else {
        (observed.clamp(0.5, formal_order.max(0.5)), 3.0)
    };
    let r21 = h[1] / h[0];
    let gci_abs = fs * (phi[1] - phi[0]).abs() / (r21.powf(p) - 1.0);
    e.gci_abs = Some(gci_abs);
    e.gci = Some(if phi[0] != 0.0 {
        (gci_abs / phi[0]).abs()
    } else {
        f64::INFINITY
    });
    e.gci_order = Some(p);
    e.safety_factor = fs;
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Celik et al. (2008), Table 1, column φ1 (the reattachment length): N = 18 000,
    /// 8 000, 4 500 cells, r21 = 1.5, r32 = 1.333, φ = 6.063, 5.972, 5.863 → p = 1.53,
    /// φ_ext = 6.1685, e_a = 1.5 %, GCI_fine = 2.2 %.
    #[test]
    fn reproduces_the_worked_example_of_celik_et_al() {
        let h = [1.0, 1.5, 1.5 * 1.333];
        let e = estimate(&h, &[6.063, 5.972, 5.863], 2.0).unwrap();
        assert_eq!(e.behaviour, Behaviour::Monotone);
        assert!((e.order.unwrap() - 1.53).abs() < 0.01, "{e:?}");
        assert!((e.extrapolated.unwrap() - 6.1685).abs() < 1e-3, "{e:?}");
        assert!((e.relative_difference - 0.015).abs() < 5e-4, "{e:?}");
        assert!((e.gci.unwrap() - 0.022).abs() < 5e-4, "{e:?}");
    }

    /// φ(h) = 2 + 0.3 h^p exactly, for a constant and a varying ratio: the order and the
    /// limit are recovered to round-off; an oscillating sequence is classified as such and a
    /// diverging one gets no GCI.
    #[test]
    fn recovers_order_and_limit_of_an_exact_power_law() {
        for (h, p) in [
            ([0.1, 0.2, 0.4], 2.0),
            ([0.1, 0.15, 0.3], 1.0),
            ([0.05, 0.07, 0.1], 0.7),
        ] {
            let phi: Vec<f64> = h.iter().map(|x: &f64| 2.0 + 0.3 * x.powf(p)).collect();
            let e = estimate(&h, &phi, 2.0).unwrap();
            assert_eq!(e.behaviour, Behaviour::Monotone);
            assert!((e.order.unwrap() - p).abs() < 1e-8, "{h:?} {e:?}");
            assert!((e.extrapolated.unwrap() - 2.0).abs() < 1e-10, "{e:?}");
            // The GCI bounds the true error of the fine solution (by the factor 1.25).
            let err = (phi[0] - 2.0).abs();
            assert!((e.gci_abs.unwrap() / err - 1.25).abs() < 1e-6, "{e:?}");
        }
        let osc = estimate(&[0.1, 0.2, 0.4], &[2.0 + 0.01, 2.0 - 0.04, 2.0 + 0.16], 2.0).unwrap();
        assert_eq!(osc.behaviour, Behaviour::Oscillatory);
        assert!((osc.order.unwrap() - 2.0).abs() < 1e-8);
        let div = estimate(&[0.1, 0.2, 0.4], &[1.0, 1.2, 1.3], 2.0).unwrap();
        assert_eq!(div.behaviour, Behaviour::Diverging);
        assert!(div.gci.is_none() && div.order.is_none());
        let two = estimate(&[0.1, 0.2], &[2.003, 2.012], 2.0).unwrap();
        assert_eq!(two.behaviour, Behaviour::Assumed);
        assert!((two.gci_abs.unwrap() - 3.0 * 0.009 / 3.0).abs() < 1e-12);
        assert!(estimate(&[0.2, 0.1], &[1.0, 1.1], 2.0).is_none());
        assert!(estimate(&[0.1, 0.2, 0.4], &[1.0, f64::NAN, 1.1], 2.0).is_none());
    }

    /// The bounded GCI: Celik's for an order within 10 % of the formal one (with the formal
    /// order), Fs = 3 and the order capped at the formal one otherwise; the worked example of
    /// Celik (p = 1.53 against a formal 2) then gets 3 e_a/(r21^1.53 − 1).
    #[test]
    fn the_bounded_gci_caps_the_order_at_the_formal_one() {
        let h = [0.1, 0.2, 0.4];
        let phi: Vec<f64> = h.iter().map(|x: &f64| 2.0 + 0.3 * x.powf(2.05)).collect();
        let b = estimate_bounded(&h, &phi, 2.0).unwrap();
        assert_eq!((b.gci_order, b.safety_factor), (Some(2.0), 1.25));
        assert!((b.gci_abs.unwrap() - 1.25 * (phi[1] - phi[0]).abs() / 3.0).abs() < 1e-12);
        // A coarse level far outside the asymptotic range: observed order ≈ 9.7.
        let far = [0.89924, 0.88207, 0.35490];
        let hs = [1.0, 2f64.sqrt(), 2.0];
        let c = estimate(&hs, &far, 2.0).unwrap();
        let b = estimate_bounded(&hs, &far, 2.0).unwrap();
        assert!(c.order.unwrap() > 9.0, "{c:?}");
        assert_eq!(b.order, c.order);
        assert_eq!((b.gci_order, b.safety_factor), (Some(2.0), 3.0));
        let ea = (0.89924f64 - 0.88207).abs() / 0.89924;
        assert!((b.gci.unwrap() - 3.0 * ea / 1.0).abs() < 1e-9, "{b:?}");
        assert!(b.gci.unwrap() > 50.0 * c.gci.unwrap());
        // Below the formal order: the observed order is kept, with Fs = 3.
        let hc = [1.0, 1.5, 1.5 * 1.333];
        let b = estimate_bounded(&hc, &[6.063, 5.972, 5.863], 2.0).unwrap();
        let p = b.order.unwrap();
        assert_eq!((b.gci_order, b.safety_factor), (Some(p), 3.0));
        let want = 3.0 * (0.091f64 / 6.063) / (1.5f64.powf(p) - 1.0);
        assert!((b.gci.unwrap() - want).abs() < 1e-12, "{b:?}");
        // No order: nothing to bound.
        let div = estimate_bounded(&h, &[1.0, 1.2, 1.3], 2.0).unwrap();
        assert!(div.gci.is_none());
    }
}

//! The points of a sweep: explicit lists, full grids, Latin hypercubes, Sobol sequences and
//! Saltelli's scheme for Sobol indices, each a table of parameter values, one row per point.
//!
//! The sampled designs (Latin hypercube, Sobol, Saltelli) draw in the unit cube and map each
//! coordinate `u ∈ [0, 1)` onto its parameter's range, linearly (`min + u (max − min)`) or on
//! a log scale (`min (max/min)^u`). The Sobol sequence is the unscrambled one with the
//! Joe & Kuo (2008) direction numbers (the first 1000 dimensions of `new-joe-kuo-6.21201`, the `sobol` crate's `JoeKuoD6::standard`), the same as
//! SciPy's `qmc.Sobol(scramble=False)` and SALib's; it starts at the origin, and a number of
//! points that is a power of two keeps its balance (Owen 2020, "On dropping the first Sobol'
//! point"). The Latin hypercube (McKay, Beckman & Conover 1979) puts one point in each of `n`
//! equal strata of every parameter, at a random place in it, the strata paired by random
//! permutations (SplitMix64 from the design's seed).

use crate::rng::SplitMix64;

/// How the points are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Point k takes the k-th value of every parameter (all lists of one length).
    List,
    /// Every combination of the parameters' values (the first parameter varies slowest).
    Grid,
    /// `samples` points, one per stratum of every parameter's range.
    LatinHypercube,
    /// The first `samples` points of the Sobol sequence over the parameters' ranges.
    Sobol,
    /// Saltelli's scheme (Saltelli et al. 2010) for first-order and total Sobol indices:
    /// `samples` base rows, each giving `k + 2` points (A, the k mixed rows AB_i, B).
    Saltelli,
}

impl Kind {
    /// The name in a sweep file.
    pub fn name(self) -> &'static str {
        match self {
            Kind::List => "list",
            Kind::Grid => "grid",
            Kind::LatinHypercube => "latin-hypercube",
            Kind::Sobol => "sobol",
            Kind::Saltelli => "saltelli",
        }
    }

    /// Whether the design samples ranges (`min`, `max`) rather than listing values.
    pub fn samples_ranges(self) -> bool {
        matches!(self, Kind::LatinHypercube | Kind::Sobol | Kind::Saltelli)
    }
}

/// How a range is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scale {
    /// `min + u (max − min)`.
    #[default]
    Linear,
    /// `min (max/min)^u` (both positive).
    Log,
}

/// One parameter's range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub min: f64,
    /// Upper end (> min).
    pub max: f64,
    /// How `u ∈ [0, 1)` maps onto it.
    pub scale: Scale,
}

impl Range {
    /// The value at `u ∈ [0, 1)`.
    pub fn at(&self, u: f64) -> f64 {
        match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => self.min * (self.max / self.min).powf(u),
        }
    }
}

/// The first `n` points of the `dims`-dimensional Sobol sequence (row-major, `n × dims`).
pub fn sobol_points(n: usize, dims: usize) -> Vec<Vec<f64>> {
    let params = sobol::params::JoeKuoD6::standard();
    sobol::Sobol::<f64>::new(dims, &params).take(n).collect()
}

/// `n` points of a Latin hypercube in `dims` dimensions, from `seed`.
pub fn latin_hypercube(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    let mut pts = vec![vec![0.0; dims]; n];
    for d in 0..dims {
        // A random permutation of the strata (Fisher–Yates), a random place in each.
        let mut strata: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            strata.swap(i, rng.below(i + 1));
        }
        for (p, &s) in pts.iter_mut().zip(&strata) {
            p[d] = (s as f64 + rng.unit()) / n as f64;
        }
    }
    pts
}

/// Saltelli's scheme over `dims` parameters with `n` base rows: the matrices A and B are the
/// first and last `dims` columns of `n` points of the `2 dims`-dimensional Sobol sequence,
/// and AB_i is A with its column i from B. The points are ordered by base row, each as
/// `A_j, AB_1j, …, AB_kj, B_j` (SALib's order), `n (dims + 2)` in all.
///
/// The sequence's first `2^m ≥ n` points are skipped, as SALib's `sample.sobol` does: in
/// them A and B coincide (point 0 is all zeros, point 1 all halves, and the low-index points
/// repeat coordinates across dimensions), so their rows would vary no parameter.
pub fn saltelli(n: usize, dims: usize) -> Vec<Vec<f64>> {
    let skip = n.next_power_of_two();
    let base: Vec<Vec<f64>> = sobol_points(skip + n, 2 * dims).split_off(skip);
    let mut pts = Vec::with_capacity(n * (dims + 2));
    for row in &base {
        let (a, b) = row.split_at(dims);
        pts.push(a.to_vec());
        for i in 0..dims {
            let mut ab = a.to_vec();
            ab[i] = b[i];
            pts.push(ab);
        }
        pts.push(b.to_vec());
    }
    pts
}

/// Every combination of `values` (one list per parameter; the first varies slowest).
pub fn grid(values: &[Vec<toml::Value>]) -> Vec<Vec<toml::Value>> {
    let mut pts: Vec<Vec<toml::Value>> = vec![Vec::new()];
    for vals in values {
        pts = pts
            .into_iter()
            .flat_map(|p| {
                vals.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(v.clone());
                    q
                })
            })
            .collect();
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sobol_points_are_scipys() {
        // SciPy 1.17.1: qmc.Sobol(d=12, scramble=False).random(32), rows 5, 13, 21 and 31.
        let reference: [(usize, [f64; 12]); 4] = [
            (
                5,
                [
                    0.875, 0.875, 0.125, 0.375, 0.875, 0.625, 0.875, 0.375, 0.375, 0.125, 0.375,
                    0.875,
                ],
            ),
            (
                13,
                [
                    0.8125, 0.6875, 0.8125, 0.0625, 0.4375, 0.9375, 0.5625, 0.5625, 0.5625, 0.4375,
                    0.8125, 0.9375,
                ],
            ),
            (
                21,
                [
                    0.96875, 0.59375, 0.34375, 0.78125, 0.65625, 0.34375, 0.40625, 0.71875,
                    0.09375, 0.03125, 0.46875, 0.53125,
                ],
            ),
            (
                31,
                [
                    0.03125, 0.53125, 0.90625, 0.96875, 0.96875, 0.78125, 0.34375, 0.53125,
                    0.15625, 0.59375, 0.03125, 0.34375,
                ],
            ),
        ];
        let pts = sobol_points(32, 12);
        assert_eq!(pts[0], vec![0.0; 12]);
        for (k, row) in reference {
            assert_eq!(pts[k], row, "row {k}");
        }
        // The first 2^m points put one point in each of the 2^m equal intervals of every
        // coordinate.
        for d in 0..12 {
            let mut bins: Vec<usize> = pts.iter().map(|p| (p[d] * 32.0) as usize).collect();
            bins.sort_unstable();
            assert_eq!(bins, (0..32).collect::<Vec<_>>(), "coordinate {d}");
        }
    }

    #[test]
    fn a_latin_hypercube_has_one_point_per_stratum() {
        let pts = latin_hypercube(17, 3, 7);
        for d in 0..3 {
            let mut bins: Vec<usize> = pts.iter().map(|p| (p[d] * 17.0) as usize).collect();
            bins.sort_unstable();
            assert_eq!(bins, (0..17).collect::<Vec<_>>());
        }
        assert_eq!(pts, latin_hypercube(17, 3, 7));
        assert_ne!(pts, latin_hypercube(17, 3, 8));
    }

    #[test]
    fn saltellis_rows_mix_one_column() {
        let (n, k) = (8, 3);
        let pts = saltelli(n, k);
        assert_eq!(pts.len(), n * (k + 2));
        let base = sobol_points(2 * n, 2 * k).split_off(n);
        for j in 0..n {
            let row = &pts[j * (k + 2)..(j + 1) * (k + 2)];
            assert_eq!(row[0], base[j][..k]);
            assert_eq!(row[k + 1], base[j][k..]);
            for i in 0..k {
                for c in 0..k {
                    let want = if c == i { base[j][k + c] } else { base[j][c] };
                    assert_eq!(row[1 + i][c], want);
                }
            }
        }
    }

    #[test]
    fn a_grid_is_every_combination() {
        let v = |x: &[f64]| x.iter().map(|&f| toml::Value::Float(f)).collect::<Vec<_>>();
        let g = grid(&[v(&[1.0, 2.0]), v(&[10.0, 20.0, 30.0])]);
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], v(&[1.0, 10.0]));
        assert_eq!(g[2], v(&[1.0, 30.0]));
        assert_eq!(g[3], v(&[2.0, 10.0]));
        let log = Range {
            min: 1.0,
            max: 100.0,
            scale: Scale::Log,
        };
        assert!((log.at(0.5) - 10.0).abs() < 1e-12);
    }
}

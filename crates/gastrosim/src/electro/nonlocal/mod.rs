//! Nonlocal term of the reduced bidomain for the longitudinal smooth-muscle layer
//! (eqs 10–11 of the seed paper, corrected; derivation in `docs/nonlocal-derivation.md`).
//!
//! Eliminating the interstitial potential from a bidomain gives the transmembrane current
//! `I_m = L_i (L_i + L_0)⁻¹ L_0 φ`, where `L = ∇·(σ∇)`. Acting on `ψ = L_0 φ`, which the caller
//! computes locally with its own (possibly variable) coefficients, the operator is the
//! zero-order multiplier `m(k) = (σ_i·k²)/(G·k²)`, where `G = σ_i + σ_0`. Write
//! `a_α = 1/(1+μ_α)`, `μ_α = σ_0α/σ_iα` and `Δa = a1 − a2`. Then
//! `m = a2 + Δa·w`, with `w = G1k1²/(G·k²)`, and the split is
//!
//! * `I_m1 = c ψ`: the local part, where `c` is a scalar (see [`NonlocalOperator::local_coefficient`]);
//! * `I_m2 = N ψ`: the nonlocal part, a convolution whose kernel is proportional to `Δa`,
//!   i.e. to `μ2 − μ1`. It vanishes identically when `μ1 = μ2`.
//!
//! # Grid
//! The grid has `n1` nodes around (periodic, spacing `h1`) and `n2` nodes along (spacing
//! `h2`). The end rings `j = 0` and `j = n2−1` are nodes with no-flux conditions. Node
//! `(i, j)` has index `i + n1·j`. The no-flux ends are handled by **even reflection about the
//! end nodes** (DCT-I). The grid is extended to a torus of `n1 × M` nodes, with
//! `M = 2(n2−1)`. This matches the standard node-centred no-flux 5-point Laplacian, whose
//! end rows read `2σ2(φ1−φ0)/h2²`. That operator, and hence this one, is self-adjoint in the
//! trapezoid-weighted inner product, with weight ½ on the two end rings.
//!
//! # Schemes
//! * [`NonlocalScheme::DiscreteSpectral`] (the default): the remainder `m_h(k) − c` is taken
//!   on the grid's own discrete symbols `κ1² = (4/h1²)sin²(πk1/n1)` and
//!   `κ2² = (4/h2²)sin²(πk2/M)`. Here `c = (a1+a2)/2` is the directional mean. If the caller
//!   uses the 5-point no-flux stencil for `ψ` and the coefficients are constant, then
//!   `cψ + Nψ` is **exactly** the discrete reduced bidomain `L_i^h (L_i^h+L_0^h)⁻¹ L_0^h φ`.
//! * [`NonlocalScheme::SampledKernel`]: the paper's approach, corrected. It convolves with the
//!   corrected continuous kernel
//!   `K(Δs) = Δa/(2πG) · [Δs2²/G2 − Δs1²/G1]/[Δs1²/G1 + Δs2²/G2]²`, with `G = √(G1G2)`,
//!   periodised on the extended torus and sampled at grid offsets, the self cell excluded.
//!   The local coefficient is then the lattice-consistent [`sampled_kernel_local_coefficient`].
//!   The paper's one-cell arctan term, [`cell_pv_local_coefficient`], is consistent only
//!   when cells are square in the metric `ds1²/G1 + ds2²/G2`.
//!
//! Coefficients are **frozen**: `σ_i` and `σ_0` are constants over the grid. They may be
//! reference values divided by a uniform stretch; see [`NonlocalOperator::update_conductivities`].
//! Spatially variable coefficients (σ/λ per node, mechano-electric feedback) enter only
//! through `ψ = L_0 φ`, which the caller computes.
//!
//! `apply_nonlocal` costs O(N log N), does not allocate, and returns the same bits for any
//! number of threads: the work is split into fixed blocks, each computed by the same serial
//! code. Around, it is a real FFT. Along, it is a DCT-I (an FFT of length `M`) when `M` is
//! 7-smooth, and otherwise a zero-padded convolution of 5-smooth length `L ≥ M + n2 − 1`.
//! Both give the same operator; grids with `n2 − 1` a power of two are the fastest.
//! `apply_nonlocal_direct` evaluates the same discrete sum in O(N²), with a kernel table
//! computed independently of the FFT path.
//!
//! # Usage
//! ```text
//! let mut op = NonlocalOperator::new(&NonlocalParams { n1, n2, h1, h2, sigma_i, sigma_o })?;
//! // ψ = L_0 φ from the caller's own stencil (variable σ_0/λ allowed), then:
//! op.apply_total(&psi, &mut i_m); // I_m = c·ψ + N ψ
//! ```

use crate::params::{Checks, ParamErrors};
use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

mod kernel;

pub use kernel::{
    cell_pv_local_coefficient, continuous_kernel, continuous_symbol, directional_mean,
    lattice_factor, sampled_kernel_local_coefficient, torus_kernel, LayerCoefficients,
};

type C64 = Complex<f64>;

/// Grid and frozen conductivities of the longitudinal layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonlocalParams {
    /// Nodes around (periodic).
    pub n1: usize,
    /// Nodes along (end rings `0` and `n2−1` carry no-flux conditions).
    pub n2: usize,
    /// Spacing around, cm.
    pub h1: f64,
    /// Spacing along, cm.
    pub h2: f64,
    /// Intracellular surface conductivities `[σ_i1, σ_i2]` (mS; already multiplied by the
    /// volume-to-surface ratio).
    pub sigma_i: [f64; 2],
    /// Interstitial surface conductivities `[σ_01, σ_02]` (mS).
    pub sigma_o: [f64; 2],
}

/// How the nonlocal part is discretised (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NonlocalScheme {
    /// The exact discrete remainder on the 5-point/DCT-I symbols; local coefficient `(a1+a2)/2`.
    #[default]
    DiscreteSpectral,
    /// The corrected continuous kernel sampled at grid offsets; lattice-consistent local coefficient.
    SampledKernel,
}

/// Fixed number of work blocks (independent of the thread count, so the results are too).
const MAX_BLOCKS: usize = 16;
/// Grids with at least this many nodes use rayon by default.
const PAR_THRESHOLD: usize = 16 * 1024;

/// The nonlocal operator `I_m2 = N ψ` on a fixed grid with frozen conductivities.
pub struct NonlocalOperator {
    p: NonlocalParams,
    scheme: NonlocalScheme,
    coef: LayerCoefficients,
    local: f64,
    /// `M = 2(n2−1)`: the length of the even extension along.
    m: usize,
    /// `n1/2 + 1`: the number of real-FFT wavenumbers around.
    nk1: usize,
    /// Remainder symbol `r(k1, k2)`, `k1 < nk1`, `k2 < n2`, at `k1·n2 + k2` (unscaled).
    symbol: Vec<f64>,
    /// The same symbol times `1/(n1·M)`.
    symbol_scaled: Vec<f64>,
    /// Sampled-kernel table on the extended torus (SampledKernel only), at `dj·n1 + di`.
    sampled_table: Vec<f64>,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    /// Forward FFT of length `M` (the DCT-I path; also used to build the padded spectra).
    fft_m: Arc<dyn Fft<f64>>,
    /// The along transform: DCT-I by an FFT of length `M`, or a zero-padded convolution of
    /// 5-smooth length `L ≥ M + n2 − 1` when `M` has a prime factor above 7.
    along: Along,
    /// Length of one column buffer (`M` or `L`).
    clen: usize,
    rowbuf: Vec<f64>,
    rowspec: Vec<Complex<f64>>,
    colbuf: Vec<Complex<f64>>,
    row_chunk: usize,
    col_chunk: usize,
    row_slen: usize,
    col_slen: usize,
    row_scratch: Vec<Complex<f64>>,
    col_scratch: Vec<Complex<f64>>,
    parallel: bool,
}

/// How the along direction is transformed (both give the same operator to round-off).
enum Along {
    /// Even extension of length `M`, FFT, multiply by the symbol, FFT again.
    Even,
    /// Circular convolution of length `L` of the even extension (one period, zero padded) with
    /// the along kernel of each wavenumber around, unrolled over `d ∈ [−(M−1), n2−1]`.
    Padded {
        fwd: Arc<dyn Fft<f64>>,
        inv: Arc<dyn Fft<f64>>,
        /// Spectra of the unrolled kernels, `nk1 × L`, including all normalisations.
        kspec: Vec<Complex<f64>>,
    },
}

/// Is `n` free of prime factors above `p`?
fn is_smooth(mut n: usize, p: usize) -> bool {
    for f in [2usize, 3, 5, 7] {
        if f > p {
            break;
        }
        while n.is_multiple_of(f) {
            n /= f;
        }
    }
    n == 1
}

/// The smallest 5-smooth integer ≥ `n`.
fn next_smooth(n: usize) -> usize {
    (n.max(1)..).find(|&k| is_smooth(k, 5)).unwrap()
}

fn check_params(p: &NonlocalParams) -> Result<LayerCoefficients, ParamErrors> {
    let mut c = Checks::new();
    if p.n1 < 2 {
        c.fail("n1", p.n1, "must be ≥ 2");
    }
    if p.n2 < 2 {
        c.fail("n2", p.n2, "must be ≥ 2");
    }
    if p.n1.checked_mul(2 * p.n2).is_none() {
        c.fail("n1 × n2", p.n1 * p.n2, "grid too large");
    }
    c.require("h1", p.h1, p.h1 > 0.0, "must be finite and > 0 (cm)")
        .require("h2", p.h2, p.h2 > 0.0, "must be finite and > 0 (cm)");
    c.finish()?;
    LayerCoefficients::new(p.sigma_i, p.sigma_o)
}

impl NonlocalOperator {
    /// Builds the default [`NonlocalScheme::DiscreteSpectral`] operator.
    pub fn new(p: &NonlocalParams) -> Result<Self, ParamErrors> {
        Self::with_scheme(p, NonlocalScheme::DiscreteSpectral)
    }

    /// Builds the operator with the chosen scheme. It plans the FFTs and allocates every buffer.
    pub fn with_scheme(p: &NonlocalParams, scheme: NonlocalScheme) -> Result<Self, ParamErrors> {
        let m = 2 * (p.n2.max(2) - 1);
        Self::build(p, scheme, !is_smooth(m, 7))
    }

    fn build(
        p: &NonlocalParams,
        scheme: NonlocalScheme,
        padded: bool,
    ) -> Result<Self, ParamErrors> {
        let coef = check_params(p)?;
        let (n1, n2) = (p.n1, p.n2);
        let m = 2 * (n2 - 1);
        let nk1 = n1 / 2 + 1;
        let mut rplanner = RealFftPlanner::<f64>::new();
        let r2c = rplanner.plan_fft_forward(n1);
        let c2r = rplanner.plan_fft_inverse(n1);
        let mut planner = FftPlanner::<f64>::new();
        let fft_m = planner.plan_fft_forward(m);
        let (along, clen, along_fft) = if padded {
            let l = next_smooth(m + n2 - 1);
            let fwd = planner.plan_fft_forward(l);
            let inv = planner.plan_fft_inverse(l);
            let slen = fwd
                .get_inplace_scratch_len()
                .max(inv.get_inplace_scratch_len());
            let kspec = vec![Complex::new(0.0, 0.0); nk1 * l];
            (
                Along::Padded {
                    fwd: fwd.clone(),
                    inv,
                    kspec,
                },
                l,
                slen,
            )
        } else {
            (Along::Even, m, fft_m.get_inplace_scratch_len())
        };
        let row_chunk = n2.div_ceil(MAX_BLOCKS.min(n2));
        let col_chunk = nk1.div_ceil(MAX_BLOCKS.min(nk1));
        let row_blocks = n2.div_ceil(row_chunk);
        let col_blocks = nk1.div_ceil(col_chunk);
        let row_slen = r2c.get_scratch_len().max(c2r.get_scratch_len()).max(1);
        let col_slen = along_fft.max(1);
        let mut op = Self {
            p: *p,
            scheme,
            coef,
            local: 0.0,
            m,
            nk1,
            symbol: vec![0.0; nk1 * n2],
            symbol_scaled: vec![0.0; nk1 * n2],
            sampled_table: Vec::new(),
            r2c,
            c2r,
            fft_m,
            along,
            clen,
            rowbuf: vec![0.0; n1 * n2],
            rowspec: vec![Complex::new(0.0, 0.0); nk1 * n2],
            colbuf: vec![Complex::new(0.0, 0.0); nk1 * clen],
            row_chunk,
            col_chunk,
            row_slen,
            col_slen,
            row_scratch: vec![Complex::new(0.0, 0.0); row_blocks * row_slen],
            col_scratch: vec![Complex::new(0.0, 0.0); col_blocks * col_slen],
            parallel: n1 * n2 >= PAR_THRESHOLD,
        };
        op.build_symbol();
        Ok(op)
    }

    /// (Re)computes the local coefficient and the remainder symbol from `self.coef`.
    fn build_symbol(&mut self) {
        let (n1, n2, m, nk1) = (self.p.n1, self.p.n2, self.m, self.nk1);
        let c = self.coef;
        match self.scheme {
            NonlocalScheme::DiscreteSpectral => {
                self.local = directional_mean(&c);
                let (h1, h2) = (self.p.h1, self.p.h2);
                for k1 in 0..nk1 {
                    let s1 = (PI * k1 as f64 / n1 as f64).sin();
                    let g1k = c.g[0] * 4.0 / (h1 * h1) * s1 * s1;
                    for k2 in 0..n2 {
                        let s2 = (PI * k2 as f64 / m as f64).sin();
                        let g2k = c.g[1] * 4.0 / (h2 * h2) * s2 * s2;
                        let d = g1k + g2k;
                        // r = m_h − (a1+a2)/2 = Δa (w_h − 1/2): exactly 0 when Δa = 0.
                        let r = if d > 0.0 { c.da * (g1k / d - 0.5) } else { 0.0 };
                        self.symbol[k1 * n2 + k2] = r;
                    }
                }
            }
            NonlocalScheme::SampledKernel => {
                self.local = sampled_kernel_local_coefficient(&c, self.p.h1, self.p.h2);
                let table = sampled_kernel_table(&self.p, &c);
                // The table is real and even in both offsets, so its 2-D DFT is real.
                let mut planner = FftPlanner::<f64>::new();
                let f1 = planner.plan_fft_forward(n1);
                let fm = planner.plan_fft_forward(m);
                let mut buf: Vec<Complex<f64>> =
                    table.iter().map(|&v| Complex::new(v, 0.0)).collect();
                for row in buf.chunks_mut(n1) {
                    f1.process(row);
                }
                let mut col = vec![Complex::new(0.0, 0.0); m];
                for k1 in 0..nk1 {
                    for (dj, v) in col.iter_mut().enumerate() {
                        *v = buf[dj * n1 + k1];
                    }
                    fm.process(&mut col);
                    for (s, v) in self.symbol[k1 * n2..(k1 + 1) * n2].iter_mut().zip(&col) {
                        *s = v.re;
                    }
                }
                self.sampled_table = table;
            }
        }
        let scale = 1.0 / (n1 as f64 * m as f64);
        for (s, &r) in self.symbol_scaled.iter_mut().zip(&self.symbol) {
            *s = r * scale;
        }
        if let Along::Padded { fwd, kspec, .. } = &mut self.along {
            // Along kernel of wavenumber k1 (with the 1/n1 of the inverse around):
            // K(d) = (1/(n1 M)) Σ_{k2<M} r(k1, k2) e^{2πi k2 d/M}, real and even, M-periodic.
            let l = kspec.len() / nk1;
            let mut col = vec![Complex::new(0.0, 0.0); m];
            let mut scr = vec![
                Complex::new(0.0, 0.0);
                self.fft_m
                    .get_inplace_scratch_len()
                    .max(fwd.get_inplace_scratch_len())
                    .max(1)
            ];
            for k1 in 0..nk1 {
                let sym = &self.symbol_scaled[k1 * n2..(k1 + 1) * n2];
                for (k2, v) in col.iter_mut().enumerate() {
                    *v = Complex::new(sym[k2.min(m - k2)], 0.0);
                }
                self.fft_m.process_with_scratch(&mut col, &mut scr);
                let ks = &mut kspec[k1 * l..(k1 + 1) * l];
                ks.iter_mut().for_each(|v| *v = Complex::new(0.0, 0.0));
                // Unroll d ∈ [−(M−1), n2−1] into slots d mod L; include the 1/L of the inverse.
                for d in -(m as i64 - 1)..=(n2 as i64 - 1) {
                    let km = col[d.rem_euclid(m as i64) as usize].re;
                    ks[d.rem_euclid(l as i64) as usize] = Complex::new(km / l as f64, 0.0);
                }
                fwd.process_with_scratch(ks, &mut scr);
            }
        }
    }

    /// Replaces the frozen conductivities, e.g. with the reference values divided by a uniform
    /// stretch (`σ_α/λ_α`). Costs O(N) (O(N log N) on the padded along path, which allocates
    /// a temporary column). The DiscreteSpectral operator depends only on `a1`, `a2` (unchanged
    /// by `σ → σ/λ`) and on `G1/G2`; a change `δ` of `ln(G1/G2)` changes `N` by at most
    /// `|Δa|·|δ|/4` in norm.
    pub fn update_conductivities(
        &mut self,
        sigma_i: [f64; 2],
        sigma_o: [f64; 2],
    ) -> Result<(), ParamErrors> {
        self.coef = LayerCoefficients::new(sigma_i, sigma_o)?;
        self.p.sigma_i = sigma_i;
        self.p.sigma_o = sigma_o;
        self.build_symbol();
        Ok(())
    }

    /// Local coefficient `c` such that `I_m1 = c·ψ` and `I_m = cψ + Nψ`.
    /// `DiscreteSpectral`: the directional mean `(a1+a2)/2`. `SampledKernel`:
    /// [`sampled_kernel_local_coefficient`]. Both equal `1/(1+μ)` when `μ1 = μ2`.
    pub fn local_coefficient(&self) -> f64 {
        self.local
    }

    /// The parameters the operator was built with.
    pub fn params(&self) -> &NonlocalParams {
        &self.p
    }
    /// The scheme.
    pub fn scheme(&self) -> NonlocalScheme {
        self.scheme
    }
    /// The derived layer constants.
    pub fn coefficients(&self) -> &LayerCoefficients {
        &self.coef
    }
    /// Length `M = 2(n2−1)` of the even extension along.
    pub fn extended_len(&self) -> usize {
        self.m
    }
    /// Remainder symbol `r(k1, k2)` on the DCT-I/Fourier modes `cos(2πk1 i/n1)·cos(πk2 j/(n2−1))`,
    /// with `k1 ≤ n1/2` and `k2 < n2`. Cosine modes are eigenvectors:
    /// `N(mode) = r·mode`.
    pub fn remainder_symbol(&self, k1: usize, k2: usize) -> f64 {
        self.symbol[k1 * self.p.n2 + k2]
    }
    /// Uses rayon or not. The result does not depend on this setting.
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
    }

    /// `I_m2 = N ψ` (ψ = L_0 φ from the caller), written to `out`. Costs O(N log N) and
    /// does not allocate.
    pub fn apply_nonlocal(&mut self, psi: &[f64], out: &mut [f64]) {
        let (n1, n2) = (self.p.n1, self.p.n2);
        assert_eq!(psi.len(), n1 * n2, "nonlocal: psi has the wrong length");
        assert_eq!(out.len(), n1 * n2, "nonlocal: out has the wrong length");
        let m = self.m;
        let nk1 = self.nk1;
        let (rc, cc) = (self.row_chunk, self.col_chunk);
        let (rsl, csl) = (self.row_slen, self.col_slen);
        let par = self.parallel;
        let clen = self.clen;
        let Self {
            r2c,
            c2r,
            fft_m,
            along,
            rowbuf,
            rowspec,
            colbuf,
            row_scratch,
            col_scratch,
            symbol_scaled,
            ..
        } = self;
        let r2c: &dyn RealToComplex<f64> = &**r2c;
        let c2r: &dyn ComplexToReal<f64> = &**c2r;
        let fft_m: &dyn Fft<f64> = &**fft_m;

        // Stage 1: real FFT around, row by row.
        {
            let stage1 = |pb: &[f64], bb: &mut [f64], sb: &mut [C64], scr: &mut [C64]| {
                for ((prow, brow), srow) in
                    pb.chunks(n1).zip(bb.chunks_mut(n1)).zip(sb.chunks_mut(nk1))
                {
                    brow.copy_from_slice(prow);
                    r2c.process_with_scratch(brow, srow, scr)
                        .expect("r2c length");
                }
            };
            if par {
                psi.par_chunks(rc * n1)
                    .zip(rowbuf.par_chunks_mut(rc * n1))
                    .zip(
                        rowspec
                            .par_chunks_mut(rc * nk1)
                            .zip(row_scratch.par_chunks_mut(rsl)),
                    )
                    .for_each(|((pb, bb), (sb, scr))| stage1(pb, bb, sb, scr));
            } else {
                psi.chunks(rc * n1)
                    .zip(rowbuf.chunks_mut(rc * n1))
                    .zip(
                        rowspec
                            .chunks_mut(rc * nk1)
                            .zip(row_scratch.chunks_mut(rsl)),
                    )
                    .for_each(|((pb, bb), (sb, scr))| stage1(pb, bb, sb, scr));
            }
        }
        // Stage 2: per wavenumber around, the along transform. Columns are gathered block-wise
        // (rows of `rowspec` are read in contiguous runs).
        {
            let rowspec: &[Complex<f64>] = rowspec;
            let sym: &[f64] = symbol_scaled;
            let along: &Along = along;
            let stage2 = |b: usize, cb: &mut [C64], scr: &mut [C64]| {
                let k1_0 = b * cc;
                let ncols = cb.len() / clen;
                for j in 0..n2 {
                    let row = &rowspec[j * nk1 + k1_0..j * nk1 + k1_0 + ncols];
                    for (c, &v) in row.iter().enumerate() {
                        cb[c * clen + j] = v;
                    }
                }
                for (c, col) in cb.chunks_mut(clen).enumerate() {
                    let k1 = k1_0 + c;
                    for j in 1..n2 - 1 {
                        col[m - j] = col[j];
                    }
                    match along {
                        Along::Even => {
                            // DCT-I: the product of an even sequence and an even symbol is
                            // even, so the forward FFT also serves as the inverse.
                            fft_m.process_with_scratch(col, scr);
                            let s = &sym[k1 * n2..(k1 + 1) * n2];
                            for (k2, v) in col.iter_mut().enumerate() {
                                *v *= s[k2.min(m - k2)];
                            }
                            fft_m.process_with_scratch(col, scr);
                        }
                        Along::Padded { fwd, inv, kspec } => {
                            col[m..]
                                .iter_mut()
                                .for_each(|v| *v = Complex::new(0.0, 0.0));
                            fwd.process_with_scratch(col, scr);
                            let ks = &kspec[k1 * clen..(k1 + 1) * clen];
                            for (v, k) in col.iter_mut().zip(ks) {
                                *v *= k;
                            }
                            inv.process_with_scratch(col, scr);
                        }
                    }
                }
            };
            if par {
                colbuf
                    .par_chunks_mut(cc * clen)
                    .zip(col_scratch.par_chunks_mut(csl))
                    .enumerate()
                    .for_each(|(b, (cb, scr))| stage2(b, cb, scr));
            } else {
                colbuf
                    .chunks_mut(cc * clen)
                    .zip(col_scratch.chunks_mut(csl))
                    .enumerate()
                    .for_each(|(b, (cb, scr))| stage2(b, cb, scr));
            }
        }
        // Stage 3: gather rows and do the inverse real FFT around.
        {
            let colbuf: &[Complex<f64>] = colbuf;
            let even = n1 % 2 == 0;
            let stage3 = |b: usize, ob: &mut [f64], sb: &mut [C64], scr: &mut [C64]| {
                let j0 = b * rc;
                let nrows = ob.len() / n1;
                for k1 in 0..nk1 {
                    let col = &colbuf[k1 * clen + j0..k1 * clen + j0 + nrows];
                    for (r, &v) in col.iter().enumerate() {
                        sb[r * nk1 + k1] = v;
                    }
                }
                for (orow, srow) in ob.chunks_mut(n1).zip(sb.chunks_mut(nk1)) {
                    srow[0].im = 0.0;
                    if even {
                        srow[nk1 - 1].im = 0.0;
                    }
                    c2r.process_with_scratch(srow, orow, scr)
                        .expect("c2r length");
                }
            };
            if par {
                out.par_chunks_mut(rc * n1)
                    .zip(rowspec.par_chunks_mut(rc * nk1))
                    .zip(row_scratch.par_chunks_mut(rsl))
                    .enumerate()
                    .for_each(|(b, ((ob, sb), scr))| stage3(b, ob, sb, scr));
            } else {
                out.chunks_mut(rc * n1)
                    .zip(rowspec.chunks_mut(rc * nk1))
                    .zip(row_scratch.chunks_mut(rsl))
                    .enumerate()
                    .for_each(|(b, ((ob, sb), scr))| stage3(b, ob, sb, scr));
            }
        }
    }

    /// The full transmembrane operator `I_m = cψ + Nψ` (eq 10 without the ionic current).
    pub fn apply_total(&mut self, psi: &[f64], out: &mut [f64]) {
        self.apply_nonlocal(psi, out);
        let c = self.local;
        for (o, &p) in out.iter_mut().zip(psi) {
            *o += c * p;
        }
    }

    /// The real-space kernel of `N` on the extended torus `n1 × M`, at `dj·n1 + di`. The
    /// operator is `out(i,j) = Σ_{i',j'} ψ(i',j')·[K(i−i', j−j') + [0<j'<n2−1]·K(i−i', j+j')]`
    /// (indices mod `n1`, `M`). `DiscreteSpectral`: computed by direct cosine sums of the
    /// symbol, O(n1·M·(n1+M)), independent of the FFT path. `SampledKernel`: the sampled
    /// continuous kernel times `h1h2`, zero at the origin.
    pub fn kernel_table(&self) -> Vec<f64> {
        let (n1, n2, m, nk1) = (self.p.n1, self.p.n2, self.m, self.nk1);
        if self.scheme == NonlocalScheme::SampledKernel {
            return self.sampled_table.clone();
        }
        let cm: Vec<f64> = (0..m)
            .map(|t| (2.0 * PI * t as f64 / m as f64).cos())
            .collect();
        let c1: Vec<f64> = (0..n1)
            .map(|t| (2.0 * PI * t as f64 / n1 as f64).cos())
            .collect();
        // T[k1][dj] = Σ_{k2<M} r(k1, min(k2, M−k2)) cos(2πk2 dj/M)
        let mut t = vec![0.0; nk1 * m];
        for k1 in 0..nk1 {
            for dj in 0..m {
                let mut s = 0.0;
                for k2 in 0..m {
                    s += self.symbol[k1 * n2 + k2.min(m - k2)] * cm[(k2 * dj) % m];
                }
                t[k1 * m + dj] = s;
            }
        }
        let scale = 1.0 / (n1 as f64 * m as f64);
        let mut k = vec![0.0; n1 * m];
        for dj in 0..m {
            for di in 0..n1 {
                let mut s = 0.0;
                for k1 in 0..n1 {
                    s += t[k1.min(n1 - k1) * m + dj] * c1[(k1 * di) % n1];
                }
                k[dj * n1 + di] = s * scale;
            }
        }
        k
    }

    /// Direct O(N²) evaluation of the same discrete sum as [`Self::apply_nonlocal`], for
    /// verification on small grids. See [`Self::kernel_table`] for the sum.
    pub fn apply_nonlocal_direct(&self, psi: &[f64], out: &mut [f64]) {
        let (n1, n2, m) = (self.p.n1, self.p.n2, self.m);
        assert_eq!(psi.len(), n1 * n2, "nonlocal: psi has the wrong length");
        assert_eq!(out.len(), n1 * n2, "nonlocal: out has the wrong length");
        let kt = self.kernel_table();
        for j in 0..n2 {
            for i in 0..n1 {
                let mut s = 0.0;
                for jp in 0..n2 {
                    let d_direct = (j + m - jp) % m;
                    let d_image = (j + jp) % m;
                    let image = jp > 0 && jp < n2 - 1;
                    for ip in 0..n1 {
                        let di = (i + n1 - ip) % n1;
                        let v = psi[ip + n1 * jp];
                        s += kt[d_direct * n1 + di] * v;
                        if image {
                            s += kt[d_image * n1 + di] * v;
                        }
                    }
                }
                out[i + n1 * j] = s;
            }
        }
    }
}

/// The sampled-kernel table `h1h2·K_torus(offset)` on the extended `n1 × M` torus (zero self
/// weight), at `dj·n1 + di`.
fn sampled_kernel_table(p: &NonlocalParams, c: &LayerCoefficients) -> Vec<f64> {
    let (n1, m) = (p.n1, 2 * (p.n2 - 1));
    let (p1, p2) = (n1 as f64 * p.h1, m as f64 * p.h2);
    let mut t = vec![0.0; n1 * m];
    if c.da == 0.0 {
        return t;
    }
    let wrap = |d: usize, n: usize| {
        if 2 * d <= n {
            d as f64
        } else {
            d as f64 - n as f64
        }
    };
    for dj in 0..m {
        for di in 0..n1 {
            if di == 0 && dj == 0 {
                continue;
            }
            let x1 = wrap(di, n1) * p.h1;
            let x2 = wrap(dj, m) * p.h2;
            t[dj * n1 + di] = p.h1 * p.h2 * torus_kernel(c, p1, p2, x1, x2);
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small deterministic generator (SplitMix64), so no dev-dependency is needed.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            let mut g = crate::rng::SplitMix64(self.0);
            let v = g.symmetric();
            self.0 = g.0;
            v
        }
        fn vec(&mut self, n: usize) -> Vec<f64> {
            (0..n).map(|_| self.next()).collect()
        }
    }

    /// A longitudinal-layer-like parameter set: strongly anisotropic intracellular space,
    /// unequal ratios (μ1 = 4, μ2 = 0.25), G1/G2 = 1/4.
    const SI: [f64; 2] = [0.05, 0.8];
    const SO: [f64; 2] = [0.2, 0.2];

    fn params(n1: usize, n2: usize, h1: f64, h2: f64) -> NonlocalParams {
        NonlocalParams {
            n1,
            n2,
            h1,
            h2,
            sigma_i: SI,
            sigma_o: SO,
        }
    }

    /// The caller's node-centred 5-point `∇·(σ∇φ)`: periodic around, no-flux (ghost) ends.
    fn lap(p: &NonlocalParams, s: [f64; 2], phi: &[f64]) -> Vec<f64> {
        let (n1, n2) = (p.n1, p.n2);
        let mut out = vec![0.0; n1 * n2];
        for j in 0..n2 {
            for i in 0..n1 {
                let c = phi[i + n1 * j];
                let e = phi[(i + 1) % n1 + n1 * j];
                let w = phi[(i + n1 - 1) % n1 + n1 * j];
                let d1 = (e - 2.0 * c + w) / (p.h1 * p.h1);
                let d2 = if j == 0 {
                    2.0 * (phi[i + n1] - c)
                } else if j == n2 - 1 {
                    2.0 * (phi[i + n1 * (j - 1)] - c)
                } else {
                    phi[i + n1 * (j + 1)] - 2.0 * c + phi[i + n1 * (j - 1)]
                } / (p.h2 * p.h2);
                out[i + n1 * j] = s[0] * d1 + s[1] * d2;
            }
        }
        out
    }

    fn weights(p: &NonlocalParams) -> Vec<f64> {
        (0..p.n1 * p.n2)
            .map(|k| {
                let j = k / p.n1;
                if j == 0 || j == p.n2 - 1 {
                    0.5
                } else {
                    1.0
                }
            })
            .collect()
    }

    fn wdot(w: &[f64], x: &[f64], y: &[f64]) -> f64 {
        w.iter().zip(x).zip(y).map(|((w, x), y)| w * x * y).sum()
    }

    fn max_abs(x: &[f64]) -> f64 {
        x.iter().fold(0.0f64, |a, v| a.max(v.abs()))
    }

    fn max_diff(x: &[f64], y: &[f64]) -> f64 {
        x.iter()
            .zip(y)
            .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()))
    }

    #[test]
    fn fft_matches_direct_quadrature() {
        let mut rng = Rng(7);
        for scheme in [
            NonlocalScheme::DiscreteSpectral,
            NonlocalScheme::SampledKernel,
        ] {
            for &(n1, n2, h1, h2) in &[
                (16, 12, 0.1, 0.1),
                (24, 20, 0.05, 0.12),
                (15, 9, 0.1, 0.2),
                (8, 2, 0.1, 0.1),
                (12, 5, 0.1, 0.1),
                (9, 14, 0.2, 0.1),
            ] {
                let p = params(n1, n2, h1, h2);
                let mut op = NonlocalOperator::with_scheme(&p, scheme).unwrap();
                let psi = rng.vec(n1 * n2);
                let mut a = vec![0.0; n1 * n2];
                let mut b = vec![0.0; n1 * n2];
                op.apply_nonlocal(&psi, &mut a);
                op.apply_nonlocal_direct(&psi, &mut b);
                let rel = max_diff(&a, &b) / max_abs(&b);
                eprintln!("{scheme:?} {n1}x{n2}: FFT vs direct rel {rel:e}");
                assert!(max_abs(&b) > 1e-3, "{scheme:?} {n1}x{n2}: trivial output");
                assert!(
                    rel < 1e-12,
                    "{scheme:?} {n1}x{n2}: FFT vs direct rel {rel:e}"
                );
                // Parallel path, same bits.
                op.set_parallel(true);
                let mut c = vec![0.0; n1 * n2];
                op.apply_nonlocal(&psi, &mut c);
                assert_eq!(a, c, "{scheme:?} {n1}x{n2}: parallel path differs");
            }
        }
    }

    #[test]
    fn along_paths_agree() {
        // The DCT-I path (FFT of length M) and the zero-padded convolution path give the same
        // operator; `with_scheme` picks the padded one when M has a prime factor above 7.
        assert!(matches!(
            NonlocalOperator::new(&params(16, 12, 0.1, 0.1))
                .unwrap()
                .along,
            Along::Padded { .. }
        ));
        assert!(matches!(
            NonlocalOperator::new(&params(15, 9, 0.1, 0.1))
                .unwrap()
                .along,
            Along::Even
        ));
        let mut rng = Rng(13);
        for scheme in [
            NonlocalScheme::DiscreteSpectral,
            NonlocalScheme::SampledKernel,
        ] {
            for &(n1, n2) in &[(12usize, 9usize), (10, 12), (9, 17), (6, 2), (7, 3)] {
                let p = params(n1, n2, 0.1, 0.07);
                let mut a = NonlocalOperator::build(&p, scheme, false).unwrap();
                let mut b = NonlocalOperator::build(&p, scheme, true).unwrap();
                let psi = rng.vec(n1 * n2);
                let (mut oa, mut ob) = (vec![0.0; n1 * n2], vec![0.0; n1 * n2]);
                a.apply_nonlocal(&psi, &mut oa);
                b.apply_nonlocal(&psi, &mut ob);
                let rel = max_diff(&oa, &ob) / max_abs(&oa);
                assert!(rel < 1e-13, "{scheme:?} {n1}x{n2}: paths differ by {rel:e}");
            }
        }
    }

    #[test]
    fn vanishes_for_equal_ratios() {
        let mut rng = Rng(11);
        // μ1 = μ2 = 2 (0.2/0.1 and 2.0/1.0 round to the same double), anisotropic σ.
        for (si, so) in [
            ([1.0, 0.1], [2.0, 0.2]),
            ([0.03, 0.6], [0.03, 0.6]),
            ([0.7, 0.07], [0.35, 0.035]),
        ] {
            let mu = so[0] / si[0];
            for scheme in [
                NonlocalScheme::DiscreteSpectral,
                NonlocalScheme::SampledKernel,
            ] {
                let p = NonlocalParams {
                    n1: 20,
                    n2: 13,
                    h1: 0.1,
                    h2: 0.07,
                    sigma_i: si,
                    sigma_o: so,
                };
                let mut op = NonlocalOperator::with_scheme(&p, scheme).unwrap();
                let phi = rng.vec(p.n1 * p.n2);
                let psi = lap(&p, so, &phi);
                let mut out = vec![0.0; psi.len()];
                op.apply_nonlocal(&psi, &mut out);
                assert!(
                    max_abs(&out) <= 1e-15 * max_abs(&psi),
                    "{scheme:?}: nonlocal part {:e}",
                    max_abs(&out)
                );
                let c = op.local_coefficient();
                assert!((c - 1.0 / (1.0 + mu)).abs() < 1e-15, "{scheme:?}: c = {c}");
                // The layer is the local operator ψ/(1+μ) (eq 14), and it equals the exact
                // discrete bidomain, since L_i = L_0/μ.
                let im: Vec<f64> = psi.iter().zip(&out).map(|(p, n)| c * p + n).collect();
                let loc: Vec<f64> = psi.iter().map(|p| p / (1.0 + mu)).collect();
                assert!(max_diff(&im, &loc) <= 1e-14 * max_abs(&loc));
            }
        }
    }

    /// Independent real-space reference: solve `(L_i+L_0) u = L_0 φ` by CG in the
    /// trapezoid-weighted inner product, then `I_m = L_i u`.
    fn bidomain_reference(p: &NonlocalParams, phi: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = phi.len();
        let w = weights(p);
        let psi = lap(p, p.sigma_o, phi);
        let g = [p.sigma_i[0] + p.sigma_o[0], p.sigma_i[1] + p.sigma_o[1]];
        // A = −W L_G (symmetric positive semi-definite; kernel = constants), b = −W ψ.
        let apply =
            |x: &[f64]| -> Vec<f64> { lap(p, g, x).iter().zip(&w).map(|(v, w)| -v * w).collect() };
        let mut b: Vec<f64> = psi.iter().zip(&w).map(|(v, w)| -v * w).collect();
        let mean = b.iter().sum::<f64>() / n as f64;
        b.iter_mut().for_each(|v| *v -= mean);
        let mut x = vec![0.0; n];
        let mut r = b.clone();
        let mut d = r.clone();
        let mut rr: f64 = r.iter().map(|v| v * v).sum();
        let bb = rr;
        for _ in 0..20 * n {
            if rr <= 1e-30 * bb {
                break;
            }
            let ad = apply(&d);
            let alpha = rr / d.iter().zip(&ad).map(|(a, b)| a * b).sum::<f64>();
            x.iter_mut().zip(&d).for_each(|(x, d)| *x += alpha * d);
            r.iter_mut().zip(&ad).for_each(|(r, a)| *r -= alpha * a);
            let rr2: f64 = r.iter().map(|v| v * v).sum();
            let beta = rr2 / rr;
            rr = rr2;
            d.iter_mut().zip(&r).for_each(|(d, r)| *d = r + beta * *d);
        }
        assert!(rr <= 1e-28 * bb, "CG did not converge");
        (psi, lap(p, p.sigma_i, &x))
    }

    #[test]
    fn equals_exact_discrete_bidomain() {
        let mut rng = Rng(3);
        for &(n1, n2, h1, h2) in &[(24, 13, 0.1, 0.15), (17, 10, 0.2, 0.05)] {
            let p = params(n1, n2, h1, h2);
            let mut op = NonlocalOperator::new(&p).unwrap();
            let phi = rng.vec(n1 * n2);
            let (psi, im_ref) = bidomain_reference(&p, &phi);
            let mut nl = vec![0.0; psi.len()];
            op.apply_nonlocal(&psi, &mut nl);
            let c = op.local_coefficient();
            let im: Vec<f64> = psi.iter().zip(&nl).map(|(p, n)| c * p + n).collect();
            let mut tot = vec![0.0; psi.len()];
            op.apply_total(&psi, &mut tot);
            assert!(max_diff(&im, &tot) <= 1e-15 * max_abs(&tot));
            let rel = max_diff(&im, &im_ref) / max_abs(&im_ref);
            eprintln!("{n1}x{n2}: local+nonlocal vs CG discrete bidomain rel {rel:e}");
            assert!(
                rel < 1e-9,
                "{n1}x{n2}: local+nonlocal vs discrete bidomain rel {rel:e}"
            );
            // And the nonlocal part matters here (unequal ratios).
            assert!(max_abs(&nl) > 0.05 * max_abs(&im_ref));
        }
    }

    /// The exact continuous reduced bidomain for a cosine mode:
    /// `I_m = −(σ_i·k²)(σ_0·k²)/(G·k²) φ`.
    fn exact_im(k1: f64, k2: f64) -> f64 {
        let si = SI[0] * k1 * k1 + SI[1] * k2 * k2;
        let so = SO[0] * k1 * k1 + SO[1] * k2 * k2;
        let g = (SI[0] + SO[0]) * k1 * k1 + (SI[1] + SO[1]) * k2 * k2;
        -si * so / g
    }

    /// Max error of `cψ + Nψ` (with ψ = L_0^h φ) against the exact continuous `I_m`, for
    /// φ = Σ cos(2πp s1/P1) cos(πq s2/L), on the grid `n1 × n2` of a `1 × len` domain.
    fn continuum_error(
        scheme: NonlocalScheme,
        n1: usize,
        n2: usize,
        len: f64,
        local: Option<f64>,
    ) -> f64 {
        let (p1, h1) = (1.0, 1.0 / n1 as f64);
        let h2 = len / (n2 - 1) as f64;
        let p = params(n1, n2, h1, h2);
        let mut op = NonlocalOperator::with_scheme(&p, scheme).unwrap();
        let modes = [(1usize, 1usize, 1.0), (2, 3, 0.5), (0, 2, 0.3), (3, 0, 0.2)];
        let mut phi = vec![0.0; n1 * n2];
        let mut exact = vec![0.0; n1 * n2];
        for &(mp, mq, amp) in &modes {
            let k1 = 2.0 * PI * mp as f64 / p1;
            let k2 = PI * mq as f64 / len;
            for j in 0..n2 {
                for i in 0..n1 {
                    let v = amp * (k1 * i as f64 * h1).cos() * (k2 * j as f64 * h2).cos();
                    phi[i + n1 * j] += v;
                    exact[i + n1 * j] += exact_im(k1, k2) * v;
                }
            }
        }
        let psi = lap(&p, SO, &phi);
        let mut nl = vec![0.0; psi.len()];
        op.apply_nonlocal(&psi, &mut nl);
        let c = local.unwrap_or(op.local_coefficient());
        let im: Vec<f64> = psi.iter().zip(&nl).map(|(p, n)| c * p + n).collect();
        max_diff(&im, &exact) / max_abs(&exact)
    }

    #[test]
    fn converges_to_continuous_bidomain_second_order() {
        // DiscreteSpectral with h1 = h2 cells; SampledKernel with G-square cells (ρ = 1,
        // h2 = 2h1, so the arctan and the lattice coefficients coincide) and with h1 = h2 (ρ = ½).
        let cases: [(NonlocalScheme, f64, usize); 3] = [
            (NonlocalScheme::DiscreteSpectral, 1.0, 1),
            (NonlocalScheme::SampledKernel, 1.0, 2),
            (NonlocalScheme::SampledKernel, 1.0, 1),
        ];
        for (scheme, len, ratio) in cases {
            let errs: Vec<f64> = [16usize, 32, 64]
                .iter()
                .map(|&n1| continuum_error(scheme, n1, n1 / ratio + 1, len, None))
                .collect();
            eprintln!("{scheme:?}, h2/h1 = {ratio}: continuum errors (n1 = 16, 32, 64) {errs:?}");
            for w in errs.windows(2) {
                let order = (w[0] / w[1]).log2();
                assert!(
                    (1.8..2.3).contains(&order),
                    "{scheme:?} ratio {ratio}: errors {errs:?}, order {order}"
                );
            }
            assert!(errs[2] < 5e-3, "{scheme:?}: {errs:?}");
        }
    }

    #[test]
    fn discrete_symbol_converges_to_continuous_symbol() {
        // m_h(k) = c + r_h(k) → m(k) = (σ_i·k²)/(G·k²) at fixed physical k, O(h²).
        let c = LayerCoefficients::new(SI, SO).unwrap();
        let mut errs = Vec::new();
        for n in [16usize, 32, 64, 128] {
            let p = params(n, n + 1, 1.0 / n as f64, 1.0 / n as f64);
            let op = NonlocalOperator::new(&p).unwrap();
            let mut e = 0.0f64;
            for (k1, k2) in [(1usize, 1usize), (2, 1), (1, 3), (3, 2)] {
                let mh = op.local_coefficient() + op.remainder_symbol(k1, k2);
                let m = continuous_symbol(&c, 2.0 * PI * k1 as f64, PI * k2 as f64);
                e = e.max((mh - m).abs() / m);
            }
            errs.push(e);
        }
        eprintln!("symbol rel. errors (n = 16, 32, 64, 128): {errs:?}");
        assert!(
            errs.windows(2).all(|w| (w[0] / w[1]).log2() > 1.9),
            "{errs:?}"
        );
    }

    #[test]
    fn paper_arctan_coefficient_is_inconsistent_off_square_cells() {
        let c = LayerCoefficients::new(SI, SO).unwrap();
        // On G-square cells (h2 = 2h1), the two coefficients agree.
        let (ca, cr) = (
            sampled_kernel_local_coefficient(&c, 0.1, 0.2),
            cell_pv_local_coefficient(&c, 0.1, 0.2),
        );
        assert!((ca - cr).abs() < 1e-15 && (ca - directional_mean(&c)).abs() < 1e-15);
        // With h1 = h2 (ρ = ½), the arctan coefficient leaves an O(1) error that does not
        // shrink under refinement.
        let (h1, h2) = (1.0 / 64.0, 1.0 / 64.0);
        let cr = cell_pv_local_coefficient(&c, h1, h2);
        let ca = sampled_kernel_local_coefficient(&c, h1, h2);
        let e_arctan: Vec<f64> = [32usize, 64]
            .iter()
            .map(|&n| {
                continuum_error(
                    NonlocalScheme::SampledKernel,
                    n,
                    n + 1,
                    1.0,
                    Some(cell_pv_local_coefficient(
                        &c,
                        1.0 / n as f64,
                        1.0 / n as f64,
                    )),
                )
            })
            .collect();
        let e_lattice = continuum_error(NonlocalScheme::SampledKernel, 64, 65, 1.0, None);
        eprintln!("h1 = h2: arctan coefficient {cr}, lattice coefficient {ca}; errors with arctan (n = 32, 64) {e_arctan:?}, with lattice (n = 64) {e_lattice}");
        assert!((ca - cr).abs() > 0.05, "coefficients {ca} {cr}");
        assert!(
            e_arctan[1] > 0.5 * e_arctan[0] && e_arctan[1] > 50.0 * e_lattice,
            "{e_arctan:?} vs {e_lattice}"
        );
    }

    #[test]
    fn lattice_factor_identities() {
        assert!((lattice_factor(1.0) - 0.5).abs() < 1e-15);
        for rho in [0.1, 0.37, 0.8, 1.3, 2.0, 5.0] {
            assert!((lattice_factor(rho) + lattice_factor(1.0 / rho) - 1.0).abs() < 1e-14);
        }
        // D0 = −ρ(π²/3)E2(iρ) + 4 arctan ρ against a brute-force lattice sum of the midpoint
        // errors, Σ_{n≠0} [k(n)ab − ∫_cell k], where k = (y2²−y1²)/|y|⁴ (a = 1, b = ρ).
        for rho in [0.5f64, 2.0, 1.7] {
            let d0_formula = -6.0 / PI * lattice_factor(rho) * PI * PI / 3.0 + 4.0 * rho.atan();
            let (a, b) = (1.0, rho);
            let nmax = 300i64;
            let mut s = 0.0;
            for m in -nmax..=nmax {
                for n in -nmax..=nmax {
                    if m == 0 && n == 0 {
                        continue;
                    }
                    let (y1, y2) = (m as f64 * a, n as f64 * b);
                    let r2 = y1 * y1 + y2 * y2;
                    let k = (y2 * y2 - y1 * y1) / (r2 * r2) * a * b;
                    let (xl, xh, yl, yh) = (y1 - a / 2.0, y1 + a / 2.0, y2 - b / 2.0, y2 + b / 2.0);
                    // k = ∂_{y1}(y1/|y|²), so ∫_cell k = Σ ± arctan.
                    let cell = ((yh / xh).atan() - (yl / xh).atan())
                        - ((yh / xl).atan() - (yl / xl).atan());
                    s += k - cell;
                }
            }
            assert!(
                (s - d0_formula).abs() < 1e-4,
                "rho {rho}: lattice {s} vs formula {d0_formula}"
            );
        }
    }

    #[test]
    fn far_field_kernel_matches_corrected_continuous_kernel() {
        // The kernel of the DiscreteSpectral operator, divided by h1h2, tends to the corrected
        // continuous kernel (periodised on the same torus) at fixed physical offsets, O(h²).
        let c = LayerCoefficients::new(SI, SO).unwrap();
        let mut errs = Vec::new();
        for n in [16usize, 32, 64, 128] {
            // G-square cells (h2/h1 = √(G2/G1) = 2), a 1 × 1 domain (torus 1 × 2).
            let (h1, h2) = (1.0 / n as f64, 2.0 / n as f64);
            let p = params(n, n / 2 + 1, h1, h2);
            let op = NonlocalOperator::new(&p).unwrap();
            let kt = op.kernel_table();
            let m = op.extended_len();
            let (p1, p2) = (n as f64 * h1, m as f64 * h2);
            let mut e = 0.0f64;
            let mut scale = 0.0f64;
            for &(x1, x2) in &[
                (0.25, 0.0),
                (0.0, 0.5),
                (0.25, 0.5),
                (0.125, 0.25),
                (0.5, 1.0),
                (0.375, 0.25),
            ] {
                let (di, dj) = ((x1 / h1).round() as usize, (x2 / h2).round() as usize);
                let kd = kt[dj * n + di] / (h1 * h2);
                let kc = torus_kernel(&c, p1, p2, x1, x2);
                e = e.max((kd - kc).abs());
                scale = scale.max(kc.abs());
                // On the axes the free-space corrected kernel has the sign of the discrete one:
                // positive along s1 and negative along s2 when Δa < 0 (here μ1 > μ2).
                if di == 0 || dj == 0 {
                    let kf = continuous_kernel(&c, x1, x2);
                    assert!(kf * kd > 0.0, "sign of the corrected kernel at ({x1},{x2})");
                }
            }
            errs.push(e / scale);
        }
        eprintln!("far-field kernel rel. errors (n = 16, 32, 64, 128): {errs:?}");
        assert!(errs[3] < 1.5e-3, "{errs:?}");
        assert!(errs.windows(2).all(|w| w[0] / w[1] > 3.0), "{errs:?}");
    }

    #[test]
    fn linear_self_adjoint_conservative_bounded() {
        let mut rng = Rng(5);
        for scheme in [
            NonlocalScheme::DiscreteSpectral,
            NonlocalScheme::SampledKernel,
        ] {
            let p = params(20, 11, 0.1, 0.08);
            let mut op = NonlocalOperator::with_scheme(&p, scheme).unwrap();
            let n = p.n1 * p.n2;
            let w = weights(&p);
            let (x, y) = (rng.vec(n), rng.vec(n));
            let (mut nx, mut ny, mut nxy) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            op.apply_nonlocal(&x, &mut nx);
            op.apply_nonlocal(&y, &mut ny);
            let (al, be) = (0.7, -2.3);
            let xy: Vec<f64> = x.iter().zip(&y).map(|(a, b)| al * a + be * b).collect();
            op.apply_nonlocal(&xy, &mut nxy);
            let lin: Vec<f64> = nx.iter().zip(&ny).map(|(a, b)| al * a + be * b).collect();
            assert!(
                max_diff(&lin, &nxy) < 1e-13 * max_abs(&nxy),
                "{scheme:?}: linearity"
            );
            // Self-adjoint in the trapezoid-weighted inner product (half weight on the end rings).
            let (l, r) = (wdot(&w, &nx, &y), wdot(&w, &x, &ny));
            assert!(
                (l - r).abs() < 1e-13 * l.abs().max(r.abs()).max(1.0),
                "{scheme:?}: <Nx,y>_W {l} vs <x,Ny>_W {r}"
            );
            // In plain ℓ² it is not, which shows the weights matter.
            let (l2, r2) = (wdot(&vec![1.0; n], &nx, &y), wdot(&vec![1.0; n], &x, &ny));
            assert!(
                (l2 - r2).abs() > 1e-6 * l2.abs().max(r2.abs()),
                "{scheme:?}: unexpectedly ℓ²-symmetric"
            );
            // Translation invariance around: shifting ψ by one node shifts Nψ.
            let shift = |v: &[f64]| -> Vec<f64> {
                (0..n)
                    .map(|k| v[(k % p.n1 + p.n1 - 1) % p.n1 + p.n1 * (k / p.n1)])
                    .collect()
            };
            let mut ns = vec![0.0; n];
            op.apply_nonlocal(&shift(&x), &mut ns);
            assert!(
                max_diff(&ns, &shift(&nx)) < 1e-13 * max_abs(&nx),
                "{scheme:?}: shift"
            );
            if scheme == NonlocalScheme::DiscreteSpectral {
                // Conservative: r(0,0) = 0, so the weighted sum of Nψ vanishes.
                let tot = wdot(&w, &nx, &vec![1.0; n]);
                assert!(tot.abs() < 1e-12 * n as f64, "weighted sum {tot}");
                // Bounded: |r| ≤ |Δa|/2, so ‖Nψ‖_W ≤ |Δa|/2 ‖ψ‖_W.
                let da = op.coefficients().da.abs();
                assert!(
                    wdot(&w, &nx, &nx).sqrt() <= 0.5 * da * wdot(&w, &x, &x).sqrt() * (1.0 + 1e-12)
                );
            }
        }
    }

    #[test]
    fn deterministic_across_thread_counts() {
        let p = params(160, 130, 0.05, 0.1);
        let psi = Rng(9).vec(p.n1 * p.n2);
        let mut outs = Vec::new();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut op = NonlocalOperator::new(&p).unwrap();
            let mut out = vec![0.0; psi.len()];
            pool.install(|| op.apply_nonlocal(&psi, &mut out));
            outs.push(out);
        }
        let mut op = NonlocalOperator::new(&p).unwrap();
        op.set_parallel(false);
        let mut serial = vec![0.0; psi.len()];
        op.apply_nonlocal(&psi, &mut serial);
        for o in &outs {
            assert!(o
                .iter()
                .zip(&serial)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn update_conductivities_matches_rebuild() {
        let p = params(12, 7, 0.1, 0.1);
        let mut op = NonlocalOperator::new(&p).unwrap();
        let (si, so) = ([0.04, 0.5], [0.1, 0.3]);
        op.update_conductivities(si, so).unwrap();
        let fresh = NonlocalOperator::new(&NonlocalParams {
            sigma_i: si,
            sigma_o: so,
            ..p
        })
        .unwrap();
        assert_eq!(op.symbol, fresh.symbol);
        assert_eq!(op.local_coefficient(), fresh.local_coefficient());
        // A uniform anisotropic stretch σ_α/λ_α keeps μ_α and Δa, changes ln(G1/G2) by
        // δ = −ln(λ_c/λ_l), and moves N by at most |Δa||δ|/4 (W-norm).
        {
            let pp = params(24, 15, 0.1, 0.1);
            let lam = [1.25, 1.0];
            let scale = |s: [f64; 2]| [s[0] / lam[0], s[1] / lam[1]];
            let mut a = NonlocalOperator::new(&pp).unwrap();
            let mut b = NonlocalOperator::new(&pp).unwrap();
            b.update_conductivities(scale(SI), scale(SO)).unwrap();
            assert!((a.coefficients().da - b.coefficients().da).abs() < 1e-15);
            let psi = Rng(21).vec(pp.n1 * pp.n2);
            let (mut oa, mut ob) = (vec![0.0; psi.len()], vec![0.0; psi.len()]);
            a.apply_nonlocal(&psi, &mut oa);
            b.apply_nonlocal(&psi, &mut ob);
            let w = weights(&pp);
            let d: Vec<f64> = oa.iter().zip(&ob).map(|(x, y)| x - y).collect();
            let bound = a.coefficients().da.abs() * (lam[0] / lam[1]).ln() / 4.0;
            let ratio = wdot(&w, &d, &d).sqrt() / wdot(&w, &psi, &psi).sqrt();
            assert!(ratio > 0.0 && ratio <= bound, "{ratio} vs bound {bound}");
        }
        // Uniform isotropic scaling (σ/λ with λ_c = λ_l) leaves the operator unchanged.
        op.update_conductivities([si[0] / 1.3, si[1] / 1.3], [so[0] / 1.3, so[1] / 1.3])
            .unwrap();
        assert!(op
            .symbol
            .iter()
            .zip(&fresh.symbol)
            .all(|(a, b)| (a - b).abs() < 1e-15));
    }

    #[test]
    fn rejects_bad_parameters() {
        let ok = params(8, 4, 0.1, 0.1);
        assert!(NonlocalOperator::new(&ok).is_ok());
        for bad in [
            NonlocalParams { n1: 1, ..ok },
            NonlocalParams { n2: 1, ..ok },
            NonlocalParams { h1: 0.0, ..ok },
            NonlocalParams { h2: f64::NAN, ..ok },
            NonlocalParams {
                sigma_i: [0.0, 1.0],
                ..ok
            },
            NonlocalParams {
                sigma_o: [1.0, -1.0],
                ..ok
            },
        ] {
            assert!(NonlocalOperator::new(&bad).is_err(), "{bad:?}");
        }
    }
}

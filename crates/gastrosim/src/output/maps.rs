//! PNG figures: "open surface envelope" maps of nodal fields and stacked
//! time-trace plots.
//!
//! # Surface maps ([`write_map_png`])
//!
//! The stomach wall is a tube grid with `n1` nodes around (periodic index
//! `i`) and `n2` nodes along (index `j`, cardia → pylorus); node `k = i + n1*j`.
//! A map shows one nodal scalar field on the unrolled surface:
//!
//! * horizontal axis: the around coordinate `s1` (e.g. angle in degrees).
//!   The periodic seam is closed, so the image spans
//!   `s1[0] ..= s1[0] + P` with period `P = (s1[n1-1] - s1[0]) * n1 / (n1-1)`
//!   (the seam cell gets the mean node spacing: `s1 = 0, 10, …, 350` spans
//!   0…360). The strip between the last node and the right edge interpolates
//!   between node `n1-1` and node `0`, so the left and right image edges both
//!   show node 0 and the picture is continuous across the seam;
//! * vertical axis: the along coordinate `s2`, with `j = 0` (cardia) at the
//!   TOP and `j = n2-1` (pylorus) at the bottom, whether `s2` increases or
//!   decreases with `j`;
//! * colour: bilinear interpolation of the nodal values, mapped through
//!   [`colormap`] (viridis). Non-finite values (NaN, ±inf) are drawn grey in
//!   the half-cell around their node and are excluded from the colour range;
//! * optional region boundaries (thin black lines with a light halo,
//!   half-way between nodes of different region id, following the node
//!   cells) with region names on a light background at the region centroids
//!   (a name whose centroid lies on the seam is written at both edges), and
//!   an optional per-node mask drawn as diagonal hatching over the half-cell
//!   around each flagged node.
//!
//! A vertical colour bar on the right carries tick values and a label
//! composed of the title and the unit.
//!
//! # Time traces ([`write_traces_png`])
//!
//! Stacked panels sharing one x axis, one legend per panel.
//!
//! All text uses the embedded DejaVu Sans font (registered once with
//! plotters as `"sans-serif"`), so no system fonts are needed. Glyphs are
//! placed one by one from the font's own metrics (advance widths, side
//! bearings, kerning), because plotters' ab_glyph path spaces letters
//! unevenly; plotters still rasterises each glyph.

use std::fmt;
use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The embedded font (DejaVu Sans, see `assets/fonts/LICENSE-DejaVu.txt`).
const FONT: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");

/// Font family name under which [`FONT`] is registered with plotters.
const FAMILY: &str = "sans-serif";

/// Size of a map image in pixels.
const MAP_SIZE: (u32, u32) = (1000, 800);

/// Colour of non-finite nodal values.
const NAN_RGB: (u8, u8, u8) = (150, 150, 150);

/// Colour of region boundary lines.
const BOUNDARY_RGB: (u8, u8, u8) = (20, 20, 20);

/// Qualitative palette for trace series (matplotlib "tab10").
const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// Error of the figure writers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MapError {
    /// The input data are inconsistent (lengths, sizes, non-monotone
    /// coordinates, bad colour range, bad output path); the message names
    /// the problem.
    Input(String),
    /// Rendering or writing the image failed (font, drawing, PNG encoding or
    /// file I/O).
    Draw(String),
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapError::Input(m) => write!(f, "invalid plot input: {}", one_line(m)),
            MapError::Draw(m) => write!(f, "plot drawing failed: {}", one_line(m)),
        }
    }
}

impl std::error::Error for MapError {}

/// Collapse line breaks so that `Display` stays on one line.
fn one_line(s: &str) -> String {
    s.split(['\n', '\r'])
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Convert any plotters error into [`MapError::Draw`].
fn de<E: fmt::Display>(e: E) -> MapError {
    MapError::Draw(e.to_string())
}

/// Description of one surface map; see the module documentation for the
/// geometry conventions.
#[derive(Debug, Clone, Copy)]
pub struct MapSpec<'a> {
    /// Figure title, e.g. `"Circumferential stretch lambda_c"`; also used in
    /// the colour-bar label.
    pub title: &'a str,
    /// Unit of the field, e.g. `"1"` or `"mN/cm"`; shown on the colour-bar
    /// label (`"1"` is shown as "dimensionless", `""` omits the unit).
    pub unit: &'a str,
    /// Number of nodes around the tube (periodic), at least 3.
    pub n1: usize,
    /// Number of nodes along the tube (cardia → pylorus), at least 2.
    pub n2: usize,
    /// `n1*n2` nodal values, node `k = i + n1*j`. NaN/±inf are drawn grey.
    pub values: &'a [f64],
    /// `n1` around coordinates, finite and strictly increasing.
    pub s1: &'a [f64],
    /// Label of the horizontal axis, e.g. `"angle from greater curvature (deg)"`.
    pub s1_label: &'a str,
    /// `n2` along coordinates, finite and strictly monotone (either
    /// direction); `j = 0` is drawn at the top.
    pub s2: &'a [f64],
    /// Label of the vertical axis, e.g. `"distance along centreline (cm)"`.
    pub s2_label: &'a str,
    /// Optional `(ids, names)`: `n1*n2` per-node region ids and region names
    /// indexed by id. Boundaries between nodes of different id are drawn as
    /// thin black lines and each region's name is written at its centroid
    /// (circular mean around the tube). An id without a name is labelled
    /// `"region <id>"`; an empty name suppresses the label.
    pub regions: Option<(&'a [u16], &'a [String])>,
    /// Colour range `(lo, hi)` with `lo <= hi`, both finite; values outside
    /// are clamped to the end colours. Default: min..max of the finite data.
    /// A degenerate range (constant field) is widened symmetrically.
    pub range: Option<(f64, f64)>,
    /// Optional `n1*n2` per-node flags (e.g. "wrinkled"), drawn as diagonal
    /// hatching over the colour in the half-cell around each flagged node.
    pub mask: Option<&'a [bool]>,
}

/// One line of a trace panel: `y(t)`; non-finite points break the line.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text (an empty label gives no legend entry).
    pub label: &'a str,
    /// Abscissae (e.g. time), same length as `y`.
    pub t: &'a [f64],
    /// Ordinates, same length as `t`.
    pub y: &'a [f64],
}

/// One panel of a trace figure: a y-axis label and its series.
#[derive(Debug, Clone)]
pub struct PanelSpec<'a> {
    /// Label of the panel's y axis, e.g. `"V (mV)"`.
    pub y_label: &'a str,
    /// Series drawn in this panel (colours cycle through a 10-colour palette).
    pub series: Vec<Series<'a>>,
}

// ---------------------------------------------------------------------------
// Font and colours
// ---------------------------------------------------------------------------

/// Register the embedded font with plotters exactly once.
fn ensure_font() -> Result<(), MapError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "embedded font DejaVuSans.ttf could not be parsed".to_string())
        })
        .clone()
        .map_err(MapError::Draw)
}

/// The viridis colour map (perceptually uniform, luminance increasing
/// monotonically from dark purple at `t = 0` through blue/green to yellow at
/// `t = 1`; readable in grey-scale and by colour-blind readers).
///
/// Evaluated with a degree-6 polynomial fit of matplotlib's viridis (error
/// below about 0.01 per channel). `t` is clamped to `[0, 1]`; a NaN `t` gives
/// the grey used for missing data.
pub fn colormap(t: f64) -> (u8, u8, u8) {
    if t.is_nan() {
        return NAN_RGB;
    }
    let t = t.clamp(0.0, 1.0);
    const C: [[f64; 3]; 7] = [
        [
            0.277_727_327_223_417_7,
            0.005_407_344_544_966_578,
            0.334_099_805_335_306_1,
        ],
        [
            0.105_093_043_108_577_4,
            1.404_613_529_898_575,
            1.384_590_162_594_685,
        ],
        [
            -0.330_861_828_725_556_3,
            0.214_847_559_468_213,
            0.095_095_163_028_236_59,
        ],
        [
            -4.634_230_498_983_486,
            -5.799_100_973_351_585,
            -19.332_440_956_279_87,
        ],
        [
            6.228_269_936_347_081,
            14.179_933_366_805_09,
            56.690_552_600_681_05,
        ],
        [
            4.776_384_997_670_288,
            -13.745_145_377_746_01,
            -65.353_032_633_372_34,
        ],
        [
            -5.435_455_855_934_631,
            4.645_852_612_178_535,
            26.312_435_249_583_2,
        ],
    ];
    let ch = |c: usize| {
        let mut v = C[6][c];
        for p in (0..6).rev() {
            v = v * t + C[p][c];
        }
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    (ch(0), ch(1), ch(2))
}

/// Relative luminance (Rec. 709 weights on sRGB-decoded channels), in [0, 1].
fn luminance((r, g, b): (u8, u8, u8)) -> f64 {
    let lin = |c: u8| {
        let c = c as f64 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b)
}

fn blend(base: (u8, u8, u8), over: (u8, u8, u8), alpha: f64) -> (u8, u8, u8) {
    let m = |a: u8, b: u8| (a as f64 * (1.0 - alpha) + b as f64 * alpha).round() as u8;
    (m(base.0, over.0), m(base.1, over.1), m(base.2, over.2))
}

fn rgb(c: (u8, u8, u8)) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// Hatch colour contrasting with `base`.
fn hatch_colour(base: (u8, u8, u8)) -> (u8, u8, u8) {
    if luminance(base) > 0.3 {
        blend(base, (0, 0, 0), 0.75)
    } else {
        blend(base, (255, 255, 255), 0.75)
    }
}

/// Whether pixel (x, y) (absolute image coordinates) lies on a hatch line.
fn on_hatch(x: i32, y: i32) -> bool {
    (x + y).rem_euclid(7) == 0
}

// ---------------------------------------------------------------------------
// Ticks and number formatting
// ---------------------------------------------------------------------------

/// "Nice" tick positions covering `[lo, hi]` with about `target` intervals.
fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let span = hi - lo;
    if !span.is_finite() || span <= 0.0 {
        return (vec![lo], 1.0);
    }
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let mult = [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .find(|&m| m >= norm * (1.0 - 1e-9))
        .unwrap_or(10.0);
    let step = mult * mag;
    (ticks_with_step(lo, hi, step), step)
}

/// All multiples of `step` within `[lo, hi]` (with a small tolerance).
fn ticks_with_step(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let eps = 1e-9 * step;
    let k0 = ((lo - eps) / step).ceil() as i64;
    let k1 = ((hi + eps) / step).floor() as i64;
    if k1 < k0 || k1 - k0 > 1000 {
        return vec![lo, hi];
    }
    for k in k0..=k1 {
        let v = k as f64 * step;
        out.push(if v == 0.0 { 0.0 } else { v });
    }
    out
}

/// Formatting of tick labels for one axis.
#[derive(Debug, Clone, Copy)]
struct TickFmt {
    decimals: usize,
    sci: bool,
}

impl TickFmt {
    fn new(step: f64, max_abs: f64) -> Self {
        if !step.is_finite() || step <= 0.0 {
            return TickFmt {
                decimals: 3,
                sci: false,
            };
        }
        if step < 1e-4 || max_abs >= 1e6 {
            return TickFmt {
                decimals: 2,
                sci: true,
            };
        }
        let mut decimals = 0;
        while decimals < 8 {
            let s = step * 10f64.powi(decimals as i32);
            if (s - s.round()).abs() <= 1e-6 * s.abs().max(1.0) {
                break;
            }
            decimals += 1;
        }
        TickFmt {
            decimals,
            sci: false,
        }
    }

    fn fmt(&self, v: f64) -> String {
        if self.sci {
            if v == 0.0 {
                "0".to_string()
            } else {
                format!("{:.*e}", self.decimals, v)
            }
        } else {
            let s = format!("{:.*}", self.decimals, v);
            // avoid "-0" / "-0.00"
            if s.trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                s.trim_start_matches('-').to_string()
            } else {
                s
            }
        }
    }
}

/// Compact number with about 4 significant digits.
fn fmt_sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let d = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{:.*}", d, v);
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{:.3e}", v)
    }
}

// ---------------------------------------------------------------------------
// Text: metrics of the embedded font and glyph-by-glyph placement
// ---------------------------------------------------------------------------
//
// plotters 0.3's ab_glyph renderer drops each glyph's left side bearing and
// truncates pen positions, which makes words look unevenly spaced ("an gle").
// We therefore read the advance widths, side bearings and kerning pairs of
// the embedded font ourselves (plain TrueType tables, std only) and let
// plotters draw one glyph at a time at the correct position. If the tables
// cannot be read, whole strings are handed to plotters instead.

fn rd_u16(d: &[u8], o: usize) -> Option<u16> {
    d.get(o..o.checked_add(2)?)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
}

fn rd_i16(d: &[u8], o: usize) -> Option<i16> {
    rd_u16(d, o).map(|v| v as i16)
}

fn rd_u32(d: &[u8], o: usize) -> Option<u32> {
    d.get(o..o.checked_add(4)?)
        .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
}

/// Character → glyph lookup table of the font.
#[derive(Debug, Clone, Copy)]
enum Cmap {
    /// Offset of a format-4 subtable (BMP).
    Fmt4(usize),
    /// Offset of a format-12 subtable (full Unicode).
    Fmt12(usize),
}

/// Horizontal metrics of a TrueType font.
#[derive(Debug)]
struct FontMetrics {
    data: &'static [u8],
    /// ascender − descender in font units: plotters/ab_glyph scale a font so
    /// that this height equals the requested pixel size.
    height_units: f64,
    /// Cap height in font units.
    cap_units: f64,
    n_hmetrics: usize,
    hmtx: usize,
    hmtx_len: usize,
    cmap: Cmap,
    /// Offset and pair count of a format-0 horizontal kerning subtable.
    kern: Option<(usize, usize)>,
}

impl FontMetrics {
    fn parse(d: &'static [u8]) -> Option<FontMetrics> {
        let num_tables = rd_u16(d, 4)? as usize;
        let mut tables = std::collections::HashMap::new();
        for i in 0..num_tables {
            let r = 12 + 16 * i;
            let tag = d.get(r..r + 4)?;
            let off = rd_u32(d, r + 8)? as usize;
            let len = rd_u32(d, r + 12)? as usize;
            if off.checked_add(len)? > d.len() {
                return None;
            }
            tables.insert(tag.to_vec(), (off, len));
        }
        let &(head, _) = tables.get(&b"head"[..])?;
        let &(hhea, _) = tables.get(&b"hhea"[..])?;
        let &(hmtx, hmtx_len) = tables.get(&b"hmtx"[..])?;
        let &(cmap, _) = tables.get(&b"cmap"[..])?;
        let upem = rd_u16(d, head + 18)? as f64;
        let ascender = rd_i16(d, hhea + 4)? as f64;
        let descender = rd_i16(d, hhea + 6)? as f64;
        let n_hmetrics = rd_u16(d, hhea + 34)? as usize;
        let height_units = ascender - descender;
        if height_units <= 0.0 || upem <= 0.0 || n_hmetrics == 0 || 4 * n_hmetrics > hmtx_len {
            return None;
        }
        // cap height: OS/2 version >= 2, else the usual 0.73 em
        let cap_units = tables
            .get(&b"OS/2"[..])
            .and_then(|&(os2, len)| {
                (rd_u16(d, os2)? >= 2 && len >= 90).then_some(())?;
                let c = rd_i16(d, os2 + 88)? as f64;
                (c > 0.0).then_some(c)
            })
            .unwrap_or(0.73 * upem);
        // best Unicode cmap subtable: format 12 before format 4
        let n_sub = rd_u16(d, cmap + 2)? as usize;
        let mut best: Option<(u8, Cmap)> = None;
        for i in 0..n_sub {
            let r = cmap + 4 + 8 * i;
            let (platform, encoding) = (rd_u16(d, r)?, rd_u16(d, r + 2)?);
            let off = cmap + rd_u32(d, r + 4)? as usize;
            let unicode = platform == 0 || (platform == 3 && (encoding == 1 || encoding == 10));
            if !unicode {
                continue;
            }
            let cand = match rd_u16(d, off)? {
                12 => (2, Cmap::Fmt12(off)),
                4 => (1, Cmap::Fmt4(off)),
                _ => continue,
            };
            if best.map(|b| cand.0 > b.0).unwrap_or(true) {
                best = Some(cand);
            }
        }
        let (_, cmap) = best?;
        // legacy 'kern' table, first horizontal format-0 subtable
        let kern = tables.get(&b"kern"[..]).and_then(|&(k, _)| {
            if rd_u16(d, k)? != 0 {
                return None;
            }
            let n = rd_u16(d, k + 2)? as usize;
            let mut o = k + 4;
            for _ in 0..n {
                let len = rd_u16(d, o + 2)? as usize;
                let coverage = rd_u16(d, o + 4)?;
                // format 0 (high byte), horizontal (bit 0), not cross-stream
                if coverage >> 8 == 0 && coverage & 1 == 1 && coverage & 4 == 0 {
                    let pairs = rd_u16(d, o + 6)? as usize;
                    d.get(o + 14..o + 14 + 6 * pairs)?;
                    return Some((o + 14, pairs));
                }
                o += len.max(6);
            }
            None
        });
        Some(FontMetrics {
            data: d,
            height_units,
            cap_units,
            n_hmetrics,
            hmtx,
            hmtx_len,
            cmap,
            kern,
        })
    }

    fn glyph(&self, c: char) -> u16 {
        let d = self.data;
        let c = c as u32;
        let found = match self.cmap {
            Cmap::Fmt12(o) => (|| {
                let n = rd_u32(d, o + 12)? as usize;
                let (mut lo, mut hi) = (0usize, n);
                while lo < hi {
                    let mid = (lo + hi) / 2;
                    let g = o + 16 + 12 * mid;
                    let (start, end) = (rd_u32(d, g)?, rd_u32(d, g + 4)?);
                    if c < start {
                        hi = mid;
                    } else if c > end {
                        lo = mid + 1;
                    } else {
                        return u16::try_from(rd_u32(d, g + 8)? + (c - start)).ok();
                    }
                }
                None
            })(),
            Cmap::Fmt4(o) => (|| {
                if c > 0xFFFF {
                    return None;
                }
                let c = c as u16;
                let seg_x2 = rd_u16(d, o + 6)? as usize;
                let ends = o + 14;
                let starts = ends + seg_x2 + 2;
                let deltas = starts + seg_x2;
                let ranges = deltas + seg_x2;
                for s in 0..seg_x2 / 2 {
                    if rd_u16(d, ends + 2 * s)? < c {
                        continue;
                    }
                    let start = rd_u16(d, starts + 2 * s)?;
                    if start > c {
                        return None;
                    }
                    let delta = rd_u16(d, deltas + 2 * s)?;
                    let ro = rd_u16(d, ranges + 2 * s)? as usize;
                    if ro == 0 {
                        return Some(c.wrapping_add(delta));
                    }
                    let addr = ranges + 2 * s + ro + 2 * (c - start) as usize;
                    let g = rd_u16(d, addr)?;
                    return (g != 0).then(|| g.wrapping_add(delta));
                }
                None
            })(),
        };
        found.unwrap_or(0)
    }

    /// (advance width, left side bearing) in font units.
    fn h_metrics(&self, g: u16) -> (f64, f64) {
        let d = self.data;
        let g = g as usize;
        let last = self.hmtx + 4 * (self.n_hmetrics - 1);
        let adv = if g < self.n_hmetrics {
            rd_u16(d, self.hmtx + 4 * g)
        } else {
            rd_u16(d, last)
        };
        let lsb = if g < self.n_hmetrics {
            rd_i16(d, self.hmtx + 4 * g + 2)
        } else {
            let o = self.hmtx + 4 * self.n_hmetrics + 2 * (g - self.n_hmetrics);
            if o + 2 <= self.hmtx + self.hmtx_len {
                rd_i16(d, o)
            } else {
                Some(0)
            }
        };
        (adv.unwrap_or(0) as f64, lsb.unwrap_or(0) as f64)
    }

    /// Kerning adjustment between two glyphs, in font units.
    fn kern(&self, left: u16, right: u16) -> f64 {
        let Some((o, n)) = self.kern else { return 0.0 };
        let key = ((left as u32) << 16) | right as u32;
        let (mut lo, mut hi) = (0usize, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            let Some(k) = rd_u32(self.data, o + 6 * mid) else {
                return 0.0;
            };
            match k.cmp(&key) {
                std::cmp::Ordering::Less => lo = mid + 1,
                std::cmp::Ordering::Greater => hi = mid,
                std::cmp::Ordering::Equal => {
                    return rd_i16(self.data, o + 6 * mid + 4).unwrap_or(0) as f64
                }
            }
        }
        0.0
    }
}

/// Metrics of the embedded font (parsed once; `None` if unreadable).
fn metrics() -> Option<&'static FontMetrics> {
    static METRICS: OnceLock<Option<FontMetrics>> = OnceLock::new();
    METRICS.get_or_init(|| FontMetrics::parse(FONT)).as_ref()
}

/// One placed glyph: the character, its pen position (px from the string
/// start) and its left side bearing rounded down to whole pixels.
struct Placed {
    ch: char,
    pen: f64,
    lsb_px: i32,
}

/// Glyph positions and total advance width (px) of `text` at `size` px.
fn layout(m: &FontMetrics, text: &str, size: f64) -> (Vec<Placed>, f64) {
    let s = size / m.height_units;
    let mut pen = 0.0;
    let mut prev: Option<u16> = None;
    let mut out = Vec::with_capacity(text.len());
    for ch in text.chars() {
        let g = m.glyph(ch);
        if let Some(p) = prev {
            pen += m.kern(p, g) * s;
        }
        let (adv, lsb) = m.h_metrics(g);
        out.push(Placed {
            ch,
            pen,
            lsb_px: (lsb * s).floor() as i32,
        });
        pen += adv * s;
        prev = Some(g);
    }
    (out, pen)
}

/// Width of `text` in pixels at font size `size`.
fn text_width(text: &str, size: u32) -> f64 {
    match metrics() {
        Some(m) => layout(m, text, size as f64).1,
        None => 0.55 * size as f64 * text.chars().count() as f64,
    }
}

/// Horizontal alignment of a text relative to its anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Align {
    Left,
    Center,
    Right,
}

fn text_style(size: u32, colour: RGBColor) -> TextStyle<'static> {
    TextStyle {
        font: (FAMILY, size as f64).into_font(),
        color: colour.to_backend_color(),
        pos: Pos::new(HPos::Left, VPos::Top),
    }
}

/// Draw `text` at font size `size` (use even sizes: plotters truncates
/// `size/2` per glyph, which makes odd sizes jitter vertically).
///
/// Horizontal text: `at = (x, y)` with `x` aligned per `align` and `y` the
/// middle of the cap height. Vertical text (`vertical = true`, reading bottom
/// to top): `at.0` is the cap-middle line and `at.1` the along-text anchor
/// (`Left` = start at the bottom).
fn put_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    size: u32,
    colour: RGBColor,
    align: Align,
    vertical: bool,
) -> Result<(), MapError> {
    if text.is_empty() {
        return Ok(());
    }
    let sz = size as f64;
    let base = text_style(size, colour);
    let base = if vertical {
        base.transform(FontTransform::Rotate270)
    } else {
        base
    };
    let Some(m) = metrics() else {
        // fallback: let plotters lay out the whole string
        let w = text_width(text, size);
        let shift = match align {
            Align::Left => 0.0,
            Align::Center => -0.5 * w,
            Align::Right => -w,
        };
        let perp = (if vertical { at.0 } else { at.1 }) as f64 + 0.313 * sz - 0.5 * sz;
        let pos = if vertical {
            (perp.round() as i32, at.1 - shift.round() as i32)
        } else {
            (at.0 + shift.round() as i32, perp.round() as i32)
        };
        return area
            .draw(&Text::new(text.to_string(), pos, base))
            .map_err(de);
    };
    let (glyphs, width) = layout(m, text, sz);
    let cap = m.cap_units * sz / m.height_units;
    // plotters puts the baseline size/2 below (unrotated frame) the anchor
    let centre = if vertical { at.0 } else { at.1 } as f64;
    let perp = (centre + 0.5 * cap - 0.5 * sz).round() as i32;
    let start = match align {
        Align::Left => 0.0,
        Align::Center => -0.5 * width,
        Align::Right => -width,
    };
    let mut buf = [0u8; 4];
    for p in glyphs {
        if p.ch.is_whitespace() {
            continue;
        }
        let off = (start + p.pen).round() as i32 + p.lsb_px;
        let pos = if vertical {
            (perp, at.1 - off)
        } else {
            (at.0 + off, perp)
        };
        let s: &str = p.ch.encode_utf8(&mut buf);
        area.draw(&Text::new(s.to_string(), pos, base.clone()))
            .map_err(de)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Map: validation and sampling
// ---------------------------------------------------------------------------

/// Validated map geometry.
struct Grid<'a> {
    n1: usize,
    n2: usize,
    values: &'a [f64],
    /// `n1 + 1` around coordinates including the closing seam.
    xs: Vec<f64>,
    /// Along coordinates times `dir`, strictly increasing.
    t2: Vec<f64>,
    /// +1 if `s2` increases with `j`, -1 if it decreases.
    dir: f64,
}

impl Grid<'_> {
    fn period(&self) -> f64 {
        self.xs[self.n1] - self.xs[0]
    }
}

fn check_len(what: &str, got: usize, want: usize, why: &str) -> Result<(), MapError> {
    if got == want {
        Ok(())
    } else {
        Err(MapError::Input(format!(
            "{what} has length {got} but {want} ({why}) is required"
        )))
    }
}

fn check_png_path(path: &Path) -> Result<(), MapError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => {}
        _ => {
            return Err(MapError::Input(format!(
                "output path {} must end in .png",
                path.display()
            )))
        }
    }
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() && !parent.is_dir() {
            return Err(MapError::Input(format!(
                "output directory {} does not exist",
                parent.display()
            )));
        }
    }
    Ok(())
}

fn validate_map<'a>(spec: &MapSpec<'a>) -> Result<Grid<'a>, MapError> {
    let (n1, n2) = (spec.n1, spec.n2);
    if n1 < 3 {
        return Err(MapError::Input(format!(
            "n1 = {n1}: at least 3 nodes around the tube are required"
        )));
    }
    if n2 < 2 {
        return Err(MapError::Input(format!(
            "n2 = {n2}: at least 2 nodes along the tube are required"
        )));
    }
    let nn = n1
        .checked_mul(n2)
        .filter(|&nn| nn <= 100_000_000)
        .ok_or_else(|| MapError::Input(format!("grid {n1} x {n2} is too large")))?;
    check_len("values", spec.values.len(), nn, "n1*n2")?;
    check_len("s1", spec.s1.len(), n1, "n1")?;
    check_len("s2", spec.s2.len(), n2, "n2")?;
    if let Some((ids, _names)) = spec.regions {
        check_len("region ids", ids.len(), nn, "n1*n2")?;
    }
    if let Some(mask) = spec.mask {
        check_len("mask", mask.len(), nn, "n1*n2")?;
    }
    for (name, s) in [("s1", spec.s1), ("s2", spec.s2)] {
        if let Some(k) = s.iter().position(|v| !v.is_finite()) {
            return Err(MapError::Input(format!(
                "{name}[{k}] = {} is not finite",
                s[k]
            )));
        }
    }
    if let Some(k) = spec.s1.windows(2).position(|w| w[1] <= w[0]) {
        return Err(MapError::Input(format!(
            "s1 must be strictly increasing, but s1[{}] = {} and s1[{}] = {}",
            k,
            spec.s1[k],
            k + 1,
            spec.s1[k + 1]
        )));
    }
    let dir = if spec.s2[1] > spec.s2[0] { 1.0 } else { -1.0 };
    if let Some(k) = spec.s2.windows(2).position(|w| (w[1] - w[0]) * dir <= 0.0) {
        return Err(MapError::Input(format!(
            "s2 must be strictly monotone, but s2[{}] = {} and s2[{}] = {}",
            k,
            spec.s2[k],
            k + 1,
            spec.s2[k + 1]
        )));
    }
    if let Some((lo, hi)) = spec.range {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(MapError::Input(format!(
                "colour range ({lo}, {hi}) must be finite with lo <= hi"
            )));
        }
    }
    let first = spec.s1[0];
    let last = spec.s1[n1 - 1];
    let period = (last - first) * n1 as f64 / (n1 - 1) as f64;
    let mut xs = spec.s1.to_vec();
    xs.push(first + period);
    if !xs[n1].is_finite() || xs[n1] <= last {
        return Err(MapError::Input(
            "s1 spacing too small to close the seam".into(),
        ));
    }
    let t2 = spec.s2.iter().map(|v| v * dir).collect();
    Ok(Grid {
        n1,
        n2,
        values: spec.values,
        xs,
        t2,
        dir,
    })
}

/// Finite min/max of `values`, if any.
fn finite_min_max(values: &[f64]) -> Option<(f64, f64)> {
    values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

/// Widen a degenerate range so that it can carry ticks and a colour scale.
fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > 1e-12 * scale && hi > lo {
        (lo, hi)
    } else {
        let mid = 0.5 * (lo + hi);
        let d = if scale > 0.0 { 0.05 * scale } else { 1.0 };
        (mid - d, mid + d)
    }
}

/// Cell index `i` (into `xs`, `0 <= i < xs.len()-1`) and fraction in [0, 1].
fn locate(xs: &[f64], v: f64) -> (usize, f64) {
    let n = xs.len();
    let p = xs.partition_point(|&a| a <= v);
    let i = p.saturating_sub(1).min(n - 2);
    let a = ((v - xs[i]) / (xs[i + 1] - xs[i])).clamp(0.0, 1.0);
    (i, a)
}

/// Horizontal sampling position of one pixel column.
#[derive(Clone, Copy)]
struct ColPos {
    i0: usize,
    i1: usize,
    a: f64,
    near: usize,
}

/// Vertical sampling position of one pixel row.
#[derive(Clone, Copy)]
struct RowPos {
    j: usize,
    b: f64,
    near: usize,
}

fn column_positions(g: &Grid, w: usize) -> Vec<ColPos> {
    (0..w)
        .map(|px| {
            let x = g.xs[0] + (px as f64 + 0.5) / w as f64 * g.period();
            let (i, a) = locate(&g.xs, x);
            let i1 = (i + 1) % g.n1;
            ColPos {
                i0: i,
                i1,
                a,
                near: if a < 0.5 { i } else { i1 },
            }
        })
        .collect()
}

fn row_positions(g: &Grid, h: usize) -> Vec<RowPos> {
    let (t0, t1) = (g.t2[0], g.t2[g.n2 - 1]);
    (0..h)
        .map(|py| {
            let t = t0 + (py as f64 + 0.5) / h as f64 * (t1 - t0);
            let (j, b) = locate(&g.t2, t);
            RowPos {
                j,
                b,
                near: if b < 0.5 { j } else { j + 1 },
            }
        })
        .collect()
}

/// Bilinear value at a pixel; `None` when the nearest node is non-finite.
/// Non-finite corners are dropped and the remaining weights renormalised.
fn sample(g: &Grid, c: ColPos, r: RowPos) -> Option<f64> {
    let k = |i: usize, j: usize| i + g.n1 * j;
    let nearest = g.values[k(c.near, r.near)];
    if !nearest.is_finite() {
        return None;
    }
    let (a, b) = (c.a, r.b);
    let corners = [
        (k(c.i0, r.j), (1.0 - a) * (1.0 - b)),
        (k(c.i1, r.j), a * (1.0 - b)),
        (k(c.i0, r.j + 1), (1.0 - a) * b),
        (k(c.i1, r.j + 1), a * b),
    ];
    let (mut sum, mut wsum) = (0.0, 0.0);
    for (kk, w) in corners {
        let v = g.values[kk];
        if v.is_finite() && w > 0.0 {
            sum += w * v;
            wsum += w;
        }
    }
    Some(if wsum > 0.0 { sum / wsum } else { nearest })
}

/// RGB raster of the map area (`w*h*3` bytes), including region boundaries
/// and mask hatching. `(ox, oy)` is the absolute pixel of the raster origin
/// (used to align the hatch pattern).
fn render_raster(
    g: &Grid,
    spec: &MapSpec,
    (lo, hi): (f64, f64),
    (w, h): (usize, usize),
    (ox, oy): (i32, i32),
) -> Vec<u8> {
    let cols = column_positions(g, w);
    let rows = row_positions(g, h);
    let k = |c: &ColPos, r: &RowPos| c.near + g.n1 * r.near;
    let ids = spec.regions.map(|(ids, _)| ids);
    let mut buf = vec![0u8; w * h * 3];
    for (py, r) in rows.iter().enumerate() {
        for (px, c) in cols.iter().enumerate() {
            let mut col = match sample(g, *c, *r) {
                None => NAN_RGB,
                Some(v) => colormap((v - lo) / (hi - lo)),
            };
            let kn = k(c, r);
            if let Some(mask) = spec.mask {
                if mask[kn] && on_hatch(ox + px as i32, oy + py as i32) {
                    col = hatch_colour(col);
                }
            }
            let o = (py * w + px) * 3;
            buf[o] = col.0;
            buf[o + 1] = col.1;
            buf[o + 2] = col.2;
        }
    }
    // region boundaries: 1-px black lines with a light 1-px halo on both
    // sides, so they stay visible on dark and light colours alike
    if let Some(ids) = ids {
        let mut edge = vec![false; w * h];
        for (py, r) in rows.iter().enumerate() {
            for (px, c) in cols.iter().enumerate() {
                let me = ids[k(c, r)];
                let right = px + 1 < w && ids[k(&cols[px + 1], r)] != me;
                let below = py + 1 < h && ids[k(c, &rows[py + 1])] != me;
                edge[py * w + px] = right || below;
            }
        }
        for py in 0..h {
            for px in 0..w {
                let o = (py * w + px) * 3;
                let col = (buf[o], buf[o + 1], buf[o + 2]);
                let col = if edge[py * w + px] {
                    BOUNDARY_RGB
                } else {
                    let near = (px > 0 && edge[py * w + px - 1])
                        || (px + 1 < w && edge[py * w + px + 1])
                        || (py > 0 && edge[(py - 1) * w + px])
                        || (py + 1 < h && edge[(py + 1) * w + px]);
                    if near {
                        blend(col, (255, 255, 255), 0.45)
                    } else {
                        continue;
                    }
                };
                buf[o] = col.0;
                buf[o + 1] = col.1;
                buf[o + 2] = col.2;
            }
        }
    }
    buf
}

/// Label position of every region: `(name, s1, s2)` with the around
/// coordinate as a circular mean (regions wrapping the whole circumference
/// are labelled mid-map).
fn region_labels(g: &Grid, spec: &MapSpec) -> Vec<(String, f64, f64)> {
    let Some((ids, names)) = spec.regions else {
        return Vec::new();
    };
    use std::collections::BTreeMap;
    // id -> (count, sum cos, sum sin, sum s2)
    let mut acc: BTreeMap<u16, (usize, f64, f64, f64)> = BTreeMap::new();
    let period = g.period();
    for j in 0..g.n2 {
        for i in 0..g.n1 {
            let th = std::f64::consts::TAU * (g.xs[i] - g.xs[0]) / period;
            let e = acc.entry(ids[i + g.n1 * j]).or_insert((0, 0.0, 0.0, 0.0));
            e.0 += 1;
            e.1 += th.cos();
            e.2 += th.sin();
            e.3 += spec.s2[j];
        }
    }
    acc.into_iter()
        .filter_map(|(id, (n, c, s, s2))| {
            let name = match names.get(id as usize) {
                Some(n) if n.trim().is_empty() => return None,
                Some(n) => n.clone(),
                None => format!("region {id}"),
            };
            let nf = n as f64;
            let resultant = (c * c + s * s).sqrt() / nf;
            let x = if resultant < 0.15 {
                g.xs[0] + 0.5 * period
            } else {
                let th = s.atan2(c).rem_euclid(std::f64::consts::TAU);
                g.xs[0] + th / std::f64::consts::TAU * period
            };
            Some((name, x, s2 / nf))
        })
        .collect()
}

/// Colour-bar label composed from title and unit.
fn colourbar_label(title: &str, unit: &str) -> (String, String) {
    let unit_txt = match unit.trim() {
        "" => String::new(),
        "1" | "-" => "(dimensionless)".to_string(),
        u => format!("({u})"),
    };
    let full = match (title.trim().is_empty(), unit_txt.is_empty()) {
        (true, _) => unit_txt.clone(),
        (false, true) => title.trim().to_string(),
        (false, false) => format!("{} {}", title.trim(), unit_txt),
    };
    (full, unit_txt)
}

// ---------------------------------------------------------------------------
// Map: drawing
// ---------------------------------------------------------------------------

/// Pixel layout of a map image.
const MAP_LEFT: i32 = 96;
const MAP_TOP: i32 = 84;
const MAP_W: usize = 712;
const MAP_H: usize = 640;
const BAR_LEFT: i32 = 842;
const BAR_W: usize = 26;

/// Draw a 1-px line between two pixels.
fn line<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    a: (i32, i32),
    b: (i32, i32),
    colour: RGBColor,
) -> Result<(), MapError> {
    area.draw(&PathElement::new(vec![a, b], colour.stroke_width(1)))
        .map_err(de)
}

/// Draw the outline of the pixel rectangle `[x0, x1] × [y0, y1]`.
fn frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x0, y0): (i32, i32),
    (x1, y1): (i32, i32),
    colour: RGBColor,
) -> Result<(), MapError> {
    area.draw(&Rectangle::new(
        [(x0, y0), (x1, y1)],
        colour.stroke_width(1),
    ))
    .map_err(de)
}

/// Blit an RGB buffer of `w*h` pixels with its top-left corner at `at`.
fn blit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    (w, h): (usize, usize),
    buf: Vec<u8>,
) -> Result<(), MapError> {
    let img = BitMapElement::with_owned_buffer(at, (w as u32, h as u32), buf)
        .ok_or_else(|| MapError::Draw("raster buffer size mismatch".into()))?;
    area.draw(&img).map_err(de)
}

/// Pixel position of fraction `f` of an axis of `n` pixels starting at `p0`.
fn axis_px(p0: i32, n: usize, f: f64) -> i32 {
    p0 + (f.clamp(0.0, 1.0) * (n as f64 - 1.0)).round() as i32
}

/// Write a surface map of `spec` as a 1000×800 PNG to `path` (which must end
/// in `.png` and whose directory must exist).
///
/// Layout: title and a one-line summary (grid size, data range, count of
/// non-finite nodes, clipping note) at the top; the unrolled surface with
/// `s1` horizontally (seam closed, see the module docs; a full circle of
/// 360 gets ticks every 45, of 2π ticks at multiples of π/4) and `s2`
/// vertically (`j = 0` at the top); a colour bar with ticks and the
/// `title (unit)` label on the right (only `(unit)` if the full label does
/// not fit), with legend swatches for NaN and mask when present.
///
/// Errors: [`MapError::Input`] for inconsistent input (checked before any
/// file is created), [`MapError::Draw`] for rendering or I/O failures.
pub fn write_map_png(path: &Path, spec: &MapSpec) -> Result<(), MapError> {
    let g = validate_map(spec)?;
    check_png_path(path)?;
    ensure_font()?;

    let data_mm = finite_min_max(spec.values);
    let n_bad = spec.values.iter().filter(|v| !v.is_finite()).count();
    let (lo, hi) = widen_range(spec.range, data_mm);
    let clipped = match (spec.range, data_mm) {
        (Some(_), Some((a, b))) => a < lo || b > hi,
        _ => false,
    };

    let root = BitMapBackend::new(path, MAP_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let grey = RGBColor(90, 90, 90);

    // ---- title and summary line
    let cx = MAP_SIZE.0 as i32 / 2;
    title_line(&root, spec.title)?;
    let mut summary = format!("{} × {} nodes", spec.n1, spec.n2);
    match data_mm {
        Some((a, b)) => summary += &format!("   ·   data min {}, max {}", fmt_sig(a), fmt_sig(b)),
        None => summary += "   ·   no finite values",
    }
    if n_bad > 0 {
        summary += &format!("   ·   {n_bad} non-finite (grey)");
    }
    if clipped {
        summary += &format!(
            "   ·   colours clipped to [{}, {}]",
            fmt_sig(lo),
            fmt_sig(hi)
        );
    }
    put_text(&root, &summary, (cx, 58), 14, grey, Align::Center, false)?;

    // ---- raster (colours, region boundaries, hatching)
    let (l, t, w, h) = (MAP_LEFT, MAP_TOP, MAP_W, MAP_H);
    let raster = render_raster(&g, spec, (lo, hi), (w, h), (l, t));
    blit(&root, (l, t), (w, h), raster)?;
    let (r, b) = (l + w as i32, t + h as i32); // one past the raster
    frame(&root, (l - 1, t - 1), (r, b), BLACK)?;

    // ---- horizontal axis
    let (x0, x1) = (g.xs[0], g.xs[g.n1]);
    let span = x1 - x0;
    let radians = (span - std::f64::consts::TAU).abs() < 1e-9;
    let (xticks, xstep) = if (span - 360.0).abs() < 1e-6 {
        (ticks_with_step(x0, x1, 45.0), 45.0)
    } else if radians {
        (ticks_with_step(x0, x1, std::f64::consts::FRAC_PI_4), 1.0)
    } else {
        nice_ticks(x0, x1, 8)
    };
    let xfmt = TickFmt::new(xstep, x0.abs().max(x1.abs()));
    for v in xticks {
        let px = axis_px(l, w, (v - x0) / span);
        line(&root, (px, b), (px, b + 5), BLACK)?;
        let label = if radians { angle_label(v) } else { xfmt.fmt(v) };
        put_text(&root, &label, (px, b + 18), 14, BLACK, Align::Center, false)?;
    }
    put_text(
        &root,
        spec.s1_label,
        (l + w as i32 / 2, b + 48),
        16,
        BLACK,
        Align::Center,
        false,
    )?;

    // ---- vertical axis (j = 0 at the top)
    let (t0, t1) = (g.t2[0], g.t2[g.n2 - 1]);
    let (s2a, s2b) = (spec.s2[0], spec.s2[g.n2 - 1]);
    let (smin, smax) = (s2a.min(s2b), s2a.max(s2b));
    let (yticks, ystep) = nice_ticks(smin, smax, 8);
    let yfmt = TickFmt::new(ystep, smin.abs().max(smax.abs()));
    let ypx = |s: f64| axis_px(t, h, (g.dir * s - t0) / (t1 - t0));
    let mut ylab_w = 0.0f64;
    for v in yticks {
        let py = ypx(v);
        line(&root, (l - 6, py), (l - 1, py), BLACK)?;
        let label = yfmt.fmt(v);
        ylab_w = ylab_w.max(text_width(&label, 14));
        put_text(&root, &label, (l - 9, py), 14, BLACK, Align::Right, false)?;
    }
    let ydesc_x = ((l - 9) as f64 - ylab_w - 14.0).max(12.0).round() as i32;
    put_text(
        &root,
        spec.s2_label,
        (ydesc_x, t + h as i32 / 2),
        16,
        BLACK,
        Align::Center,
        true,
    )?;

    // ---- region labels (duplicated at both edges when on the seam)
    for (name, xs1, ys2) in region_labels(&g, spec) {
        let half_w = (text_width(&name, 12) / 2.0).ceil() as i32 + 4;
        let half_h = 9;
        let px = axis_px(l, w, (xs1 - x0) / span);
        let py = ypx(ys2).clamp(t + half_h + 1, b - half_h - 2);
        let (xmin, xmax) = (l + half_w + 1, r - half_w - 2);
        let mut spots = vec![px.clamp(xmin, xmax)];
        if px - half_w < l || px + half_w >= r {
            spots = vec![xmin, xmax];
        }
        for sx in spots {
            root.draw(&Rectangle::new(
                [(sx - half_w, py - half_h), (sx + half_w, py + half_h)],
                WHITE.mix(0.78).filled(),
            ))
            .map_err(de)?;
            put_text(&root, &name, (sx, py), 12, BLACK, Align::Center, false)?;
        }
    }

    // ---- colour bar
    colour_bar(&root, (lo, hi), spec.title, spec.unit, (t, b, h))?;
    let bx0 = BAR_LEFT;

    // ---- legend swatches below the colour bar
    let mut ly = b + 14;
    if n_bad > 0 {
        root.draw(&Rectangle::new(
            [(bx0, ly), (bx0 + 16, ly + 16)],
            rgb(NAN_RGB).filled(),
        ))
        .map_err(de)?;
        frame(&root, (bx0, ly), (bx0 + 16, ly + 16), BLACK)?;
        put_text(
            &root,
            "NaN / inf",
            (bx0 + 22, ly + 8),
            12,
            BLACK,
            Align::Left,
            false,
        )?;
        ly += 24;
    }
    if spec.mask.is_some_and(|m| m.iter().any(|&f| f)) {
        let base = colormap(0.7);
        let mut sw = vec![0u8; 16 * 16 * 3];
        for y in 0..16 {
            for x in 0..16 {
                let c = if on_hatch(bx0 + x, ly + y) {
                    hatch_colour(base)
                } else {
                    base
                };
                let o = ((y * 16 + x) * 3) as usize;
                sw[o..o + 3].copy_from_slice(&[c.0, c.1, c.2]);
            }
        }
        blit(&root, (bx0, ly), (16, 16), sw)?;
        frame(&root, (bx0, ly), (bx0 + 16, ly + 16), BLACK)?;
        put_text(
            &root,
            "flagged (mask)",
            (bx0 + 22, ly + 8),
            12,
            BLACK,
            Align::Left,
            false,
        )?;
    }

    root.present().map_err(de)?;
    Ok(())
}

/// Colour range from the user range or the finite data, widened if degenerate.
/// The figure title, centred at the top in the largest size that fits.
fn title_line<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<(), MapError> {
    let size = [24u32, 20, 16, 12]
        .into_iter()
        .find(|&sz| text_width(title, sz) <= MAP_SIZE.0 as f64 - 30.0)
        .unwrap_or(12);
    put_text(
        root,
        title,
        (MAP_SIZE.0 as i32 / 2, 26),
        size,
        BLACK,
        Align::Center,
        false,
    )
}

/// The vertical colour bar at `BAR_LEFT`, from pixel row `t` to `b` (`h` rows), with ticks
/// and the label composed of `title` and `unit`.
fn colour_bar<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    title: &str,
    unit: &str,
    (t, b, h): (i32, i32, usize),
) -> Result<(), MapError> {
    let (bx0, bw, bh) = (BAR_LEFT, BAR_W, h);
    let mut bar = vec![0u8; bw * bh * 3];
    for py in 0..bh {
        let c = colormap(1.0 - py as f64 / (bh as f64 - 1.0));
        for px in 0..bw {
            let o = (py * bw + px) * 3;
            bar[o..o + 3].copy_from_slice(&[c.0, c.1, c.2]);
        }
    }
    blit(root, (bx0, t), (bw, bh), bar)?;
    let bx1 = bx0 + bw as i32;
    frame(root, (bx0 - 1, t - 1), (bx1, b), BLACK)?;
    let (cticks, cstep) = nice_ticks(lo, hi, 6);
    let cfmt = TickFmt::new(cstep, lo.abs().max(hi.abs()));
    let mut max_w = 0.0f64;
    for v in cticks {
        let py = axis_px(t, bh, (hi - v) / (hi - lo));
        line(root, (bx1, py), (bx1 + 5, py), BLACK)?;
        line(root, (bx0, py), (bx0 + 3, py), BLACK)?;
        let label = cfmt.fmt(v);
        max_w = max_w.max(text_width(&label, 14));
        put_text(root, &label, (bx1 + 9, py), 14, BLACK, Align::Left, false)?;
    }
    let (full, unit_only) = colourbar_label(title, unit);
    let label = if text_width(&full, 16) <= bh as f64 {
        full
    } else {
        unit_only
    };
    let lx = ((bx1 + 9) as f64 + max_w + 16.0)
        .min(MAP_SIZE.0 as f64 - 12.0)
        .round() as i32;
    put_text(
        root,
        &label,
        (lx, t + bh as i32 / 2),
        16,
        BLACK,
        Align::Center,
        true,
    )
}

/// A 3D view of a nodal field on the deformed surface ([`write_view3d_png`]).
#[derive(Debug, Clone, Copy)]
pub struct View3dSpec<'a> {
    /// Title.
    pub title: &'a str,
    /// Unit of the field.
    pub unit: &'a str,
    /// Nodes around (periodic) and along.
    pub n1: usize,
    /// Nodes along.
    pub n2: usize,
    /// Node positions (cm), node `k = i + n1 j`.
    pub x: &'a [[f64; 3]],
    /// Nodal values.
    pub values: &'a [f64],
    /// Colour range (default: min..max of the finite data).
    pub range: Option<(f64, f64)>,
    /// Unit view directions (from the eye towards the object) of the panels, side by side,
    /// each with a caption.
    pub views: &'a [([f64; 3], &'a str)],
}

/// Software rasteriser: the surface's quads as two triangles each, orthographic projection
/// along `dir` (with `up` ≈ +y), a z-buffer, the colour interpolated linearly within each
/// triangle and Lambert shading. Returns an RGB buffer `w × h` (white background).
fn rasterise(
    spec: &View3dSpec,
    dir: [f64; 3],
    (lo, hi): (f64, f64),
    (w, h): (usize, usize),
) -> Vec<u8> {
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let d = {
        let n = norm(dir).max(1e-300);
        [dir[0] / n, dir[1] / n, dir[2] / n]
    };
    // Screen axes: right = up0 × (−d), up = (−d) × right.
    let up0 = if d[1].abs() > 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let back = [-d[0], -d[1], -d[2]];
    let mut right = cross(up0, back);
    let rn = norm(right).max(1e-300);
    right = [right[0] / rn, right[1] / rn, right[2] / rn];
    let up = cross(back, right);
    let proj: Vec<[f64; 3]> = spec
        .x
        .iter()
        .map(|p| [dot(*p, right), dot(*p, up), dot(*p, back)])
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &proj {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let scale = 0.94 * (w as f64 / (x1 - x0).max(1e-12)).min(h as f64 / (y1 - y0).max(1e-12));
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let sx = |p: &[f64; 3]| {
        [
            w as f64 / 2.0 + (p[0] - cx) * scale,
            h as f64 / 2.0 - (p[1] - cy) * scale,
            p[2],
        ]
    };
    let mut buf = vec![255u8; w * h * 3];
    let mut zb = vec![f64::NEG_INFINITY; w * h];
    let light = {
        let l = [
            0.3 * right[0] + 0.5 * up[0] + back[0],
            0.3 * right[1] + 0.5 * up[1] + back[1],
            0.3 * right[2] + 0.5 * up[2] + back[2],
        ];
        let n = norm(l);
        [l[0] / n, l[1] / n, l[2] / n]
    };
    let (n1, n2) = (spec.n1, spec.n2);
    for j in 0..n2.saturating_sub(1) {
        for i in 0..n1 {
            let i1 = (i + 1) % n1;
            let q = [i + n1 * j, i1 + n1 * j, i1 + n1 * (j + 1), i + n1 * (j + 1)];
            for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                let p = tri.map(|k| sx(&proj[k]));
                let v = tri.map(|k| spec.values[k]);
                let nrm = cross(
                    [
                        spec.x[tri[1]][0] - spec.x[tri[0]][0],
                        spec.x[tri[1]][1] - spec.x[tri[0]][1],
                        spec.x[tri[1]][2] - spec.x[tri[0]][2],
                    ],
                    [
                        spec.x[tri[2]][0] - spec.x[tri[0]][0],
                        spec.x[tri[2]][1] - spec.x[tri[0]][1],
                        spec.x[tri[2]][2] - spec.x[tri[0]][2],
                    ],
                );
                let nn = norm(nrm);
                let shade = if nn > 0.0 {
                    0.35 + 0.65 * (dot(nrm, light) / nn).abs()
                } else {
                    1.0
                };
                let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                    - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
                if area.abs() < 1e-12 {
                    continue;
                }
                let bx0 = p
                    .iter()
                    .map(|a| a[0])
                    .fold(f64::INFINITY, f64::min)
                    .floor()
                    .max(0.0) as usize;
                let bx1 = (p
                    .iter()
                    .map(|a| a[0])
                    .fold(f64::NEG_INFINITY, f64::max)
                    .ceil() as usize)
                    .min(w - 1);
                let by0 = p
                    .iter()
                    .map(|a| a[1])
                    .fold(f64::INFINITY, f64::min)
                    .floor()
                    .max(0.0) as usize;
                let by1 = (p
                    .iter()
                    .map(|a| a[1])
                    .fold(f64::NEG_INFINITY, f64::max)
                    .ceil() as usize)
                    .min(h - 1);
                for py in by0..=by1 {
                    for px in bx0..=bx1 {
                        let (fx, fy) = (px as f64 + 0.5, py as f64 + 0.5);
                        let w0 = ((p[1][0] - fx) * (p[2][1] - fy)
                            - (p[2][0] - fx) * (p[1][1] - fy))
                            / area;
                        let w1 = ((p[2][0] - fx) * (p[0][1] - fy)
                            - (p[0][0] - fx) * (p[2][1] - fy))
                            / area;
                        let w2 = 1.0 - w0 - w1;
                        if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                            continue;
                        }
                        let z = w0 * p[0][2] + w1 * p[1][2] + w2 * p[2][2];
                        let o = py * w + px;
                        if z <= zb[o] {
                            continue;
                        }
                        zb[o] = z;
                        let val = w0 * v[0] + w1 * v[1] + w2 * v[2];
                        let c = if val.is_finite() {
                            colormap(((val - lo) / (hi - lo)).clamp(0.0, 1.0))
                        } else {
                            NAN_RGB
                        };
                        let sh = |u: u8| (u as f64 * shade).round().clamp(0.0, 255.0) as u8;
                        buf[o * 3..o * 3 + 3].copy_from_slice(&[sh(c.0), sh(c.1), sh(c.2)]);
                    }
                }
            }
        }
    }
    buf
}

/// Write a PNG with one 3D view per entry of `spec.views`, side by side, coloured by the
/// field, with the colour bar, title and units.
pub fn write_view3d_png(path: &Path, spec: &View3dSpec) -> Result<(), MapError> {
    let n = spec.n1 * spec.n2;
    check_len("x", spec.x.len(), n, "n1 × n2 positions")?;
    check_len("values", spec.values.len(), n, "n1 × n2 values")?;
    if spec.views.is_empty() || spec.n1 < 3 || spec.n2 < 2 {
        return Err(MapError::Draw(
            "a 3D view needs at least one view, n1 ≥ 3 and n2 ≥ 2".into(),
        ));
    }
    check_png_path(path)?;
    ensure_font()?;
    let data_mm = finite_min_max(spec.values);
    let (lo, hi) = widen_range(spec.range, data_mm);
    let root = BitMapBackend::new(path, MAP_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let cx = MAP_SIZE.0 as i32 / 2;
    title_line(&root, spec.title)?;
    let summary = match data_mm {
        Some((a, b)) => format!("data min {}, max {}", fmt_sig(a), fmt_sig(b)),
        None => "no finite values".into(),
    };
    put_text(
        &root,
        &summary,
        (cx, 58),
        14,
        RGBColor(90, 90, 90),
        Align::Center,
        false,
    )?;
    let (l, t, w, h) = (MAP_LEFT - 70, MAP_TOP, MAP_W + 70, MAP_H);
    let nv = spec.views.len();
    let pw = w / nv;
    for (v, (dir, caption)) in spec.views.iter().enumerate() {
        let img = rasterise(spec, *dir, (lo, hi), (pw, h - 30));
        let x0 = l + (v * pw) as i32;
        blit(&root, (x0, t), (pw, h - 30), img)?;
        put_text(
            &root,
            caption,
            (x0 + pw as i32 / 2, t + h as i32 - 12),
            14,
            BLACK,
            Align::Center,
            false,
        )?;
    }
    colour_bar(&root, (lo, hi), spec.title, spec.unit, (t, t + h as i32, h))?;
    root.present().map_err(de)
}

/// One panel of an animation: an envelope map of a field over time.
#[derive(Debug, Clone)]
pub struct AnimPanel<'a> {
    /// Field name and unit for the caption.
    pub caption: String,
    /// Colour range (fixed over the animation).
    pub range: (f64, f64),
    /// One `n1 × n2` field per frame.
    pub frames: &'a [Vec<f64>],
}

/// Write an animated GIF: per frame, the envelope maps of the panels side by side (each
/// with its fixed colour range), a time caption, `delay_ms` per frame.
#[allow(clippy::too_many_arguments)]
pub fn write_animation_gif(
    path: &Path,
    title: &str,
    n1: usize,
    n2: usize,
    s1: &[f64],
    s2: &[f64],
    times_s: &[f64],
    panels: &[AnimPanel],
    delay_ms: u32,
) -> Result<(), MapError> {
    ensure_font()?;
    let (pw, ph) = (240usize, 280usize);
    let size = (
        (pw * panels.len()) as u32 + 20 * panels.len() as u32 + 20,
        ph as u32 + 130,
    );
    let root = BitMapBackend::gif(path, size, delay_ms)
        .map_err(de)?
        .into_drawing_area();
    for (f, t) in times_s.iter().enumerate() {
        root.fill(&WHITE).map_err(de)?;
        put_text(
            &root,
            &format!("{title}   t = {t:.2} s"),
            (size.0 as i32 / 2, 20),
            16,
            BLACK,
            Align::Center,
            false,
        )?;
        for (p, panel) in panels.iter().enumerate() {
            let values = panel
                .frames
                .get(f)
                .ok_or_else(|| MapError::Draw("missing frame".into()))?;
            let spec = MapSpec {
                title: &panel.caption,
                unit: "",
                n1,
                n2,
                values,
                s1,
                s1_label: "",
                s2,
                s2_label: "",
                regions: None,
                range: Some(panel.range),
                mask: None,
            };
            let g = validate_map(&spec)?;
            let x0 = 20 + (p * (pw + 20)) as i32;
            let raster = render_raster(&g, &spec, panel.range, (pw, ph), (x0, 60));
            blit(&root, (x0, 60), (pw, ph), raster)?;
            frame(&root, (x0 - 1, 59), (x0 + pw as i32, 60 + ph as i32), BLACK)?;
            put_text(
                &root,
                &panel.caption,
                (x0 + pw as i32 / 2, 46),
                14,
                BLACK,
                Align::Center,
                false,
            )?;
            let rl = format!("{} … {}", fmt_sig(panel.range.0), fmt_sig(panel.range.1));
            put_text(
                &root,
                &rl,
                (x0 + pw as i32 / 2, 60 + ph as i32 + 16),
                12,
                BLACK,
                Align::Center,
                false,
            )?;
            // A horizontal colour strip under each panel.
            let (sw, sh) = (pw, 10usize);
            let mut strip = vec![0u8; sw * sh * 3];
            for px in 0..sw {
                let c = colormap(px as f64 / (sw as f64 - 1.0));
                for py in 0..sh {
                    let o = (py * sw + px) * 3;
                    strip[o..o + 3].copy_from_slice(&[c.0, c.1, c.2]);
                }
            }
            blit(&root, (x0, 60 + ph as i32 + 28), (sw, sh), strip)?;
        }
        put_text(
            &root,
            "around: 0° (greater curvature) → 360°; along: cardia (top) → pylorus",
            (size.0 as i32 / 2, size.1 as i32 - 12),
            12,
            RGBColor(90, 90, 90),
            Align::Center,
            false,
        )?;
        root.present().map_err(de)?;
    }
    Ok(())
}

fn widen_range(user: Option<(f64, f64)>, data: Option<(f64, f64)>) -> (f64, f64) {
    let (lo, hi) = user.or(data).unwrap_or((0.0, 1.0));
    widen(lo, hi)
}

/// Tick label for an angle in radians at multiples of π/4.
fn angle_label(v: f64) -> String {
    let q = (v / std::f64::consts::FRAC_PI_4).round() as i64;
    let (num, den) = match q {
        q if q % 4 == 0 => (q / 4, 1),
        q if q % 2 == 0 => (q / 2, 2),
        q => (q, 4),
    };
    let n = match num {
        0 => return "0".into(),
        1 => "π".to_string(),
        -1 => "-π".to_string(),
        n => format!("{n}π"),
    };
    if den == 1 {
        n
    } else {
        format!("{n}/{den}")
    }
}

// ---------------------------------------------------------------------------
// Traces
// ---------------------------------------------------------------------------

/// Pixel layout of a trace figure: title band, height per panel, room for the
/// x axis labels below the last panel, and left edge of the plot boxes.
const TRACE_HEAD: i32 = 50;
const TRACE_PANEL: i32 = 240;
const TRACE_FOOT: i32 = 60;
const TRACE_LEFT: i32 = 104;

/// Write stacked time-trace panels sharing the x axis to a PNG at `path`
/// (must end in `.png`; 1000 px wide, 110 px + 240 px per panel high).
///
/// Every panel gets its own y range (finite data, padded by 5 %), a light
/// grid, its `y_label` and a legend of its labelled series (in the corner
/// of the panel that hides the fewest data points, upper right first);
/// only the bottom panel carries the x tick labels and `x_label`.
/// Series colours cycle through the 10-colour "tab10" palette. Non-finite
/// samples break a line; a panel without finite data is drawn empty with
/// "no data".
///
/// Errors: [`MapError::Input`] when there are no panels (or more than 16), or
/// a series has `t.len() != y.len()` (the message names panel and series);
/// [`MapError::Draw`] for rendering or I/O failures.
pub fn write_traces_png(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[PanelSpec],
) -> Result<(), MapError> {
    if panels.is_empty() {
        return Err(MapError::Input("at least one panel is required".into()));
    }
    if panels.len() > 16 {
        return Err(MapError::Input(format!(
            "{} panels requested; at most 16 fit in one figure",
            panels.len()
        )));
    }
    for (p, panel) in panels.iter().enumerate() {
        for (s, ser) in panel.series.iter().enumerate() {
            if ser.t.len() != ser.y.len() {
                return Err(MapError::Input(format!(
                    "panel {p} series {s} ({:?}): t has length {} but y has length {}",
                    ser.label,
                    ser.t.len(),
                    ser.y.len()
                )));
            }
        }
    }
    check_png_path(path)?;
    ensure_font()?;

    let finite_pairs = |s: &Series| {
        s.t.iter()
            .zip(s.y)
            .filter(|(t, y)| t.is_finite() && y.is_finite())
            .map(|(t, y)| (*t, *y))
            .collect::<Vec<_>>()
    };
    // shared x range over all finite points
    let all_t: Vec<f64> = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .flat_map(|s| finite_pairs(s).into_iter().map(|(t, _)| t))
        .collect();
    let (xlo, xhi) = match finite_min_max(&all_t) {
        Some((a, b)) => widen(a, b),
        None => (0.0, 1.0),
    };
    let (xticks, xstep) = nice_ticks(xlo, xhi, 10);
    let xfmt = TickFmt::new(xstep, xlo.abs().max(xhi.abs()));

    let n = panels.len();
    let width = 1000u32;
    let height = (TRACE_HEAD + TRACE_PANEL * n as i32 + TRACE_FOOT) as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(de)?;
    let title_size = [22u32, 18, 14, 12]
        .into_iter()
        .find(|&sz| text_width(title, sz) <= width as f64 - 30.0)
        .unwrap_or(12);
    put_text(
        &root,
        title,
        (width as i32 / 2, 26),
        title_size,
        BLACK,
        Align::Center,
        false,
    )?;

    let grid_colour = RGBColor(228, 228, 228);
    let (left, right) = (TRACE_LEFT, width as i32 - 36);
    for (p, panel) in panels.iter().enumerate() {
        let last = p + 1 == n;
        let ptop = TRACE_HEAD + p as i32 * TRACE_PANEL + 8;
        let pbot = TRACE_HEAD + (p as i32 + 1) * TRACE_PANEL - 12;
        let area = root
            .clone()
            .shrink((left, ptop), ((right - left) as u32, (pbot - ptop) as u32));
        let pts: Vec<Vec<(f64, f64)>> = panel.series.iter().map(&finite_pairs).collect();
        let all_y: Vec<f64> = pts.iter().flatten().map(|&(_, y)| y).collect();
        let ymm = finite_min_max(&all_y);
        let (ylo, yhi) = match ymm {
            Some((a, b)) => {
                let (a, b) = widen(a, b);
                let pad = 0.05 * (b - a);
                (a - pad, b + pad)
            }
            None => (0.0, 1.0),
        };
        let (yticks, ystep) = nice_ticks(ylo, yhi, 5);
        let yfmt = TickFmt::new(ystep, ylo.abs().max(yhi.abs()));
        let mut chart = ChartBuilder::on(&area)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)
            .map_err(de)?;
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let (pl, pr, pt, pb) = (xr.start, xr.end - 1, yr.start, yr.end - 1);
        let to_px = |x: f64, y: f64| chart.backend_coord(&(x, y));

        // grid, ticks and tick labels
        for &v in &xticks {
            let (px, _) = to_px(v, ylo);
            line(&root, (px, pt), (px, pb), grid_colour)?;
            line(&root, (px, pb), (px, pb + 5), BLACK)?;
            if last {
                put_text(
                    &root,
                    &xfmt.fmt(v),
                    (px, pb + 18),
                    14,
                    BLACK,
                    Align::Center,
                    false,
                )?;
            }
        }
        let mut ylab_w = 0.0f64;
        for &v in &yticks {
            let (_, py) = to_px(xlo, v);
            line(&root, (pl, py), (pr, py), grid_colour)?;
            line(&root, (pl - 5, py), (pl, py), BLACK)?;
            let label = yfmt.fmt(v);
            ylab_w = ylab_w.max(text_width(&label, 14));
            put_text(&root, &label, (pl - 8, py), 14, BLACK, Align::Right, false)?;
        }
        frame(&root, (pl, pt), (pr, pb), RGBColor(60, 60, 60))?;
        let ydesc_x = ((pl - 8) as f64 - ylab_w - 14.0).max(12.0).round() as i32;
        put_text(
            &root,
            panel.y_label,
            (ydesc_x, (pt + pb) / 2),
            16,
            BLACK,
            Align::Center,
            true,
        )?;
        if last {
            put_text(
                &root,
                x_label,
                ((pl + pr) / 2, pb + 46),
                16,
                BLACK,
                Align::Center,
                false,
            )?;
        }
        if ymm.is_none() {
            put_text(
                &root,
                "no data",
                ((pl + pr) / 2, (pt + pb) / 2),
                16,
                RGBColor(120, 120, 120),
                Align::Center,
                false,
            )?;
        }

        // series: split into finite runs
        for (s, ser) in panel.series.iter().enumerate() {
            let colour = rgb(PALETTE[s % PALETTE.len()]);
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for (&tt, &yy) in ser.t.iter().zip(ser.y) {
                if tt.is_finite() && yy.is_finite() {
                    if let Some(r) = runs.last_mut() {
                        r.push((tt, yy));
                    }
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            for run in runs.iter().filter(|r| !r.is_empty()) {
                if run.len() == 1 {
                    chart
                        .draw_series(std::iter::once(Circle::new(run[0], 3, colour.filled())))
                        .map_err(de)?;
                } else {
                    chart
                        .draw_series(LineSeries::new(run.iter().copied(), colour.stroke_width(2)))
                        .map_err(de)?;
                }
            }
        }

        // legend (upper right, inside the plot)
        let entries: Vec<(String, RGBColor)> = panel
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.label.is_empty())
            .map(|(s, ser)| {
                let label = if pts[s].is_empty() {
                    format!("{} (no data)", ser.label)
                } else {
                    ser.label.to_string()
                };
                (label, rgb(PALETTE[s % PALETTE.len()]))
            })
            .collect();
        if !entries.is_empty() {
            let lw = entries
                .iter()
                .map(|(l, _)| text_width(l, 14))
                .fold(0.0, f64::max);
            let bw = (lw + 52.0).ceil() as i32;
            let bh = 10 + 20 * entries.len() as i32;
            // corner hiding the fewest data points: UR, UL, LR, LL
            let corners = [
                (pr - 8 - bw, pt + 8),
                (pl + 8, pt + 8),
                (pr - 8 - bw, pb - 8 - bh),
                (pl + 8, pb - 8 - bh),
            ];
            let hidden = |&(x0, y0): &(i32, i32)| {
                pts.iter()
                    .flatten()
                    .filter(|&&(x, y)| {
                        let (px, py) = chart.backend_coord(&(x, y));
                        px >= x0 - 4 && px <= x0 + bw + 4 && py >= y0 - 4 && py <= y0 + bh + 4
                    })
                    .count()
            };
            let counts: Vec<usize> = corners.iter().map(hidden).collect();
            let best = (0..corners.len()).min_by_key(|&c| counts[c]).unwrap_or(0);
            let (bx0, by0) = corners[best];
            let bx1 = bx0 + bw;
            root.draw(&Rectangle::new(
                [(bx0, by0), (bx1, by0 + bh)],
                WHITE.mix(0.88).filled(),
            ))
            .map_err(de)?;
            frame(&root, (bx0, by0), (bx1, by0 + bh), RGBColor(170, 170, 170))?;
            for (e, (label, colour)) in entries.iter().enumerate() {
                let yy = by0 + 15 + 20 * e as i32;
                root.draw(&PathElement::new(
                    vec![(bx0 + 8, yy), (bx0 + 34, yy)],
                    colour.stroke_width(2),
                ))
                .map_err(de)?;
                put_text(&root, label, (bx0 + 42, yy), 14, BLACK, Align::Left, false)?;
            }
        }
    }

    root.present().map_err(de)?;
    Ok(())
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn rasteriser_shows_the_near_side_and_hides_the_far_side() {
        // A cylinder along z coloured by x, seen from +x: the centre pixel shows x = +1
        // (the top of the colour map), never the hidden side at x = −1.
        let (n1, n2) = (48, 12);
        let mut x = Vec::new();
        for j in 0..n2 {
            for i in 0..n1 {
                let th = std::f64::consts::TAU * i as f64 / n1 as f64;
                x.push([th.cos(), th.sin(), -2.0 + 4.0 * j as f64 / (n2 - 1) as f64]);
            }
        }
        let values: Vec<f64> = x.iter().map(|p| p[0]).collect();
        let spec = View3dSpec {
            title: "t",
            unit: "1",
            n1,
            n2,
            x: &x,
            values: &values,
            range: Some((-1.0, 1.0)),
            views: &[([-1.0, 0.0, 0.0], "from +x")],
        };
        let (w, h) = (100, 100);
        let img = rasterise(&spec, [-1.0, 0.0, 0.0], (-1.0, 1.0), (w, h));
        let px = |x: usize, y: usize| {
            let o = (y * w + x) * 3;
            (img[o], img[o + 1], img[o + 2])
        };
        let c = px(50, 50);
        let top = colormap(1.0);
        let bottom = colormap(0.0);
        let dist = |a: (u8, u8, u8), b: (u8, u8, u8)| {
            let d = |p: u8, q: u8| (p as f64 - q as f64).powi(2);
            d(a.0, b.0) + d(a.1, b.1) + d(a.2, b.2)
        };
        // Shading darkens by at most 35 %; compare directions in colour space.
        assert!(dist(c, top) < dist(c, bottom), "centre {c:?}");
        assert!(c.0 > 150 && c.2 < 100, "centre {c:?} is not the yellow end");
        // The corners are background.
        assert_eq!(px(0, 0), (255, 255, 255));
        // Screen axes: up = +y, right = −z. The axis (4 cm) spans 94 % of the row, the
        // diameter (2 cm) half of that along the column.
        let row = (0..w).filter(|&x| px(x, 50) != (255, 255, 255)).count();
        let col = (0..h).filter(|&y| px(50, y) != (255, 255, 255)).count();
        assert!((92..=96).contains(&row), "filled row {row} px");
        assert!((45..=49).contains(&col), "filled column {col} px");
    }

    fn out_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("gastrosim_maps_test_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Width and height from a PNG file's signature + IHDR chunk.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert!(bytes.len() > 33, "file too short for a PNG");
        assert_eq!(
            &bytes[0..8],
            &[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A],
            "PNG signature"
        );
        assert_eq!(&bytes[12..16], b"IHDR", "first chunk must be IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (w, h)
    }

    struct Synthetic {
        n1: usize,
        n2: usize,
        values: Vec<f64>,
        s1: Vec<f64>,
        s2: Vec<f64>,
        ids: Vec<u16>,
        names: Vec<String>,
        mask: Vec<bool>,
    }

    fn synthetic(n1: usize, n2: usize) -> Synthetic {
        let s1: Vec<f64> = (0..n1).map(|i| 360.0 * i as f64 / n1 as f64).collect();
        let s2: Vec<f64> = (0..n2).map(|j| 25.0 * j as f64 / (n2 - 1) as f64).collect();
        let mut values = Vec::new();
        let mut ids = Vec::new();
        let mut mask = Vec::new();
        for &along in &s2 {
            for &deg in &s1 {
                values.push(deg.to_radians().cos() * along);
                let id = if along < 6.0 {
                    // fundus, with a greater-curvature patch across the seam
                    if !(50.0..=310.0).contains(&deg) {
                        1
                    } else {
                        0
                    }
                } else if along < 16.0 {
                    2
                } else {
                    3
                };
                ids.push(id);
                mask.push(along > 18.0 && (150.0..=210.0).contains(&deg));
            }
        }
        let names = ["fundus", "cardiac patch", "body", "antrum"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        Synthetic {
            n1,
            n2,
            values,
            s1,
            s2,
            ids,
            names,
            mask,
        }
    }

    impl Synthetic {
        fn spec(&self) -> MapSpec<'_> {
            MapSpec {
                title: "Synthetic field cos(angle) * along",
                unit: "mN/cm",
                n1: self.n1,
                n2: self.n2,
                values: &self.values,
                s1: &self.s1,
                s1_label: "angle from greater curvature (deg)",
                s2: &self.s2,
                s2_label: "distance along centreline (cm)",
                regions: Some((&self.ids, &self.names)),
                range: None,
                mask: Some(&self.mask),
            }
        }
    }

    #[test]
    fn writes_png_with_regions() {
        let syn = synthetic(36, 30);
        let path = out_dir().join("synthetic_map.png");
        write_map_png(&path, &syn.spec()).expect("map written");
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(png_size(&bytes), MAP_SIZE);
        assert!(bytes.len() > 20_000, "PNG only {} bytes", bytes.len());
    }

    /// Raster of a field on a bare 24 x 10 grid (s1 = 0, 15, ..., 345 deg).
    fn raster_of(values: &[f64], s2: &[f64], range: (f64, f64), (w, h): (usize, usize)) -> Vec<u8> {
        let (n1, n2) = (24, s2.len());
        let s1: Vec<f64> = (0..n1).map(|i| 15.0 * i as f64).collect();
        let spec = MapSpec {
            title: "t",
            unit: "",
            n1,
            n2,
            values,
            s1: &s1,
            s1_label: "",
            s2,
            s2_label: "",
            regions: None,
            range: None,
            mask: None,
        };
        let g = validate_map(&spec).unwrap();
        render_raster(&g, &spec, range, (w, h), (0, 0))
    }

    fn pixel(raster: &[u8], w: usize, x: usize, y: usize) -> (u8, u8, u8) {
        let o = (y * w + x) * 3;
        (raster[o], raster[o + 1], raster[o + 2])
    }

    #[test]
    fn raster_closes_the_seam_and_puts_cardia_on_top() {
        let (w, h) = (480usize, 100usize);
        let s2: Vec<f64> = (0..10).map(|j| j as f64).collect();
        // value = around index i: 0 at node 0, 23 at node 23 (345 deg). The
        // strip 345..360 deg must interpolate from node 23 back to node 0.
        let values: Vec<f64> = (0..240).map(|k| (k % 24) as f64).collect();
        let r = raster_of(&values, &s2, (0.0, 23.0), (w, h));
        let lum = |x: usize| luminance(pixel(&r, w, x, h / 2));
        let at_deg = |d: f64| ((d / 360.0) * w as f64) as usize;
        assert!(lum(0) < 0.06, "left edge shows node 0: {}", lum(0));
        assert!(
            lum(w - 1) < 0.08,
            "right edge must wrap to node 0: {}",
            lum(w - 1)
        );
        assert!(
            lum(at_deg(345.0)) > 0.7,
            "node 23 is bright: {}",
            lum(at_deg(345.0))
        );
        // monotone through the seam strip: bright -> dark
        let strip: Vec<f64> = (at_deg(345.5)..w).map(lum).collect();
        assert!(
            strip.windows(2).all(|p| p[1] <= p[0] + 1e-9),
            "seam strip not monotone"
        );

        // value = along index j: j = 0 (cardia) must be at the top
        let values: Vec<f64> = (0..240).map(|k| (k / 24) as f64).collect();
        let r = raster_of(&values, &s2, (0.0, 9.0), (w, h));
        let top = luminance(pixel(&r, w, w / 3, 0));
        let bottom = luminance(pixel(&r, w, w / 3, h - 1));
        assert!(top < 0.06 && bottom > 0.7, "top {top}, bottom {bottom}");
        // ... also when s2 decreases with j
        let s2_rev: Vec<f64> = s2.iter().rev().copied().collect();
        let r = raster_of(&values, &s2_rev, (0.0, 9.0), (w, h));
        let top = luminance(pixel(&r, w, w / 3, 0));
        assert!(top < 0.06, "decreasing s2: top {top}");

        // a NaN node is grey around its node, finite neighbours are not
        let mut values = vec![1.0; 240];
        values[24 * 5 + 6] = f64::NAN; // i = 6 (90 deg), j = 5
        let r = raster_of(&values, &s2, (0.0, 2.0), (w, h));
        let y5 = (5.0 / 9.0 * h as f64) as usize;
        assert_eq!(pixel(&r, w, at_deg(90.0), y5), NAN_RGB);
        assert_eq!(pixel(&r, w, at_deg(120.0), y5), colormap(0.5));
    }

    #[test]
    fn colormap_endpoints_and_monotone_luminance() {
        let close = |a: (u8, u8, u8), b: (f64, f64, f64)| {
            let d = |x: u8, y: f64| (x as f64 / 255.0 - y).abs();
            d(a.0, b.0) < 0.02 && d(a.1, b.1) < 0.02 && d(a.2, b.2) < 0.02
        };
        // matplotlib viridis reference samples
        assert!(
            close(colormap(0.0), (0.267, 0.005, 0.329)),
            "{:?}",
            colormap(0.0)
        );
        assert!(
            close(colormap(0.25), (0.230, 0.322, 0.546)),
            "{:?}",
            colormap(0.25)
        );
        assert!(
            close(colormap(0.5), (0.128, 0.567, 0.551)),
            "{:?}",
            colormap(0.5)
        );
        assert!(
            close(colormap(0.75), (0.369, 0.789, 0.383)),
            "{:?}",
            colormap(0.75)
        );
        assert!(
            close(colormap(1.0), (0.993, 0.906, 0.144)),
            "{:?}",
            colormap(1.0)
        );
        // clamping
        assert_eq!(colormap(-3.0), colormap(0.0));
        assert_eq!(colormap(7.0), colormap(1.0));
        assert_eq!(colormap(f64::NAN), NAN_RGB);
        // luminance strictly increases (sampled at 1/64 steps)
        let mut prev = -1.0;
        for k in 0..=64 {
            let l = luminance(colormap(k as f64 / 64.0));
            assert!(
                l > prev,
                "luminance not increasing at t = {}",
                k as f64 / 64.0
            );
            prev = l;
        }
        assert!(luminance(colormap(1.0)) - luminance(colormap(0.0)) > 0.7);
    }

    #[test]
    fn bad_input_is_reported_not_panicking() {
        let syn = synthetic(12, 5);
        let dir = out_dir();
        let path = dir.join("bad.png");
        let short = &syn.values[..syn.values.len() - 1];
        let e = write_map_png(
            &path,
            &MapSpec {
                values: short,
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(
            matches!(&e, MapError::Input(m) if m.contains("values")),
            "{e}"
        );
        assert!(!e.to_string().contains('\n'));
        let e = write_map_png(
            &path,
            &MapSpec {
                s1: &syn.s1[..11],
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(matches!(&e, MapError::Input(m) if m.contains("s1")), "{e}");
        let e = write_map_png(
            &path,
            &MapSpec {
                n1: 2,
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(matches!(&e, MapError::Input(m) if m.contains("n1")), "{e}");
        let e = write_map_png(
            &path,
            &MapSpec {
                n2: 1,
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(matches!(e, MapError::Input(_)), "{e}");
        let e = write_map_png(
            &path,
            &MapSpec {
                mask: Some(&syn.mask[1..]),
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(
            matches!(&e, MapError::Input(m) if m.contains("mask")),
            "{e}"
        );
        let e = write_map_png(
            &path,
            &MapSpec {
                regions: Some((&syn.ids[1..], &syn.names)),
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(
            matches!(&e, MapError::Input(m) if m.contains("region")),
            "{e}"
        );
        let e = write_map_png(
            &path,
            &MapSpec {
                range: Some((2.0, 1.0)),
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(matches!(e, MapError::Input(_)), "{e}");
        let mut s1 = syn.s1.clone();
        s1.swap(3, 4);
        let e = write_map_png(
            &path,
            &MapSpec {
                s1: &s1,
                ..syn.spec()
            },
        )
        .unwrap_err();
        assert!(
            matches!(&e, MapError::Input(m) if m.contains("increasing")),
            "{e}"
        );
        let e = write_map_png(&dir.join("bad.txt"), &syn.spec()).unwrap_err();
        assert!(matches!(e, MapError::Input(_)), "{e}");
        assert!(!path.exists(), "no file may be written for bad input");
        // traces
        let t = [0.0, 1.0, 2.0];
        let y = [0.0, 1.0];
        let panels = [PanelSpec {
            y_label: "y",
            series: vec![Series {
                label: "a",
                t: &t,
                y: &y,
            }],
        }];
        let e = write_traces_png(&dir.join("bad_traces.png"), "t", "x", &panels).unwrap_err();
        assert!(
            matches!(&e, MapError::Input(m) if m.contains("length")),
            "{e}"
        );
        let e = write_traces_png(&dir.join("bad_traces.png"), "t", "x", &[]).unwrap_err();
        assert!(matches!(e, MapError::Input(_)), "{e}");
    }

    #[test]
    fn nan_values_do_not_panic() {
        let mut syn = synthetic(20, 12);
        for k in [0, 5, 47, 100, 239] {
            syn.values[k] = f64::NAN;
        }
        syn.values[60] = f64::INFINITY;
        let dir = out_dir();
        let path = dir.join("nan_map.png");
        write_map_png(&path, &syn.spec()).expect("map with NaN");
        assert_eq!(png_size(&std::fs::read(&path).unwrap()), MAP_SIZE);
        // all NaN
        let all_nan = vec![f64::NAN; syn.values.len()];
        let path = dir.join("all_nan_map.png");
        write_map_png(
            &path,
            &MapSpec {
                values: &all_nan,
                ..syn.spec()
            },
        )
        .expect("all NaN");
        // constant field, no regions, decreasing s2, user range
        let constant = vec![1.5; syn.values.len()];
        let s2rev: Vec<f64> = syn.s2.iter().rev().copied().collect();
        let path = dir.join("const_map.png");
        write_map_png(
            &path,
            &MapSpec {
                values: &constant,
                s2: &s2rev,
                regions: None,
                mask: None,
                ..syn.spec()
            },
        )
        .expect("constant");
        let path = dir.join("range_map.png");
        write_map_png(
            &path,
            &MapSpec {
                range: Some((0.0, 0.0)),
                ..syn.spec()
            },
        )
        .expect("range");
        // NaN in a trace
        let t: Vec<f64> = (0..50).map(|k| k as f64).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| if t == 20.0 { f64::NAN } else { t.sin() })
            .collect();
        let nan_y = vec![f64::NAN; 50];
        let panels = [PanelSpec {
            y_label: "y",
            series: vec![
                Series {
                    label: "sin",
                    t: &t,
                    y: &y,
                },
                Series {
                    label: "nan",
                    t: &t,
                    y: &nan_y,
                },
            ],
        }];
        write_traces_png(&dir.join("nan_traces.png"), "NaN traces", "t (s)", &panels)
            .expect("traces");
    }

    #[test]
    fn writes_traces_png() {
        let t: Vec<f64> = (0..=600).map(|k| k as f64 * 0.1).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|&t| -70.0 + 40.0 * (-(t % 20.0 - 5.0).powi(2) / 4.0).exp())
            .collect();
        let ca: Vec<f64> = t
            .iter()
            .map(|&t| 0.1 + 0.3 * (-(t % 20.0 - 7.0).powi(2) / 9.0).exp())
            .collect();
        let tc: Vec<f64> = ca.iter().map(|c| 12.0 * c).collect();
        let tl: Vec<f64> = ca.iter().map(|c| 7.0 * c).collect();
        let panels = [
            PanelSpec {
                y_label: "V (mV)",
                series: vec![Series {
                    label: "V",
                    t: &t,
                    y: &v,
                }],
            },
            PanelSpec {
                y_label: "[Ca] (µM)",
                series: vec![Series {
                    label: "Ca",
                    t: &t,
                    y: &ca,
                }],
            },
            PanelSpec {
                y_label: "T (mN/cm)",
                series: vec![
                    Series {
                        label: "T_c",
                        t: &t,
                        y: &tc,
                    },
                    Series {
                        label: "T_l",
                        t: &t,
                        y: &tl,
                    },
                ],
            },
        ];
        let path = out_dir().join("traces.png");
        write_traces_png(&path, "Single cell run", "time (s)", &panels).expect("traces");
        let bytes = std::fs::read(&path).unwrap();
        let (w, h) = png_size(&bytes);
        assert_eq!(w, 1000);
        assert_eq!(h, 110 + 240 * 3);
        assert!(bytes.len() > 10_000);
    }

    #[test]
    fn font_metrics_match_plotters() {
        ensure_font().unwrap();
        let m = metrics().expect("embedded font tables readable");
        assert_ne!(m.glyph('A'), 0);
        assert_ne!(m.glyph('µ'), 0);
        assert_eq!(m.glyph('\u{10FFFF}'), 0);
        // DejaVu Sans has tabular digits
        let w0 = text_width("0", 14);
        for d in "123456789".chars() {
            assert!((text_width(&d.to_string(), 14) - w0).abs() < 1e-9);
        }
        // same scale as plotters' own layout (which sums advances + kerning)
        let mut buf = vec![0u8; 300 * 40 * 3];
        let area = BitMapBackend::with_buffer(&mut buf, (300, 40)).into_drawing_area();
        for text in [
            "angle from greater curvature (deg)",
            "T_c (mN/cm)",
            "AVATAR 0.125",
        ] {
            let (pw, _) = area
                .estimate_text_size(text, &text_style(16, BLACK))
                .unwrap();
            let mine = text_width(text, 16);
            assert!(
                (mine - pw as f64).abs() <= 1.5,
                "{text}: {mine} vs plotters {pw}"
            );
        }
    }

    #[test]
    fn tick_helpers() {
        let (t, s) = nice_ticks(0.0, 1.0, 5);
        assert_eq!(s, 0.2);
        assert_eq!(t.len(), 6);
        assert_eq!(TickFmt::new(0.25, 1.0).fmt(0.75), "0.75");
        assert_eq!(TickFmt::new(5.0, 20.0).fmt(-0.0), "0");
        assert_eq!(ticks_with_step(0.0, 360.0, 45.0).len(), 9);
        assert_eq!(angle_label(std::f64::consts::PI), "π");
        assert_eq!(fmt_sig(1.23456), "1.235");
    }
}

//! The open-surface envelope map of a nodal field ([`write_map_png`]).
//!
//! The stomach wall is a tube grid with `n1` nodes around (periodic index `i`) and `n2`
//! nodes along (index `j`, cardia → pylorus); node `k = i + n1*j`. A map shows one nodal
//! scalar field on the unrolled surface:
//!
//! * horizontal axis: the around coordinate `s1` (e.g. angle in degrees). The periodic seam
//!   is closed, so the image spans `s1[0] ..= s1[0] + P` with period
//!   `P = (s1[n1-1] - s1[0]) * n1 / (n1-1)` (the seam cell gets the mean node spacing:
//!   `s1 = 0, 10, …, 350` spans 0…360). The strip between the last node and the right edge
//!   interpolates between node `n1-1` and node `0`, so the left and right image edges both
//!   show node 0 and the picture is continuous across the seam;
//! * vertical axis: the along coordinate `s2`, with `j = 0` (cardia) at the TOP and
//!   `j = n2-1` (pylorus) at the bottom, whether `s2` increases or decreases with `j`;
//! * colour: bilinear interpolation of the nodal values, mapped through
//!   [`super::colormap`] (viridis). Non-finite values (NaN, ±inf) are drawn grey in the
//!   half-cell around their node and are excluded from the colour range;
//! * optional region boundaries (thin black lines with a light halo, half-way between nodes
//!   of different region id, following the node cells) with region names on a light
//!   background at the region centroids (a name whose centroid lies on the seam is written
//!   at both edges), and an optional per-node mask drawn as diagonal hatching over the
//!   half-cell around each flagged node.
//!
//! A vertical colour bar on the right carries tick values and a label composed of the title
//! and the unit.

use super::colour::{blend, colormap, hatch_colour, on_hatch, rgb, BOUNDARY_RGB, NAN_RGB};
use super::draw::axis_px;
use super::draw::blit;
use super::draw::check_len;
use super::draw::check_png_path;
use super::draw::colour_bar;
use super::draw::frame;
use super::draw::line;
use super::draw::title_line;
use super::draw::BAR_LEFT;
use super::draw::MAP_H;
use super::draw::MAP_LEFT;
use super::draw::MAP_SIZE;
use super::draw::MAP_TOP;
use super::draw::MAP_W;
use super::font::{ensure_font, put_text, text_width, Align};
use super::ticks::angle_label;
use super::ticks::finite_min_max;
use super::ticks::fmt_sig;
use super::ticks::nice_ticks;
use super::ticks::ticks_with_step;
use super::ticks::widen_range;
use super::ticks::TickFmt;
use super::{de, PlotError};
use plotters::prelude::*;
use std::path::Path;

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
    /// A field of classes (a flag: 0 and 1): the names of classes 0, 1, …; each node's
    /// cell is drawn in its class's colour (no interpolation) and the colour bar becomes a
    /// legend of the classes. Values are rounded to the nearest class.
    pub classes: Option<&'a [&'a str]>,
    /// Points to mark on the map (pacemakers, probes), drawn over the colours with their
    /// labels.
    pub markers: &'a [Marker],
    /// What a non-finite value means, for the legend of the grey nodes (e.g. "not
    /// activated" for an activation time); `None`: "NaN / inf".
    pub missing: Option<&'a str>,
}

/// The box `[x0, y0, x1, y1]` (px) of a marker's label of half-size `half` beside the marker
/// at `at`, inside `bounds` (`[left, top, right, bottom]` of the map): the first of above
/// right, below right, above left, below left, right and left that overlaps none of `taken`
/// (the first if each does).
pub(crate) fn place_label(
    at: (i32, i32),
    half: (i32, i32),
    bounds: [i32; 4],
    taken: &[[i32; 4]],
) -> [i32; 4] {
    let ((px, py), (hw, hh), [l, t, r, b]) = (at, half, bounds);
    let boxed = |cx: i32, cy: i32| {
        let cx = cx.min(r - hw - 2).max(l + hw + 1);
        let cy = cy.min(b - hh - 2).max(t + hh + 1);
        [cx - hw, cy - hh, cx + hw, cy + hh]
    };
    let (right, left) = (px + 6 + hw, px - 6 - hw);
    let (above, below) = (py - 12 - hh, py + 12 + hh);
    let candidates = [
        boxed(right, above),
        boxed(right, below),
        boxed(left, above),
        boxed(left, below),
        boxed(px + 12 + hw, py),
        boxed(px - 12 - hw, py),
    ];
    let overlaps =
        |a: &[i32; 4], o: &[i32; 4]| a[0] < o[2] && o[0] < a[2] && a[1] < o[3] && o[1] < a[3];
    candidates
        .iter()
        .find(|c| !taken.iter().any(|o| overlaps(c, o)))
        .copied()
        .unwrap_or(candidates[0])
}

/// A point marked on a map.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Around coordinate (as `s1`).
    pub s1: f64,
    /// Along coordinate (as `s2`).
    pub s2: f64,
    /// Label written next to it.
    pub label: String,
    /// A pacemaker (a red ring) or a probe (a white dot).
    pub pacemaker: bool,
}

/// The colours of classes 0, 1, … of a map of classes (light grey, then strong colours).
pub(crate) fn class_colour(c: usize) -> (u8, u8, u8) {
    const C: [(u8, u8, u8); 4] = [
        (225, 225, 225),
        (230, 120, 20),
        (40, 110, 180),
        (60, 160, 60),
    ];
    C[c % C.len()]
}

/// The class of value `v` among `n` classes (rounded, clamped).
fn class_of(v: f64, n: usize) -> usize {
    if v.is_finite() {
        (v.round().max(0.0) as usize).min(n.saturating_sub(1))
    } else {
        0
    }
}

/// Validated map geometry.
pub(crate) struct Grid<'a> {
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

pub(crate) fn validate_map<'a>(spec: &MapSpec<'a>) -> Result<Grid<'a>, PlotError> {
    let (n1, n2) = (spec.n1, spec.n2);
    if n1 < 3 {
        return Err(PlotError::Input(format!(
            "n1 = {n1}: at least 3 nodes around the tube are required"
        )));
    }
    if n2 < 2 {
        return Err(PlotError::Input(format!(
            "n2 = {n2}: at least 2 nodes along the tube are required"
        )));
    }
    let nn = n1
        .checked_mul(n2)
        .filter(|&nn| nn <= 100_000_000)
        .ok_or_else(|| PlotError::Input(format!("grid {n1} x {n2} is too large")))?;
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
            return Err(PlotError::Input(format!(
                "{name}[{k}] = {} is not finite",
                s[k]
            )));
        }
    }
    if let Some(k) = spec.s1.windows(2).position(|w| w[1] <= w[0]) {
        return Err(PlotError::Input(format!(
            "s1 must be strictly increasing, but s1[{}] = {} and s1[{}] = {}",
            k,
            spec.s1[k],
            k + 1,
            spec.s1[k + 1]
        )));
    }
    let dir = if spec.s2[1] > spec.s2[0] { 1.0 } else { -1.0 };
    if let Some(k) = spec.s2.windows(2).position(|w| (w[1] - w[0]) * dir <= 0.0) {
        return Err(PlotError::Input(format!(
            "s2 must be strictly monotone, but s2[{}] = {} and s2[{}] = {}",
            k,
            spec.s2[k],
            k + 1,
            spec.s2[k + 1]
        )));
    }
    if let Some((lo, hi)) = spec.range {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(PlotError::Input(format!(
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
        return Err(PlotError::Input(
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

/// Cell index `i` (into `xs`, `0 <= i < xs.len()-1`) and fraction in [0, 1].
pub(crate) fn locate(xs: &[f64], v: f64) -> (usize, f64) {
    let n = xs.len();
    let p = xs.partition_point(|&a| a <= v);
    let i = p.saturating_sub(1).min(n - 2);
    let a = ((v - xs[i]) / (xs[i + 1] - xs[i])).clamp(0.0, 1.0);
    (i, a)
}

/// Horizontal sampling position of one pixel column.
#[derive(Clone, Copy)]
pub(crate) struct ColPos {
    i0: usize,
    i1: usize,
    a: f64,
    near: usize,
}

/// Vertical sampling position of one pixel row.
#[derive(Clone, Copy)]
pub(crate) struct RowPos {
    j: usize,
    b: f64,
    near: usize,
}

pub(crate) fn column_positions(g: &Grid, w: usize) -> Vec<ColPos> {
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

pub(crate) fn row_positions(g: &Grid, h: usize) -> Vec<RowPos> {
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
pub(crate) fn sample(g: &Grid, c: ColPos, r: RowPos) -> Option<f64> {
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
pub(crate) fn render_raster(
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
            let kn = k(c, r);
            let mut col = match (spec.classes, sample(g, *c, *r)) {
                (Some(names), _) if spec.values[kn].is_finite() => {
                    class_colour(class_of(spec.values[kn], names.len()))
                }
                (_, None) | (Some(_), _) => NAN_RGB,
                (None, Some(v)) => colormap((v - lo) / (hi - lo)),
            };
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
pub(crate) fn region_labels(g: &Grid, spec: &MapSpec) -> Vec<(String, f64, f64)> {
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

/// The frame of a 16 × 16 legend swatch at `at` and its label.
fn swatch_label<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    (x, y): (i32, i32),
    label: &str,
) -> Result<(), PlotError> {
    frame(root, (x, y), (x + 16, y + 16), BLACK)?;
    put_text(root, label, (x + 22, y + 8), 12, BLACK, Align::Left, false)
}

/// The relative variation below which a field is drawn as flat.
const FLAT: f64 = 1e-3;

/// The colour range of `spec` with finite data range `data`, and whether the data are
/// flat: data that vary by less than 0.1 % of their size are drawn on a fixed range of ±1 %
/// around their mean (autoscaling would stretch rounding noise over the whole map, with
/// ticks that all print the same number).
fn colour_range(spec: &MapSpec, data: Option<(f64, f64)>) -> ((f64, f64), bool) {
    let flat = match (spec.range, spec.classes, data) {
        (None, None, Some((a, b))) => b - a <= FLAT * a.abs().max(b.abs()),
        _ => false,
    };
    match data {
        Some((a, b)) if flat => {
            let mid = 0.5 * (a + b);
            let d = if mid == 0.0 { 1.0 } else { 0.01 * mid.abs() };
            ((mid - d, mid + d), true)
        }
        _ => (widen_range(spec.range, data), false),
    }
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
/// Errors: [`PlotError::Input`] for inconsistent input (checked before any
/// file is created), [`PlotError::Draw`] for rendering or I/O failures.
pub fn write_map_png(path: &Path, spec: &MapSpec) -> Result<(), PlotError> {
    let g = validate_map(spec)?;
    check_png_path(path)?;
    ensure_font()?;

    let data_mm = finite_min_max(spec.values);
    let n_bad = spec.values.iter().filter(|v| !v.is_finite()).count();
    let ((lo, hi), flat) = colour_range(spec, data_mm);
    let clipped = match (spec.range, data_mm) {
        (Some(_), Some((a, b))) => a < lo || b > hi,
        _ => false,
    };

    super::write_atomically(path, |tmp| {
        draw_map(tmp, spec, &g, n_bad, data_mm, (lo, hi), (clipped, flat))
    })
}

/// Draw the map of `spec` (validated as `g`) into the PNG file `path`.
fn draw_map(
    path: &Path,
    spec: &MapSpec,
    g: &Grid,
    n_bad: usize,
    data_mm: Option<(f64, f64)>,
    (lo, hi): (f64, f64),
    (clipped, flat): (bool, bool),
) -> Result<(), PlotError> {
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
        summary += &format!(
            "   ·   {n_bad} {} (grey)",
            spec.missing.unwrap_or("non-finite")
        );
    }
    if flat {
        summary += "   ·   flat (varies by < 0.1 %): colours over ±1 % of the mean";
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
    let raster = render_raster(g, spec, (lo, hi), (w, h), (l, t));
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

    // The boxes of the labels drawn so far (region names, then markers), which a marker's
    // label keeps clear of.
    let mut taken: Vec<[i32; 4]> = Vec::new();
    // ---- region labels (duplicated at both edges when on the seam)
    for (name, xs1, ys2) in region_labels(g, spec) {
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
            let rect = [sx - half_w, py - half_h, sx + half_w, py + half_h];
            taken.push(rect);
            root.draw(&Rectangle::new(
                [(rect[0], rect[1]), (rect[2], rect[3])],
                WHITE.mix(0.78).filled(),
            ))
            .map_err(de)?;
            put_text(&root, &name, (sx, py), 12, BLACK, Align::Center, false)?;
        }
    }

    // ---- markers: pacemakers (red rings) and probes (white dots), with their labels
    let spots = spec.markers.iter().flat_map(|m| {
        // A marker on the seam is drawn at both edges, as the seam's colours are.
        let u = (m.s1 - x0).rem_euclid(span) / span;
        let on_seam = !(1e-9..=1.0 - 1e-9).contains(&u);
        let at: Vec<f64> = if on_seam { vec![0.0, 1.0] } else { vec![u] };
        at.into_iter().map(move |u| (m, u))
    });
    for (m, u) in spots {
        let px = axis_px(l, w, u);
        let py = ypx(m.s2).clamp(t, b - 1);
        if m.pacemaker {
            let red = RGBColor(220, 30, 30);
            root.draw(&Circle::new((px, py), 9, WHITE.stroke_width(4)))
                .map_err(de)?;
            root.draw(&Circle::new((px, py), 9, red.stroke_width(2)))
                .map_err(de)?;
        } else {
            root.draw(&Circle::new((px, py), 5, WHITE.filled()))
                .map_err(de)?;
            root.draw(&Circle::new((px, py), 5, BLACK.stroke_width(1)))
                .map_err(de)?;
        }
        // The label beside the marker, clear of the region names and of the other
        // markers' labels where the map leaves room, inside the map.
        let half_w = (text_width(&m.label, 12) / 2.0).ceil() as i32 + 3;
        let rect = place_label((px, py), (half_w, 8), [l, t, r, b], &taken);
        taken.push(rect);
        root.draw(&Rectangle::new(
            [(rect[0], rect[1]), (rect[2], rect[3])],
            WHITE.mix(0.9).filled(),
        ))
        .map_err(de)?;
        let centre = ((rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2);
        put_text(&root, &m.label, centre, 12, BLACK, Align::Center, false)?;
    }

    // ---- colour bar (a legend of the classes for a map of classes)
    let bx0 = BAR_LEFT;
    let mut ly = b + 14;
    match spec.classes {
        None => colour_bar(&root, (lo, hi), spec.title, spec.unit, (t, b, h))?,
        Some(names) => {
            for (c, name) in names.iter().enumerate() {
                let n = spec
                    .values
                    .iter()
                    .filter(|v| v.is_finite() && class_of(**v, names.len()) == c)
                    .count();
                let y = t + 24 * c as i32;
                root.draw(&Rectangle::new(
                    [(bx0, y), (bx0 + 16, y + 16)],
                    rgb(class_colour(c)).filled(),
                ))
                .map_err(de)?;
                swatch_label(&root, (bx0, y), &format!("{name} ({n} nodes)"))?;
            }
            ly = t + 24 * names.len() as i32 + 10;
        }
    }

    // ---- legend swatches below the colour bar
    if n_bad > 0 {
        root.draw(&Rectangle::new(
            [(bx0, ly), (bx0 + 16, ly + 16)],
            rgb(NAN_RGB).filled(),
        ))
        .map_err(de)?;
        swatch_label(&root, (bx0, ly), spec.missing.unwrap_or("NaN / inf"))?;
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
        swatch_label(&root, (bx0, ly), "flagged (mask)")?;
    }

    root.present().map_err(de)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marker_label_keeps_clear_of_the_labels_already_drawn() {
        let bounds = [0, 0, 400, 300];
        // Nothing in the way: above right of the marker.
        let free = place_label((100, 150), (30, 8), bounds, &[]);
        assert_eq!(free, [106, 122, 166, 138]);
        // A region name there: below right instead, and that box overlaps nothing.
        let region = [80, 120, 200, 140];
        let moved = place_label((100, 150), (30, 8), bounds, &[region]);
        assert_eq!(moved, [106, 162, 166, 178]);
        // Against the top edge the box stays inside the map.
        let top = place_label((100, 5), (30, 8), bounds, &[]);
        assert!(top[1] >= 0 && top[3] <= 300, "{top:?}");
        // Boxed in on every side: the first place (overlapping) rather than none.
        let all = [[0, 0, 400, 300]];
        assert_eq!(place_label((100, 150), (30, 8), bounds, &all), free);
    }
    use crate::plot::colour::luminance;
    use crate::plot::test_util::{out_dir, png_size};
    use crate::plot::traces::{write_traces_png, PanelSpec, Series};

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
                classes: None,
                markers: &[],
                missing: None,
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
        let n1 = 24;
        let s1: Vec<f64> = (0..n1).map(|i| 15.0 * i as f64).collect();
        let spec = bare(values, &s1, s2);
        let g = validate_map(&spec).unwrap();
        render_raster(&g, &spec, range, (w, h), (0, 0))
    }

    /// A map of `values` on the grid `s1` × `s2`, with nothing else.
    fn bare<'a>(values: &'a [f64], s1: &'a [f64], s2: &'a [f64]) -> MapSpec<'a> {
        MapSpec {
            classes: None,
            markers: &[],
            missing: None,
            title: "t",
            unit: "1",
            n1: s1.len(),
            n2: s2.len(),
            values,
            s1,
            s1_label: "",
            s2,
            s2_label: "",
            regions: None,
            range: None,
            mask: None,
        }
    }

    /// A field that varies by 0.01 mV at −84 mV is flat: ±1 % around its mean, not its own
    /// min..max; one that varies by 1 % is not; a user range is kept.
    #[test]
    fn flat_data_get_a_fixed_range() {
        let s1: Vec<f64> = (0..4).map(|i| 90.0 * i as f64).collect();
        let s2 = [0.0, 1.0];
        let values = [-84.0, -84.01, -84.0, -84.0, -84.0, -84.0, -84.0, -84.0];
        let mut spec = bare(&values, &s1, &s2);
        let ((lo, hi), flat) = colour_range(&spec, finite_min_max(&values));
        assert!(flat);
        assert!((lo + 84.005 + 0.84005).abs() < 1e-9 && (hi + 84.005 - 0.84005).abs() < 1e-9);
        let ((lo, hi), flat) = colour_range(&spec, Some((-84.0, -83.0)));
        assert!(!flat && lo == -84.0 && hi == -83.0);
        spec.range = Some((-90.0, -80.0));
        assert_eq!(
            colour_range(&spec, finite_min_max(&values)),
            ((-90.0, -80.0), false)
        );
    }

    /// A map of classes has exactly its classes' colours, nearest-node (no blend).
    #[test]
    fn a_map_of_classes_has_only_the_class_colours() {
        let (n1, s2) = (24, [0.0, 1.0, 2.0, 3.0]);
        let s1: Vec<f64> = (0..n1).map(|i| 15.0 * i as f64).collect();
        let values: Vec<f64> = (0..n1 * s2.len()).map(|k| ((k / 5) % 2) as f64).collect();
        let names = ["taut", "wrinkled"];
        let spec = MapSpec {
            classes: Some(&names),
            ..bare(&values, &s1, &s2)
        };
        let g = validate_map(&spec).unwrap();
        let (w, h) = (96, 40);
        let raster = render_raster(&g, &spec, (0.0, 1.0), (w, h), (0, 0));
        let mut seen = std::collections::BTreeSet::new();
        for y in 0..h {
            for x in 0..w {
                seen.insert(pixel(&raster, w, x, y));
            }
        }
        let want: std::collections::BTreeSet<_> = [class_colour(0), class_colour(1)].into();
        assert_eq!(seen, want);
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
    fn bad_input_is_reported_not_panicking() {
        let syn = synthetic(12, 5);
        let dir = out_dir();
        let path = dir.join("bad.png");
        // Each spec is refused as bad input whose message names the problem (`""`: any).
        let refused = |spec: MapSpec, needle: &str| {
            let e = write_map_png(&path, &spec).unwrap_err();
            assert!(
                matches!(&e, PlotError::Input(m) if m.contains(needle)),
                "{e}"
            );
            assert!(!e.to_string().contains('\n'));
        };
        let short = &syn.values[..syn.values.len() - 1];
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                values: short,
                ..syn.spec()
            },
            "values",
        );
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                s1: &syn.s1[..11],
                ..syn.spec()
            },
            "s1",
        );
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                n1: 2,
                ..syn.spec()
            },
            "n1",
        );
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                n2: 1,
                ..syn.spec()
            },
            "",
        );
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                mask: Some(&syn.mask[1..]),
                ..syn.spec()
            },
            "mask",
        );
        let ids = Some((&syn.ids[1..], &syn.names[..]));
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                regions: ids,
                ..syn.spec()
            },
            "region",
        );
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                range: Some((2.0, 1.0)),
                ..syn.spec()
            },
            "",
        );
        let mut s1 = syn.s1.clone();
        s1.swap(3, 4);
        refused(
            MapSpec {
                classes: None,
                markers: &[],
                missing: None,
                s1: &s1,
                ..syn.spec()
            },
            "increasing",
        );
        let e = write_map_png(&dir.join("bad.txt"), &syn.spec()).unwrap_err();
        assert!(matches!(e, PlotError::Input(_)), "{e}");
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
            matches!(&e, PlotError::Input(m) if m.contains("length")),
            "{e}"
        );
        let e = write_traces_png(&dir.join("bad_traces.png"), "t", "x", &[]).unwrap_err();
        assert!(matches!(e, PlotError::Input(_)), "{e}");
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
                classes: None,
                markers: &[],
                missing: None,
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
                classes: None,
                markers: &[],
                missing: None,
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
                classes: None,
                markers: &[],
                missing: None,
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
}

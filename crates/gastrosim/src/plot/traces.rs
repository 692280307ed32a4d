//! Stacked time-trace panels sharing one x axis ([`write_traces_png`]).

use super::colour::{rgb, PALETTE};
use super::draw::{check_png_path, frame, line};
use super::font::{ensure_font, put_text, text_width, Align};
use super::ticks::{finite_min_max, nice_ticks, widen, TickFmt};
use super::{de, PlotError};
use plotters::prelude::*;
use std::path::Path;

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

/// Pixel layout of a trace figure: title band, height per panel, room for the
/// x axis labels below the last panel, and left edge of the plot boxes.
/// The finite points `(t, y)` of a series.
fn finite_pairs(s: &Series) -> Vec<(f64, f64)> {
    s.t.iter()
        .zip(s.y)
        .filter(|(t, y)| t.is_finite() && y.is_finite())
        .map(|(t, y)| (*t, *y))
        .collect()
}

/// Whether every panel shows the same series (the probes of a run): then they share one
/// legend, in the first panel, instead of repeating it in each.
fn shared_legend(panels: &[PanelSpec]) -> bool {
    panels.iter().all(|p| {
        p.series
            .iter()
            .map(|s| s.label)
            .eq(panels[0].series.iter().map(|s| s.label))
    })
}

const TRACE_HEAD: i32 = 50;
const TRACE_PANEL: i32 = 240;
const TRACE_FOOT: i32 = 60;
const TRACE_LEFT: i32 = 104;

/// Write stacked time-trace panels sharing the x axis to a PNG at `path`
/// (must end in `.png`; 1000 px wide, 110 px + 240 px per panel high).
///
/// Every panel gets its own y range (finite data, padded by 5 %), a light
/// grid, its `y_label` and a legend of its labelled series (in the corner
/// of the panel that hides the fewest data points, upper right first; when
/// every panel shows the same series, only the first panel has the legend);
/// only the bottom panel carries the x tick labels and `x_label`.
/// Series colours cycle through the 10-colour "tab10" palette. Non-finite
/// samples break a line; a panel without finite data is drawn empty with
/// "no data".
///
/// Errors: [`PlotError::Input`] when there are no panels (or more than 16), or
/// a series has `t.len() != y.len()` (the message names panel and series);
/// [`PlotError::Draw`] for rendering or I/O failures.
pub fn write_traces_png(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[PanelSpec],
) -> Result<(), PlotError> {
    if panels.is_empty() {
        return Err(PlotError::Input("at least one panel is required".into()));
    }
    if panels.len() > 16 {
        return Err(PlotError::Input(format!(
            "{} panels requested; at most 16 fit in one figure",
            panels.len()
        )));
    }
    for (p, panel) in panels.iter().enumerate() {
        for (s, ser) in panel.series.iter().enumerate() {
            if ser.t.len() != ser.y.len() {
                return Err(PlotError::Input(format!(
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
    super::write_atomically(path, |tmp| {
        draw_traces(
            tmp,
            title,
            x_label,
            panels,
            (width, height),
            (xlo, xhi),
            &xticks,
            xfmt,
        )
    })
}

/// Draw the panels into the PNG file `path`.
#[allow(clippy::too_many_arguments)]
fn draw_traces(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[PanelSpec],
    (width, height): (u32, u32),
    (xlo, xhi): (f64, f64),
    xticks: &[f64],
    xfmt: TickFmt,
) -> Result<(), PlotError> {
    let n = panels.len();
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
    let shared_legend = shared_legend(panels);
    for (p, panel) in panels.iter().enumerate() {
        let last = p + 1 == n;
        let ptop = TRACE_HEAD + p as i32 * TRACE_PANEL + 8;
        let pbot = TRACE_HEAD + (p as i32 + 1) * TRACE_PANEL - 12;
        let area = root
            .clone()
            .shrink((left, ptop), ((right - left) as u32, (pbot - ptop) as u32));
        let pts: Vec<Vec<(f64, f64)>> = panel.series.iter().map(finite_pairs).collect();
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
        for &v in xticks {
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
        if !entries.is_empty() && (p == 0 || !shared_legend) {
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

#[cfg(test)]
mod tests {

    #[test]
    fn panels_of_the_same_series_share_one_legend() {
        let (t, y) = ([0.0, 1.0], [0.0, 1.0]);
        let s = |label| Series {
            label,
            t: &t,
            y: &y,
        };
        let p = |labels: &[&'static str]| PanelSpec {
            y_label: "y",
            series: labels.iter().map(|l| s(l)).collect(),
        };
        assert!(shared_legend(&[p(&["a", "b"]), p(&["a", "b"])]));
        assert!(!shared_legend(&[p(&["a", "b"]), p(&["a"])]));
        assert!(!shared_legend(&[p(&["a", "b"]), p(&["b", "a"])]));
    }

    use super::*;
    use crate::plot::test_util::{out_dir, png_size};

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
}

//! An animated GIF of envelope maps over time ([`write_animation_gif`]), encoded by
//! plotters' `bitmap_gif` backend.

use super::colour::colormap;
use super::draw::{axis_px, blit, frame, line};
use super::font::{ensure_font, put_text, Align};
use super::map::{render_raster, validate_map, MapSpec};
use super::ticks::{fmt_sig, nice_ticks, TickFmt};
use super::{de, PlotError};
use plotters::prelude::*;
use std::path::Path;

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
    axes_caption: &str,
) -> Result<(), PlotError> {
    ensure_font()?;
    let (pw, ph) = (240usize, 280usize);
    let size = (
        (pw * panels.len()) as u32 + 20 * panels.len() as u32 + 20,
        ph as u32 + 130,
    );
    super::write_atomically(path, |tmp| {
        draw_animation(
            tmp,
            title,
            (n1, n2),
            (s1, s2),
            times_s,
            panels,
            delay_ms,
            size,
            axes_caption,
        )
    })
}

/// Draw every frame into the GIF file `path`.
#[allow(clippy::too_many_arguments)]
fn draw_animation(
    path: &Path,
    title: &str,
    (n1, n2): (usize, usize),
    (s1, s2): (&[f64], &[f64]),
    times_s: &[f64],
    panels: &[AnimPanel],
    delay_ms: u32,
    size: (u32, u32),
    axes_caption: &str,
) -> Result<(), PlotError> {
    let (pw, ph) = (240usize, 280usize);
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
                .ok_or_else(|| PlotError::Draw("missing frame".into()))?;
            let spec = MapSpec {
                classes: None,
                markers: &[],
                missing: None,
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
            let sy = 60 + ph as i32 + 28;
            blit(&root, (x0, sy), (sw, sh), strip)?;
            // Its ticks.
            let (lo, hi) = panel.range;
            if hi > lo {
                let (ticks, step) = nice_ticks(lo, hi, 4);
                let fmt = TickFmt::new(step, lo.abs().max(hi.abs()));
                for v in ticks {
                    let px = axis_px(x0, sw, (v - lo) / (hi - lo));
                    line(&root, (px, sy + sh as i32), (px, sy + sh as i32 + 4), BLACK)?;
                    put_text(
                        &root,
                        &fmt.fmt(v),
                        (px, sy + sh as i32 + 14),
                        11,
                        BLACK,
                        Align::Center,
                        false,
                    )?;
                }
            }
        }
        put_text(
            &root,
            axes_caption,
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

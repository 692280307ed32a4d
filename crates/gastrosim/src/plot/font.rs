//! Text in the embedded DejaVu Sans font: registration with plotters, the font's metrics
//! (advance widths, side bearings, kerning: read with `ab_glyph`) and glyph-by-glyph
//! placement.
//!
//! plotters 0.3's ab_glyph renderer drops each glyph's left side bearing and truncates pen
//! positions, which makes words look unevenly spaced ("an gle"). Each glyph is therefore
//! placed from the font's own metrics and plotters draws one glyph at a time.

use super::{de, PlotError};
use ab_glyph::{Font, FontRef, GlyphId};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::OnceLock;

/// The embedded font (DejaVu Sans, see `assets/fonts/LICENSE-DejaVu.txt`).
const FONT: &[u8] = include_bytes!("../../../../assets/fonts/DejaVuSans.ttf");

/// Font family name under which [`FONT`] is registered with plotters.
const FAMILY: &str = "sans-serif";

/// Register the embedded font with plotters exactly once.
pub(crate) fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "embedded font DejaVuSans.ttf could not be parsed".to_string())
        })
        .clone()
        .map_err(PlotError::Draw)
}

/// Horizontal metrics of the embedded font.
pub(crate) struct FontMetrics {
    font: FontRef<'static>,
    /// ascender − descender in font units: plotters/ab_glyph scale a font so that this
    /// height equals the requested pixel size.
    height_units: f64,
    /// Cap height in font units: 0.73 em (DejaVu Sans' OS/2 table is of version 1, which
    /// carries no cap height).
    cap_units: f64,
}

impl FontMetrics {
    fn parse(d: &'static [u8]) -> Option<FontMetrics> {
        let font = FontRef::try_from_slice(d).ok()?;
        let height_units = font.height_unscaled() as f64;
        let upem = font.units_per_em()? as f64;
        if height_units <= 0.0 || upem <= 0.0 {
            return None;
        }
        Some(FontMetrics {
            font,
            height_units,
            cap_units: 0.73 * upem,
        })
    }

    /// The glyph of `c` (0, the missing glyph, when the font has none).
    pub(crate) fn glyph(&self, c: char) -> GlyphId {
        self.font.glyph_id(c)
    }

    /// (advance width, left side bearing) in font units.
    fn h_metrics(&self, g: GlyphId) -> (f64, f64) {
        (
            self.font.h_advance_unscaled(g) as f64,
            self.font.h_side_bearing_unscaled(g) as f64,
        )
    }

    /// Kerning adjustment between two glyphs, in font units.
    fn kern(&self, left: GlyphId, right: GlyphId) -> f64 {
        self.font.kern_unscaled(left, right) as f64
    }
}

/// Metrics of the embedded font (parsed once; `None` if unreadable).
pub(crate) fn metrics() -> Option<&'static FontMetrics> {
    static METRICS: OnceLock<Option<FontMetrics>> = OnceLock::new();
    METRICS.get_or_init(|| FontMetrics::parse(FONT)).as_ref()
}

/// Where a character sits: on the line, lowered (a subscript) or raised (a superscript).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Script {
    Line,
    Sub,
    Sup,
}

impl Script {
    /// Size of a script glyph relative to the line's.
    const SCALE: f64 = 0.7;

    /// Shift (px, positive down) of the glyph's baseline at font size `size`.
    fn drop(self, size: f64) -> f64 {
        match self {
            Script::Line => 0.0,
            Script::Sub => 0.22 * size,
            Script::Sup => -0.30 * size,
        }
    }
}

/// A combining mark (U+0300–U+036F: the dot of λ̇) belongs to the letter before it.
fn combining(c: char) -> bool {
    ('\u{300}'..='\u{36F}').contains(&c)
}

/// The characters of `text` with where they sit. `_x` and `^x` after a symbol of one letter
/// (`φ_l`, `T_c`, `λ̇_c`, `T^a_c`) or in brackets (`[Ca²⁺]_c`) lower or raise the run of
/// letters and digits `x`, and the
/// `_` or `^` is not drawn; anywhere else the text is drawn as written: an array name such as
/// `phi_l` or `Tcur_c` (a symbol of more than one letter), and everything inside `[…]`.
pub(crate) fn scripts(text: &str) -> Vec<(char, Script)> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::with_capacity(chars.len());
    let mut brackets = 0usize;
    // Letters of the current word on the line (scripts and combining marks not counted).
    let mut letters = 0usize;
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next_is_word = chars.get(i + 1).is_some_and(|n| n.is_alphanumeric());
        // A symbol of one letter, or one in brackets of its own ([Ca²⁺]_c).
        let symbol = letters == 1 || (i > 0 && chars[i - 1] == ']' && brackets == 0);
        if (c == '_' || c == '^') && brackets == 0 && symbol && next_is_word {
            let script = if c == '_' { Script::Sub } else { Script::Sup };
            i += 1;
            while i < chars.len() && (chars[i].is_alphanumeric() || combining(chars[i])) {
                out.push((chars[i], script));
                i += 1;
            }
            continue;
        }
        match c {
            '[' => brackets += 1,
            ']' => brackets = brackets.saturating_sub(1),
            _ => {}
        }
        if c.is_alphanumeric() {
            letters += 1;
        } else if !combining(c) {
            letters = 0;
        }
        out.push((c, Script::Line));
        i += 1;
    }
    out
}

/// One placed glyph: the character, where it sits, its pen position (px from the string
/// start) and its left side bearing rounded down to whole pixels.
struct Placed {
    ch: char,
    script: Script,
    pen: f64,
    lsb_px: i32,
}

/// The font size (px) of a script glyph at line size `size`: even, as `put_text` wants.
fn script_size(size: f64) -> f64 {
    ((size * Script::SCALE / 2.0).round() * 2.0).max(6.0)
}

/// Glyph positions and total advance width (px) of `text` at `size` px (subscripts and
/// superscripts of [`scripts`] at [`script_size`]).
fn layout(m: &FontMetrics, text: &str, size: f64) -> (Vec<Placed>, f64) {
    let mut pen = 0.0;
    let mut prev: Option<(GlyphId, Script)> = None;
    let mut out = Vec::with_capacity(text.len());
    for (ch, script) in scripts(text) {
        let px = if script == Script::Line {
            size
        } else {
            script_size(size)
        };
        let s = px / m.height_units;
        let g = m.glyph(ch);
        if let Some((p, ps)) = prev {
            if ps == script {
                pen += m.kern(p, g) * s;
            }
        }
        let (adv, lsb) = m.h_metrics(g);
        out.push(Placed {
            ch,
            script,
            pen,
            lsb_px: (lsb * s).floor() as i32,
        });
        pen += adv * s;
        prev = Some((g, script));
    }
    (out, pen)
}

/// Width of `text` in pixels at font size `size`.
pub(crate) fn text_width(text: &str, size: u32) -> f64 {
    match metrics() {
        Some(m) => layout(m, text, size as f64).1,
        None => 0.55 * size as f64 * text.chars().count() as f64,
    }
}

/// Horizontal alignment of a text relative to its anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Align {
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
pub(crate) fn put_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    at: (i32, i32),
    size: u32,
    colour: RGBColor,
    align: Align,
    vertical: bool,
) -> Result<(), PlotError> {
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
    // A script glyph: the smaller style, its top placed so that its baseline sits at the
    // line's baseline shifted by the script's drop.
    let small_px = script_size(sz);
    let small = text_style(small_px as u32, colour);
    let small = if vertical {
        small.transform(FontTransform::Rotate270)
    } else {
        small
    };
    let mut buf = [0u8; 4];
    for p in glyphs {
        if p.ch.is_whitespace() {
            continue;
        }
        let off = (start + p.pen).round() as i32 + p.lsb_px;
        // plotters puts a glyph's baseline ≈ size/2 below its anchor (as above): a smaller
        // glyph at the line's anchor would sit higher by half the size difference.
        let (style, down) = match p.script {
            Script::Line => (&base, 0.0),
            s => (&small, 0.5 * (sz - small_px) + s.drop(sz)),
        };
        let d = down.round() as i32;
        let pos = if vertical {
            (perp + d, at.1 - off)
        } else {
            (at.0 + off, perp + d)
        };
        let s: &str = p.ch.encode_utf8(&mut buf);
        area.draw(&Text::new(s.to_string(), pos, style.clone()))
            .map_err(de)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn marked(text: &str) -> String {
        scripts(text)
            .iter()
            .map(|(c, s)| match s {
                Script::Line => c.to_string(),
                Script::Sub => format!("<{c}>"),
                Script::Sup => format!("^{c}^"),
            })
            .collect()
    }

    #[test]
    fn one_letter_symbols_take_subscripts_and_names_stay_as_written() {
        assert_eq!(marked("φ_l [phi_l]"), "φ<l> [phi_l]");
        assert_eq!(
            marked("Total force T_c (per reference length)"),
            "Total force T<c> (per reference length)"
        );
        assert_eq!(
            marked("Active force T^a_c (circular layer)"),
            "Active force T^a^<c> (circular layer)"
        );
        assert_eq!(
            marked("Viscous part k λ\u{307}_c of T_c"),
            "Viscous part k λ\u{307}<c> of T<c>"
        );
        assert_eq!(
            marked("Tcur_c lambda_c [Ta_c] Ca²⁺ a_"),
            "Tcur_c lambda_c [Ta_c] Ca²⁺ a_"
        );
        assert_eq!(marked("[Ca²⁺]_c (µM)"), "[Ca²⁺]<c> (µM)");
        // A script is smaller and lowered or raised, so the text is narrower.
        let m = metrics().unwrap();
        let (g, w) = layout(m, "T_c", 16.0);
        assert_eq!(g.len(), 2);
        assert_eq!((g[0].script, g[1].script), (Script::Line, Script::Sub));
        assert!(w - g[1].pen < 0.8 * text_width("c", 16), "{w}");
        assert!(Script::Sub.drop(16.0) > 0.0 && Script::Sup.drop(16.0) < 0.0);
    }

    #[test]
    fn a_subscript_is_drawn_below_the_line() {
        // The ink of "c" in "T_c" reaches lower than that of "Tc".
        let lowest = |text: &str| {
            let mut buf = vec![255u8; 80 * 40 * 3];
            {
                let area = BitMapBackend::with_buffer(&mut buf, (80, 40)).into_drawing_area();
                ensure_font().unwrap();
                put_text(&area, text, (10, 20), 20, BLACK, Align::Left, false).unwrap();
            }
            (0..40)
                .rev()
                .find(|&y| (0..80).any(|x| buf[(y * 80 + x) * 3] < 128))
                .unwrap()
        };
        assert!(
            lowest("T_c") > lowest("Tc") + 2,
            "{} {}",
            lowest("T_c"),
            lowest("Tc")
        );
    }

    #[test]
    fn font_metrics_match_plotters() {
        ensure_font().unwrap();
        let m = metrics().expect("embedded font tables readable");
        assert_ne!(m.glyph('A'), GlyphId(0));
        assert_ne!(m.glyph('µ'), GlyphId(0));
        assert_eq!(m.glyph('\u{10FFFF}'), GlyphId(0));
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
            "Tcur_c (mN/cm)",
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
}

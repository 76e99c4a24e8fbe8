//! Line charts rendered to SVG and PNG with no system dependencies.
//!
//! A [`Chart`] is first laid out into a small display list (rectangles, 2 px polylines, dots
//! and text), and both back ends draw that same list: [`Chart::to_svg`] writes it as a
//! hand-written SVG document (text as `<text>` elements), and [`Chart::to_png`] rasterises it
//! in software with an embedded 5x7 bitmap font drawn at scale 2, so the figures come out the
//! same on a machine with no fonts installed.
//!
//! Layout: the title (wrapped if long) on top, the plot frame with "nice" 1-2-5 ticks and
//! light grid lines, the x label below and the y label rotated on the left, and the legend to
//! the right of the frame. Series lines and reference lines are clipped to the frame; NaN and
//! infinite points break a line; isolated points are drawn as dots.

use std::fmt::Write as _;

/// Width of the rendered image in pixels.
pub const WIDTH: u32 = 720;
/// Height of the rendered image in pixels.
pub const HEIGHT: u32 = 440;

/// One line of a chart.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend text; a series with an empty label is drawn but left out of the legend.
    pub label: String,
    /// (x, y) points in drawing order; points with a NaN or infinite coordinate are skipped
    /// and break the line.
    pub points: Vec<(f64, f64)>,
    /// Optional dashed style for reference lines.
    pub dashed: bool,
}

impl Series {
    /// A solid series.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
            dashed: false,
        }
    }

    /// A dashed series.
    pub fn dashed(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
            dashed: true,
        }
    }
}

/// A line chart.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed y range, or None to fit the data (with a little margin).
    pub y_range: Option<(f64, f64)>,
    /// Horizontal reference lines (value, label), drawn dashed, e.g. the exact Nash value.
    pub reference_lines: Vec<(f64, String)>,
}

impl Chart {
    /// An empty chart with the given title and axis labels.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Chart::default()
        }
    }

    /// The chart as a standalone SVG document (720 x 440 px).
    pub fn to_svg(&self) -> String {
        render_svg(&self.scene())
    }

    /// The chart as PNG bytes (same layout as the SVG, 720 x 440 px, 8-bit RGB).
    pub fn to_png(&self) -> Vec<u8> {
        render_png(&self.scene())
    }

    fn scene(&self) -> Scene {
        build_scene(self, WIDTH as i32, HEIGHT as i32)
    }
}

// ---------------------------------------------------------------------------------------------
// Colours

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Rgb(u8, u8, u8);

impl Rgb {
    fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

const BACKGROUND: Rgb = Rgb(255, 255, 255);
const INK: Rgb = Rgb(0, 0, 0);
const GRID: Rgb = Rgb(232, 232, 232);
const REFERENCE: Rgb = Rgb(90, 90, 90);

/// The Okabe-Ito colour-blind-friendly palette, ordered so that the first colours contrast
/// best on white (yellow last).
const PALETTE: [Rgb; 8] = [
    Rgb(0x00, 0x72, 0xB2), // blue
    Rgb(0xD5, 0x5E, 0x00), // vermillion
    Rgb(0x00, 0x9E, 0x73), // bluish green
    Rgb(0xCC, 0x79, 0xA7), // reddish purple
    Rgb(0xE6, 0x9F, 0x00), // orange
    Rgb(0x56, 0xB4, 0xE9), // sky blue
    Rgb(0x00, 0x00, 0x00), // black
    Rgb(0xF0, 0xE4, 0x42), // yellow
];

fn series_color(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}

// ---------------------------------------------------------------------------------------------
// Text metrics (shared by both back ends)

/// Integer scale of the 5x7 bitmap font.
const SCALE: i32 = 2;
/// Horizontal advance of one character in pixels (glyph 5 columns + 1 gap, scaled).
const ADVANCE: i32 = 6 * SCALE;
/// Height of a glyph in pixels.
const TEXT_H: i32 = 7 * SCALE;
/// SVG font size matching the bitmap font: a monospace font advances about 0.6 em.
const SVG_FONT_SIZE: i32 = 10 * SCALE;

fn text_width(s: &str) -> i32 {
    let n = s.chars().count() as i32;
    if n == 0 { 0 } else { n * ADVANCE - SCALE }
}

/// Greedy word wrap to at most `max_chars` characters a line and `max_lines` lines (the last
/// line is cut with ".." when the text does not fit).
fn wrap(text: &str, max_chars: usize, max_lines: usize) -> Vec<String> {
    let max_chars = max_chars.max(3);
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let cur_len = cur.chars().count();
            let need = if cur_len == 0 {
                word.len()
            } else {
                cur_len + 1 + word.len()
            };
            if need <= max_chars {
                if cur_len > 0 {
                    cur.push(' ');
                }
                cur.extend(word.iter());
                break;
            }
            if cur_len > 0 {
                lines.push(std::mem::take(&mut cur));
                continue;
            }
            // A single word longer than a line: hard break.
            let rest = word.split_off(max_chars);
            lines.push(word.iter().collect());
            word = rest;
            if word.is_empty() {
                break;
            }
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    if lines.len() > max_lines {
        lines.truncate(max_lines);
        let last = lines.last_mut().expect("max_lines >= 1");
        let mut chars: Vec<char> = last.chars().collect();
        chars.truncate(max_chars - 2);
        *last = chars.into_iter().collect::<String>() + "..";
    }
    lines
}

// ---------------------------------------------------------------------------------------------
// Ticks

/// The smallest 1-2-5 step that is at least `raw`.
fn nice_step_at_least(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * mag >= raw * (1.0 - 1e-9) {
            return m * mag;
        }
    }
    10.0 * mag
}

/// The 1-2-5 step nearest to `raw` (by ratio).
fn nice_step_near(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .min_by(|a, b| (a / raw).ln().abs().total_cmp(&(b / raw).ln().abs()))
        .expect("non-empty")
}

/// The next step in the 1-2-5 sequence after `step`.
fn next_step(step: f64) -> f64 {
    nice_step_at_least(step * 1.5)
}

/// Multiples of `step` within [min, max].
fn ticks_in(min: f64, max: f64, step: f64) -> Vec<f64> {
    let k0 = (min / step - 1e-9).ceil();
    let k1 = (max / step + 1e-9).floor();
    if !(k0.is_finite() && k1.is_finite()) || k1 < k0 || k1 - k0 > 1000.0 {
        return Vec::new();
    }
    (k0 as i64..=k1 as i64)
        .map(|k| {
            let v = k as f64 * step;
            if v.abs() < step * 1e-9 { 0.0 } else { v }
        })
        .collect()
}

/// Number of decimals needed to show multiples of `step` (a 1-2-5 step).
fn decimals_for(step: f64) -> usize {
    let e = (step.log10() + 1e-9).floor();
    if !e.is_finite() || e >= 0.0 {
        0
    } else {
        (-e as usize).min(15)
    }
}

/// `v` with `dec` decimals, trailing zeros dropped, and no "-0".
fn fixed(v: f64, dec: usize) -> String {
    let mut s = format!("{v:.dec$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s.chars().all(|c| c == '-' || c == '0') {
        s = "0".to_string();
    }
    s
}

/// A tick label for value `v` on an axis with tick spacing `step`: plain decimals
/// ("0.25", "-4", "6.5"), "k"/"M" suffixes for large round values ("200k", "1.5M"), and
/// scientific notation ("2e9", "5e-7") for the extremes.
fn format_tick(v: f64, step: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !v.is_finite() {
        return if v.is_finite() {
            "0".to_string()
        } else {
            format!("{v}")
        };
    }
    if a >= 1e9 || step < 1e-5 {
        let e = a.log10().floor();
        let p = 10f64.powf(e);
        return format!(
            "{}e{}",
            fixed(v / p, decimals_for(step / p).min(6)),
            e as i64
        );
    }
    if step >= 100.0 && a >= 1e3 {
        let (d, suffix) = if a >= 1e6 { (1e6, "M") } else { (1e3, "k") };
        return fixed(v / d, decimals_for(step / d)) + suffix;
    }
    fixed(v, decimals_for(step))
}

struct Axis {
    min: f64,
    max: f64,
    ticks: Vec<(f64, String)>,
}

/// Ticks for [min, max] over `length_px` pixels, starting near `target_px` pixels apart and
/// widening the step until `fits(spacing_px, labels)` holds.
fn plan_axis(
    min: f64,
    max: f64,
    length_px: f64,
    target_px: f64,
    fits: impl Fn(f64, &[(f64, String)]) -> bool,
) -> Axis {
    let span = max - min;
    let target = (length_px / target_px).floor().max(2.0);
    let mut step = nice_step_near(span / target);
    let mut ticks = Vec::new();
    for _ in 0..30 {
        ticks = ticks_in(min, max, step)
            .into_iter()
            .map(|v| (v, format_tick(v, step)))
            .collect();
        let spacing = step / span * length_px;
        if ticks.len() <= 2 || fits(spacing, &ticks) {
            break;
        }
        step = next_step(step);
    }
    Axis { min, max, ticks }
}

/// A usable (min, max) from data bounds: widened when degenerate, (0, 1) when there is no
/// finite data.
fn usable_range(lo: f64, hi: f64, margin: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if !span.is_finite() {
        return (lo.max(-f64::MAX / 4.0), hi.min(f64::MAX / 4.0));
    }
    if span <= hi.abs().max(lo.abs()) * 1e-12 || span == 0.0 {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - pad, hi + pad);
    }
    (lo - span * margin, hi + span * margin)
}

// ---------------------------------------------------------------------------------------------
// Display list

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Anchor {
    Start,
    Middle,
    End,
}

#[derive(Clone, Debug)]
enum Prim {
    /// A filled axis-aligned rectangle of whole pixels.
    Rect {
        x: i32,
        y: i32,
        w: i32,
        h: i32,
        color: Rgb,
    },
    /// A 2 px polyline, solid or dashed (on, off) in pixels; `clip` restricts it to the plot
    /// frame.
    Line {
        pts: Vec<(f64, f64)>,
        color: Rgb,
        dash: Option<(f64, f64)>,
        clip: bool,
    },
    /// A filled dot of radius 3 px (an isolated data point).
    Dot {
        x: f64,
        y: f64,
        color: Rgb,
        clip: bool,
    },
    /// Text whose glyph box has its top at `y` (horizontal) or its left at `x` (vertical,
    /// reading bottom to top, anchored along y).
    Text {
        x: i32,
        y: i32,
        text: String,
        anchor: Anchor,
        color: Rgb,
        vertical: bool,
    },
}

/// The plot area: data maps onto [x0, x1] x [y0, y1]; the frame is the 1 px border just
/// outside it, and clipped lines may cover the frame but nothing beyond.
#[derive(Clone, Copy, Debug)]
struct Frame {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Frame {
    /// Pixels lines may touch: [x0 - 1, x1 + 1) x [y0 - 1, y1 + 1).
    fn clip_pixels(&self) -> (i32, i32, i32, i32) {
        (self.x0 - 1, self.y0 - 1, self.x1 + 1, self.y1 + 1)
    }
}

struct Scene {
    width: i32,
    height: i32,
    frame: Frame,
    prims: Vec<Prim>,
}

/// Dash pattern (on, off) in pixels of dashed series.
const DASH: (f64, f64) = (7.0, 5.0);
/// Dash patterns of successive reference lines (all grey).
const REFERENCE_DASHES: [(f64, f64); 4] = [(7.0, 5.0), (2.0, 4.0), (14.0, 4.0), (4.0, 2.0)];

/// One legend row: the (wrapped) label in the line's colour and a swatch of the line.
struct LegendEntry {
    lines: Vec<String>,
    color: Rgb,
    dash: Option<(f64, f64)>,
}
const TICK_LEN: i32 = 5;
const LEGEND_SWATCH: i32 = 24;
const LEGEND_MAX_CHARS: usize = 16;
const LEGEND_LINE_H: i32 = 18;

fn finite_point(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

fn build_scene(chart: &Chart, width: i32, height: i32) -> Scene {
    let mut prims = Vec::new();
    prims.push(Prim::Rect {
        x: 0,
        y: 0,
        w: width,
        h: height,
        color: BACKGROUND,
    });

    // --- data ranges
    let (mut xlo, mut xhi, mut ylo, mut yhi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in &chart.series {
        for p in s.points.iter().filter(|p| finite_point(p)) {
            xlo = xlo.min(p.0);
            xhi = xhi.max(p.0);
            ylo = ylo.min(p.1);
            yhi = yhi.max(p.1);
        }
    }
    for (v, _) in &chart.reference_lines {
        if v.is_finite() {
            ylo = ylo.min(*v);
            yhi = yhi.max(*v);
        }
    }
    let (xmin, xmax) = usable_range(xlo, xhi, 0.0);
    let (ymin, ymax) = match chart.y_range {
        Some((a, b)) if a.is_finite() && b.is_finite() && a != b => (a.min(b), a.max(b)),
        _ => usable_range(ylo, yhi, 0.05),
    };

    // --- title
    let title_lines = wrap(&chart.title, ((width - 20) / ADVANCE) as usize, 3);
    let mut y = 10;
    for line in &title_lines {
        prims.push(Prim::Text {
            x: width / 2,
            y,
            text: line.clone(),
            anchor: Anchor::Middle,
            color: INK,
            vertical: false,
        });
        y += TEXT_H + 6;
    }
    let top = if title_lines.is_empty() { 16 } else { y + 12 };

    // --- legend (to the right of the frame)
    // Reference lines that fall inside the y range, each with its own dash pattern.
    let references: Vec<(f64, &str, (f64, f64))> = chart
        .reference_lines
        .iter()
        .filter(|(v, _)| v.is_finite() && *v >= ymin && *v <= ymax)
        .enumerate()
        .map(|(k, (v, label))| {
            (
                *v,
                label.trim(),
                REFERENCE_DASHES[k % REFERENCE_DASHES.len()],
            )
        })
        .collect();
    let mut legend: Vec<LegendEntry> = chart
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.label.trim().is_empty())
        .map(|(i, s)| LegendEntry {
            lines: wrap(&s.label, LEGEND_MAX_CHARS, 3),
            color: series_color(i),
            dash: s.dashed.then_some(DASH),
        })
        .collect();
    legend.extend(
        references
            .iter()
            .filter(|r| !r.1.is_empty())
            .map(|&(_, label, dash)| LegendEntry {
                lines: wrap(label, LEGEND_MAX_CHARS, 3),
                color: REFERENCE,
                dash: Some(dash),
            }),
    );
    // How many entries fit above the bottom of the image; the rest become "+N more".
    let legend_top = top + 2;
    let mut legend_shown = 0;
    let mut ly = legend_top;
    for (k, entry) in legend.iter().enumerate() {
        let need = entry.lines.len() as i32 * LEGEND_LINE_H;
        let more_after = if k + 1 < legend.len() {
            LEGEND_LINE_H
        } else {
            0
        };
        if ly + need + more_after > height - 4 {
            break;
        }
        ly += need + 8;
        legend_shown += 1;
    }
    let legend_more =
        (legend_shown < legend.len()).then(|| format!("+{} more", legend.len() - legend_shown));
    let legend_text_w = legend[..legend_shown]
        .iter()
        .flat_map(|e| e.lines.iter().map(|l| text_width(l)))
        .chain(legend_more.iter().map(|t| text_width(t)))
        .max()
        .unwrap_or(0);
    let legend_w = if legend.is_empty() {
        0
    } else {
        14 + LEGEND_SWATCH + 8 + legend_text_w + 10
    };

    // --- vertical layout
    let tick_label_top = TICK_LEN + 5;
    let x_label_h = if chart.x_label.trim().is_empty() {
        0
    } else {
        10 + TEXT_H
    };
    let bottom = 1 + tick_label_top + TEXT_H + x_label_h + 10;
    let y0 = top;
    let y1 = (height - bottom).max(y0 + 20);

    // --- y axis
    let yaxis = plan_axis(ymin, ymax, (y1 - y0) as f64, 45.0, |spacing, _| {
        spacing >= (TEXT_H + 10) as f64
    });
    let y_label_w = if chart.y_label.trim().is_empty() {
        0
    } else {
        TEXT_H + 10
    };
    let y_tick_w = yaxis
        .ticks
        .iter()
        .map(|(_, s)| text_width(s))
        .max()
        .unwrap_or(0);
    let x0 = 8 + y_label_w + y_tick_w + 5 + TICK_LEN + 1;

    // --- x axis (the right margin must also hold half of the last tick label)
    let mut right = legend_w.max(24);
    let mut attempt = 0;
    let xaxis = loop {
        let x1 = (width - right).max(x0 + 20);
        let len = (x1 - x0) as f64;
        let axis = plan_axis(xmin, xmax, len, 100.0, |spacing, ticks| {
            let widest = ticks.iter().map(|(_, s)| text_width(s)).max().unwrap_or(0);
            spacing >= (widest + 16) as f64
        });
        let overhang = axis
            .ticks
            .last()
            .map(|(v, s)| {
                let px = x0 as f64 + (v - xmin) / (xmax - xmin) * len;
                px as i32 + text_width(s) / 2 + 6 - x1
            })
            .unwrap_or(0);
        attempt += 1;
        if overhang <= 0 || legend_w > 0 || attempt == 3 {
            break axis;
        }
        right += overhang;
    };
    let x1 = (width - right).max(x0 + 20);
    let frame = Frame { x0, y0, x1, y1 };

    let map_x = |v: f64| x0 as f64 + (v - xaxis.min) / (xaxis.max - xaxis.min) * (x1 - x0) as f64;
    let map_y = |v: f64| y1 as f64 - (v - yaxis.min) / (yaxis.max - yaxis.min) * (y1 - y0) as f64;

    // --- grid lines
    for (v, _) in &xaxis.ticks {
        let col = map_x(*v).floor() as i32;
        if col > x0 && col < x1 - 1 {
            prims.push(Prim::Rect {
                x: col,
                y: y0,
                w: 1,
                h: y1 - y0,
                color: GRID,
            });
        }
    }
    for (v, _) in &yaxis.ticks {
        let row = map_y(*v).floor() as i32;
        if row > y0 && row < y1 - 1 {
            prims.push(Prim::Rect {
                x: x0,
                y: row,
                w: x1 - x0,
                h: 1,
                color: GRID,
            });
        }
    }

    // --- frame
    let (fw, fh) = (x1 - x0 + 2, y1 - y0 + 2);
    for (x, y, w, h) in [
        (x0 - 1, y0 - 1, fw, 1),
        (x0 - 1, y1, fw, 1),
        (x0 - 1, y0 - 1, 1, fh),
        (x1, y0 - 1, 1, fh),
    ] {
        prims.push(Prim::Rect {
            x,
            y,
            w,
            h,
            color: INK,
        });
    }

    // --- ticks and tick labels
    for (v, label) in &xaxis.ticks {
        let col = (map_x(*v).floor() as i32).clamp(x0 - 1, x1);
        prims.push(Prim::Rect {
            x: col,
            y: y1 + 1,
            w: 1,
            h: TICK_LEN,
            color: INK,
        });
        prims.push(Prim::Text {
            x: col,
            y: y1 + 1 + tick_label_top,
            text: label.clone(),
            anchor: Anchor::Middle,
            color: INK,
            vertical: false,
        });
    }
    for (v, label) in &yaxis.ticks {
        let row = (map_y(*v).floor() as i32).clamp(y0 - 1, y1);
        prims.push(Prim::Rect {
            x: x0 - 1 - TICK_LEN,
            y: row,
            w: TICK_LEN,
            h: 1,
            color: INK,
        });
        prims.push(Prim::Text {
            x: x0 - 1 - TICK_LEN - 5,
            y: row - TEXT_H / 2,
            text: label.clone(),
            anchor: Anchor::End,
            color: INK,
            vertical: false,
        });
    }

    // --- axis labels
    if !chart.x_label.trim().is_empty() {
        prims.push(Prim::Text {
            x: (x0 + x1) / 2,
            y: y1 + 1 + tick_label_top + TEXT_H + 10,
            text: chart.x_label.trim().to_string(),
            anchor: Anchor::Middle,
            color: INK,
            vertical: false,
        });
    }
    if !chart.y_label.trim().is_empty() {
        prims.push(Prim::Text {
            x: 8,
            y: (y0 + y1) / 2,
            text: chart.y_label.trim().to_string(),
            anchor: Anchor::Middle,
            color: INK,
            vertical: true,
        });
    }

    // --- reference lines (dashed, named in the legend)
    let (cx0, cy0, cx1, cy1) = (x0 as f64, y0 as f64, x1 as f64, y1 as f64);
    for &(v, _, dash) in &references {
        let py = map_y(v).round().clamp(cy0, cy1);
        prims.push(Prim::Line {
            pts: vec![(cx0, py), (cx1, py)],
            color: REFERENCE,
            dash: Some(dash),
            clip: true,
        });
    }

    // --- series
    let clip = (cx0, cy0, cx1, cy1);
    for (i, s) in chart.series.iter().enumerate() {
        let color = series_color(i);
        let mut run: Vec<(f64, f64)> = Vec::new();
        let flush = |run: &mut Vec<(f64, f64)>, prims: &mut Vec<Prim>| {
            emit_run(run, clip, color, s.dashed.then_some(DASH), prims);
            run.clear();
        };
        for p in &s.points {
            let q = (map_x(p.0), map_y(p.1));
            if finite_point(p) && finite_point(&q) {
                // Far-away points only matter for direction; keep coordinates tame.
                let q = (q.0.clamp(-1e9, 1e9), q.1.clamp(-1e9, 1e9));
                run.push(q);
            } else {
                flush(&mut run, &mut prims);
            }
        }
        flush(&mut run, &mut prims);
    }

    // --- legend
    if !legend.is_empty() {
        let lx = x1 + 1 + 14;
        let mut ly = legend_top;
        for entry in &legend[..legend_shown] {
            let mid = (ly + TEXT_H / 2) as f64;
            prims.push(Prim::Line {
                pts: vec![(lx as f64, mid), ((lx + LEGEND_SWATCH) as f64, mid)],
                color: entry.color,
                dash: entry.dash,
                clip: false,
            });
            for line in &entry.lines {
                prims.push(Prim::Text {
                    x: lx + LEGEND_SWATCH + 8,
                    y: ly,
                    text: line.clone(),
                    anchor: Anchor::Start,
                    color: INK,
                    vertical: false,
                });
                ly += LEGEND_LINE_H;
            }
            ly += 8;
        }
        if let Some(text) = legend_more {
            prims.push(Prim::Text {
                x: lx + LEGEND_SWATCH + 8,
                y: ly,
                text,
                anchor: Anchor::Start,
                color: INK,
                vertical: false,
            });
        }
    }

    Scene {
        width,
        height,
        frame,
        prims,
    }
}

/// Emits one unbroken run of pixel-space points, clipped to `clip`: polylines for the
/// visible pieces, or a dot for an isolated point inside the frame. Points closer than half a
/// pixel to the previous kept point are dropped (invisible at this resolution).
fn emit_run(
    run: &[(f64, f64)],
    clip: (f64, f64, f64, f64),
    color: Rgb,
    dash: Option<(f64, f64)>,
    prims: &mut Vec<Prim>,
) {
    let inside = |p: (f64, f64)| p.0 >= clip.0 && p.0 <= clip.2 && p.1 >= clip.1 && p.1 <= clip.3;
    if run.is_empty() {
        return;
    }
    if run.len() == 1 || run.iter().all(|p| *p == run[0]) {
        if inside(run[0]) {
            prims.push(Prim::Dot {
                x: run[0].0,
                y: run[0].1,
                color,
                clip: true,
            });
        }
        return;
    }
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let push = |cur: &mut Vec<(f64, f64)>, p: (f64, f64)| match cur.last() {
        Some(l) if (l.0 - p.0).hypot(l.1 - p.1) < 0.5 => {}
        _ => cur.push(p),
    };
    for w in run.windows(2) {
        match clip_segment(w[0], w[1], clip) {
            Some((a, b, b_clipped)) => {
                if cur.is_empty() {
                    cur.push(a);
                } else {
                    push(&mut cur, a);
                }
                push(&mut cur, b);
                if b_clipped {
                    // Keep the exact exit point so the line reaches the frame.
                    if cur.last() != Some(&b) {
                        cur.push(b);
                    }
                    finish_line(&mut cur, color, dash, prims);
                }
            }
            None => finish_line(&mut cur, color, dash, prims),
        }
    }
    // The last point is kept exactly.
    if let (Some(&last), Some(end)) = (run.last(), cur.last().copied())
        && inside(last)
        && end != last
    {
        cur.push(last);
    }
    finish_line(&mut cur, color, dash, prims);
}

fn finish_line(
    cur: &mut Vec<(f64, f64)>,
    color: Rgb,
    dash: Option<(f64, f64)>,
    prims: &mut Vec<Prim>,
) {
    if cur.len() >= 2 {
        prims.push(Prim::Line {
            pts: std::mem::take(cur),
            color,
            dash,
            clip: true,
        });
    }
    cur.clear();
}

type Point = (f64, f64);

/// Liang-Barsky clipping of segment a-b to the rectangle (x0, y0, x1, y1). Returns the
/// visible part and whether its end was cut.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<(Point, Point, bool)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1), t1 < 1.0))
}

// ---------------------------------------------------------------------------------------------
// SVG back end

/// `s` escaped for XML text and attributes; characters XML 1.0 forbids are dropped.
fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(' '),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => {}
            c => out.push(c),
        }
    }
    out
}

/// A coordinate with at most two decimals.
fn num(v: f64) -> String {
    fixed(v, 2)
}

fn render_svg(scene: &Scene) -> String {
    let mut out = String::new();
    let (w, h) = (scene.width, scene.height);
    let f = scene.frame;
    let (cx, cy, cx1, cy1) = f.clip_pixels();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans Mono, Menlo, Consolas, monospace" font-size="{SVG_FONT_SIZE}">"#
    );
    let _ = writeln!(
        out,
        r#"<defs><clipPath id="plot-area"><rect x="{cx}" y="{cy}" width="{}" height="{}"/></clipPath></defs>"#,
        cx1 - cx,
        cy1 - cy
    );
    for prim in &scene.prims {
        match prim {
            Prim::Rect { x, y, w, h, color } => {
                let _ = writeln!(
                    out,
                    r#"<rect x="{x}" y="{y}" width="{w}" height="{h}" fill="{}"/>"#,
                    color.hex()
                );
            }
            Prim::Line {
                pts,
                color,
                dash,
                clip,
            } => {
                let points: Vec<String> = pts
                    .iter()
                    .map(|p| format!("{},{}", num(p.0), num(p.1)))
                    .collect();
                let _ = write!(
                    out,
                    r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2" stroke-linejoin="round""#,
                    points.join(" "),
                    color.hex()
                );
                if let Some((on, off)) = dash {
                    let _ = write!(out, r#" stroke-dasharray="{on} {off}""#);
                } else {
                    out.push_str(r#" stroke-linecap="round""#);
                }
                if *clip {
                    out.push_str(r#" clip-path="url(#plot-area)""#);
                }
                out.push_str("/>\n");
            }
            Prim::Dot { x, y, color, clip } => {
                let _ = write!(
                    out,
                    r#"<circle cx="{}" cy="{}" r="3" fill="{}""#,
                    num(*x),
                    num(*y),
                    color.hex()
                );
                if *clip {
                    out.push_str(r#" clip-path="url(#plot-area)""#);
                }
                out.push_str("/>\n");
            }
            Prim::Text {
                x,
                y,
                text,
                anchor,
                color,
                vertical,
            } => {
                let anchor = match anchor {
                    Anchor::Start => "start",
                    Anchor::Middle => "middle",
                    Anchor::End => "end",
                };
                // The bitmap glyph box is TEXT_H tall; put the SVG baseline at its bottom.
                let fill = color.hex();
                let text = xml_escape(text);
                if *vertical {
                    let bx = x + TEXT_H;
                    let _ = writeln!(
                        out,
                        r#"<text x="{bx}" y="{y}" text-anchor="{anchor}" fill="{fill}" transform="rotate(-90 {bx} {y})">{text}</text>"#
                    );
                } else {
                    let by = y + TEXT_H;
                    let _ = writeln!(
                        out,
                        r#"<text x="{x}" y="{by}" text-anchor="{anchor}" fill="{fill}">{text}</text>"#
                    );
                }
            }
        }
    }
    out.push_str("</svg>\n");
    out
}

// ---------------------------------------------------------------------------------------------
// PNG back end

struct Canvas {
    w: i32,
    h: i32,
    rgb: Vec<u8>,
}

/// Pixel bounds [x0, x1) x [y0, y1).
type PixelClip = (i32, i32, i32, i32);

impl Canvas {
    fn new(w: i32, h: i32) -> Self {
        Canvas {
            w,
            h,
            rgb: vec![255; (w * h * 3) as usize],
        }
    }

    fn full(&self) -> PixelClip {
        (0, 0, self.w, self.h)
    }

    fn set(&mut self, x: i32, y: i32, c: Rgb) {
        if x >= 0 && y >= 0 && x < self.w && y < self.h {
            let i = ((y * self.w + x) * 3) as usize;
            self.rgb[i..i + 3].copy_from_slice(&[c.0, c.1, c.2]);
        }
    }

    fn fill_rect(&mut self, x: i32, y: i32, w: i32, h: i32, c: Rgb) {
        for yy in y.max(0)..(y + h).min(self.h) {
            for xx in x.max(0)..(x + w).min(self.w) {
                self.set(xx, yy, c);
            }
        }
    }

    /// A 2 px wide polyline: every pixel whose centre lies within 1 px of a segment (points
    /// snapped to pixel corners so horizontal and vertical lines are exactly 2 px wide).
    fn polyline(&mut self, pts: &[(f64, f64)], c: Rgb, dash: Option<(f64, f64)>, clip: PixelClip) {
        let clip = intersect(clip, self.full());
        let pts: Vec<(f64, f64)> = pts.iter().map(|p| (p.0.round(), p.1.round())).collect();
        let r = 1.0;
        let mut travelled = 0.0;
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let len = len2.sqrt();
            let bx0 = ((a.0.min(b.0) - r).floor() as i32).max(clip.0);
            let bx1 = ((a.0.max(b.0) + r).ceil() as i32).min(clip.2);
            let by0 = ((a.1.min(b.1) - r).floor() as i32).max(clip.1);
            let by1 = ((a.1.max(b.1) + r).ceil() as i32).min(clip.3);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                    let t = if len2 > 0.0 {
                        (((px - a.0) * dx + (py - a.1) * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let (qx, qy) = (a.0 + t * dx - px, a.1 + t * dy - py);
                    if qx * qx + qy * qy > r * r {
                        continue;
                    }
                    if let Some((on, off)) = dash
                        && (travelled + t * len) % (on + off) >= on
                    {
                        continue;
                    }
                    self.set(x, y, c);
                }
            }
            travelled += len;
        }
    }

    fn dot(&mut self, cx: f64, cy: f64, radius: f64, c: Rgb, clip: PixelClip) {
        let clip = intersect(clip, self.full());
        let x0 = ((cx - radius).floor() as i32).max(clip.0);
        let x1 = ((cx + radius).ceil() as i32).min(clip.2);
        let y0 = ((cy - radius).floor() as i32).max(clip.1);
        let y1 = ((cy + radius).ceil() as i32).min(clip.3);
        for y in y0..y1 {
            for x in x0..x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= radius * radius {
                    self.set(x, y, c);
                }
            }
        }
    }

    fn text(&mut self, x: i32, y: i32, text: &str, anchor: Anchor, c: Rgb, vertical: bool) {
        let w = text_width(text);
        let start = match anchor {
            Anchor::Start => 0,
            Anchor::Middle => -w / 2,
            Anchor::End => -w,
        };
        for (k, ch) in text.chars().enumerate() {
            let glyph = glyph(ch);
            let u0 = start + k as i32 * ADVANCE;
            for (col, bits) in glyph.iter().enumerate() {
                for row in 0..8 {
                    if bits >> row & 1 == 0 {
                        continue;
                    }
                    for sy in 0..SCALE {
                        for sx in 0..SCALE {
                            // (u, v): position along and across the text.
                            let u = u0 + col as i32 * SCALE + sx;
                            let v = row * SCALE + sy;
                            if vertical {
                                self.set(x + v, y - u - 1, c);
                            } else {
                                self.set(x + u, y + v, c);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn intersect(a: PixelClip, b: PixelClip) -> PixelClip {
    (a.0.max(b.0), a.1.max(b.1), a.2.min(b.2), a.3.min(b.3))
}

fn render_png(scene: &Scene) -> Vec<u8> {
    let mut canvas = Canvas::new(scene.width, scene.height);
    let plot_clip = scene.frame.clip_pixels();
    let full = canvas.full();
    for prim in &scene.prims {
        match prim {
            Prim::Rect { x, y, w, h, color } => canvas.fill_rect(*x, *y, *w, *h, *color),
            Prim::Line {
                pts,
                color,
                dash,
                clip,
            } => canvas.polyline(pts, *color, *dash, if *clip { plot_clip } else { full }),
            Prim::Dot { x, y, color, clip } => {
                canvas.dot(*x, *y, 3.0, *color, if *clip { plot_clip } else { full })
            }
            Prim::Text {
                x,
                y,
                text,
                anchor,
                color,
                vertical,
            } => canvas.text(*x, *y, text, *anchor, *color, *vertical),
        }
    }
    encode_png(canvas.w as u32, canvas.h as u32, &canvas.rgb)
}

fn encode_png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .expect("writing a PNG header to memory cannot fail");
        writer
            .write_image_data(rgb)
            .expect("the buffer holds exactly w * h RGB pixels");
        writer
            .finish()
            .expect("finishing a PNG in memory cannot fail");
    }
    bytes
}

// ---------------------------------------------------------------------------------------------
// 5x7 bitmap font for ASCII 0x20..=0x7E: five columns per glyph, bit 0 is the top row, and
// bit 7 an extra row below the baseline for the descenders of g, j, p, q and y.

fn glyph(c: char) -> &'static [u8; 5] {
    let i = c as u32;
    if (0x20..=0x7E).contains(&i) {
        &FONT[(i - 0x20) as usize]
    } else {
        &FONT[('?' as u32 - 0x20) as usize]
    }
}

#[rustfmt::skip]
const FONT: [[u8; 5]; 95] = [
    [0x00, 0x00, 0x00, 0x00, 0x00], // ' '
    [0x00, 0x00, 0x5F, 0x00, 0x00], // !
    [0x00, 0x07, 0x00, 0x07, 0x00], // "
    [0x14, 0x7F, 0x14, 0x7F, 0x14], // #
    [0x24, 0x2A, 0x7F, 0x2A, 0x12], // $
    [0x23, 0x13, 0x08, 0x64, 0x62], // %
    [0x36, 0x49, 0x55, 0x22, 0x50], // &
    [0x00, 0x05, 0x03, 0x00, 0x00], // '
    [0x00, 0x1C, 0x22, 0x41, 0x00], // (
    [0x00, 0x41, 0x22, 0x1C, 0x00], // )
    [0x14, 0x08, 0x3E, 0x08, 0x14], // *
    [0x08, 0x08, 0x3E, 0x08, 0x08], // +
    [0x00, 0x50, 0x30, 0x00, 0x00], // ,
    [0x08, 0x08, 0x08, 0x08, 0x08], // -
    [0x00, 0x60, 0x60, 0x00, 0x00], // .
    [0x20, 0x10, 0x08, 0x04, 0x02], // /
    [0x3E, 0x51, 0x49, 0x45, 0x3E], // 0
    [0x00, 0x42, 0x7F, 0x40, 0x00], // 1
    [0x42, 0x61, 0x51, 0x49, 0x46], // 2
    [0x21, 0x41, 0x45, 0x4B, 0x31], // 3
    [0x18, 0x14, 0x12, 0x7F, 0x10], // 4
    [0x27, 0x45, 0x45, 0x45, 0x39], // 5
    [0x3C, 0x4A, 0x49, 0x49, 0x30], // 6
    [0x01, 0x71, 0x09, 0x05, 0x03], // 7
    [0x36, 0x49, 0x49, 0x49, 0x36], // 8
    [0x06, 0x49, 0x49, 0x29, 0x1E], // 9
    [0x00, 0x36, 0x36, 0x00, 0x00], // :
    [0x00, 0x56, 0x36, 0x00, 0x00], // ;
    [0x08, 0x14, 0x22, 0x41, 0x00], // <
    [0x14, 0x14, 0x14, 0x14, 0x14], // =
    [0x00, 0x41, 0x22, 0x14, 0x08], // >
    [0x02, 0x01, 0x51, 0x09, 0x06], // ?
    [0x32, 0x49, 0x79, 0x41, 0x3E], // @
    [0x7E, 0x11, 0x11, 0x11, 0x7E], // A
    [0x7F, 0x49, 0x49, 0x49, 0x36], // B
    [0x3E, 0x41, 0x41, 0x41, 0x22], // C
    [0x7F, 0x41, 0x41, 0x22, 0x1C], // D
    [0x7F, 0x49, 0x49, 0x49, 0x41], // E
    [0x7F, 0x09, 0x09, 0x09, 0x01], // F
    [0x3E, 0x41, 0x49, 0x49, 0x7A], // G
    [0x7F, 0x08, 0x08, 0x08, 0x7F], // H
    [0x00, 0x41, 0x7F, 0x41, 0x00], // I
    [0x20, 0x40, 0x41, 0x3F, 0x01], // J
    [0x7F, 0x08, 0x14, 0x22, 0x41], // K
    [0x7F, 0x40, 0x40, 0x40, 0x40], // L
    [0x7F, 0x02, 0x0C, 0x02, 0x7F], // M
    [0x7F, 0x04, 0x08, 0x10, 0x7F], // N
    [0x3E, 0x41, 0x41, 0x41, 0x3E], // O
    [0x7F, 0x09, 0x09, 0x09, 0x06], // P
    [0x3E, 0x41, 0x51, 0x21, 0x5E], // Q
    [0x7F, 0x09, 0x19, 0x29, 0x46], // R
    [0x46, 0x49, 0x49, 0x49, 0x31], // S
    [0x01, 0x01, 0x7F, 0x01, 0x01], // T
    [0x3F, 0x40, 0x40, 0x40, 0x3F], // U
    [0x1F, 0x20, 0x40, 0x20, 0x1F], // V
    [0x3F, 0x40, 0x38, 0x40, 0x3F], // W
    [0x63, 0x14, 0x08, 0x14, 0x63], // X
    [0x07, 0x08, 0x70, 0x08, 0x07], // Y
    [0x61, 0x51, 0x49, 0x45, 0x43], // Z
    [0x00, 0x7F, 0x41, 0x41, 0x00], // [
    [0x02, 0x04, 0x08, 0x10, 0x20], // backslash
    [0x00, 0x41, 0x41, 0x7F, 0x00], // ]
    [0x04, 0x02, 0x01, 0x02, 0x04], // ^
    [0x40, 0x40, 0x40, 0x40, 0x40], // _
    [0x00, 0x01, 0x02, 0x04, 0x00], // `
    [0x20, 0x54, 0x54, 0x54, 0x78], // a
    [0x7F, 0x48, 0x44, 0x44, 0x38], // b
    [0x38, 0x44, 0x44, 0x44, 0x20], // c
    [0x38, 0x44, 0x44, 0x48, 0x7F], // d
    [0x38, 0x54, 0x54, 0x54, 0x18], // e
    [0x08, 0x7E, 0x09, 0x01, 0x02], // f
    [0x18, 0xA4, 0xA4, 0xA4, 0x7C], // g
    [0x7F, 0x08, 0x04, 0x04, 0x78], // h
    [0x00, 0x44, 0x7D, 0x40, 0x00], // i
    [0x40, 0x80, 0x84, 0x7D, 0x00], // j
    [0x7F, 0x10, 0x28, 0x44, 0x00], // k
    [0x00, 0x41, 0x7F, 0x40, 0x00], // l
    [0x7C, 0x04, 0x18, 0x04, 0x78], // m
    [0x7C, 0x08, 0x04, 0x04, 0x78], // n
    [0x38, 0x44, 0x44, 0x44, 0x38], // o
    [0xFC, 0x24, 0x24, 0x24, 0x18], // p
    [0x18, 0x24, 0x24, 0x24, 0xFC], // q
    [0x7C, 0x08, 0x04, 0x04, 0x08], // r
    [0x48, 0x54, 0x54, 0x54, 0x20], // s
    [0x04, 0x3F, 0x44, 0x40, 0x20], // t
    [0x3C, 0x40, 0x40, 0x20, 0x7C], // u
    [0x1C, 0x20, 0x40, 0x20, 0x1C], // v
    [0x3C, 0x40, 0x30, 0x40, 0x3C], // w
    [0x44, 0x28, 0x10, 0x28, 0x44], // x
    [0x1C, 0xA0, 0xA0, 0xA0, 0x7C], // y
    [0x44, 0x64, 0x54, 0x4C, 0x44], // z
    [0x00, 0x08, 0x36, 0x41, 0x00], // {
    [0x00, 0x00, 0x7F, 0x00, 0x00], // |
    [0x00, 0x41, 0x36, 0x08, 0x00], // }
    [0x08, 0x04, 0x08, 0x10, 0x08], // ~
];

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Chart {
        let n = 200;
        let a: Vec<(f64, f64)> = (0..=n)
            .map(|i| {
                let x = i as f64 * 5000.0;
                (x, 0.5 + 0.4 * (-(x / 2e5)).exp() * (x / 3e4).cos())
            })
            .collect();
        let b: Vec<(f64, f64)> = a.iter().map(|&(x, y)| (x, 1.0 - y)).collect();
        Chart {
            title: "Probability of each action at state s1 against iterations".into(),
            x_label: "iterations".into(),
            y_label: "probability".into(),
            series: vec![Series::new("up", a), Series::new("down & left", b)],
            y_range: Some((0.0, 1.0)),
            reference_lines: vec![(0.5, "Nash: 0.5".into())],
        }
    }

    /// A small well-formedness check: one root `<svg>` element, balanced tags, quoted
    /// attributes, and only the five predefined entities or character references.
    fn check_well_formed(svg: &str) -> Result<(), String> {
        if !svg.starts_with("<svg") {
            return Err("does not start with <svg".into());
        }
        let check_entities = |s: &str| -> Result<(), String> {
            let mut rest = s;
            while let Some(i) = rest.find('&') {
                rest = &rest[i + 1..];
                let end = rest.find(';').ok_or("unterminated entity")?;
                let name = &rest[..end];
                let ok = matches!(name, "amp" | "lt" | "gt" | "quot" | "apos")
                    || (name.starts_with('#') && name.len() > 1);
                if !ok {
                    return Err(format!("bad entity &{name};"));
                }
            }
            Ok(())
        };
        let mut stack: Vec<String> = Vec::new();
        let mut roots = 0;
        let mut rest = svg;
        loop {
            let Some(lt) = rest.find('<') else {
                if !rest.trim().is_empty() {
                    return Err("text after the root element".into());
                }
                break;
            };
            let text = &rest[..lt];
            if text.contains('>') {
                return Err("stray '>' in text".into());
            }
            if stack.is_empty() && !text.trim().is_empty() {
                return Err("text outside the root element".into());
            }
            check_entities(text)?;
            rest = &rest[lt..];
            let gt = rest.find('>').ok_or("unterminated tag")?;
            let tag = &rest[1..gt];
            rest = &rest[gt + 1..];
            if tag.contains('<') {
                return Err(format!("'<' inside tag {tag}"));
            }
            if !tag.matches('"').count().is_multiple_of(2) {
                return Err(format!("unbalanced quotes in {tag}"));
            }
            check_entities(tag)?;
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack.pop().ok_or(format!("unexpected </{name}>"))?;
                if open != name.trim() {
                    return Err(format!("<{open}> closed by </{name}>"));
                }
                continue;
            }
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            if name.is_empty() {
                return Err("empty tag name".into());
            }
            if stack.is_empty() {
                roots += 1;
            }
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
        if !stack.is_empty() {
            return Err(format!("unclosed elements {stack:?}"));
        }
        if roots != 1 {
            return Err(format!("{roots} root elements"));
        }
        Ok(())
    }

    fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().expect("PNG header decodes");
        let mut buf = vec![0; reader.output_buffer_size().expect("size fits")];
        let info = reader.next_frame(&mut buf).expect("PNG frame decodes");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn pixel(buf: &[u8], w: u32, x: i32, y: i32) -> Rgb {
        let i = ((y as u32 * w + x as u32) * 3) as usize;
        Rgb(buf[i], buf[i + 1], buf[i + 2])
    }

    /// Counts pixels of colour `c` inside and outside the pixels lines may touch.
    fn count_color(chart: &Chart, c: Rgb) -> (usize, usize) {
        let frame = chart.scene().frame;
        let (cx0, cy0, cx1, cy1) = frame.clip_pixels();
        let (w, h, buf) = decode(&chart.to_png());
        let (mut inside, mut outside) = (0, 0);
        for y in 0..h as i32 {
            for x in 0..w as i32 {
                if pixel(&buf, w, x, y) == c {
                    if x >= cx0 && x < cx1 && y >= cy0 && y < cy1 {
                        inside += 1;
                    } else {
                        outside += 1;
                    }
                }
            }
        }
        (inside, outside)
    }

    /// Renders the chart both ways and checks the basics every chart must satisfy.
    fn render_ok(chart: &Chart) {
        let svg = chart.to_svg();
        check_well_formed(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
        let png = chart.to_png();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let (w, h, buf) = decode(&png);
        assert_eq!((w, h), (WIDTH, HEIGHT));
        // The frame is drawn.
        let f = chart.scene().frame;
        let left = (f.y0..f.y1)
            .filter(|&y| pixel(&buf, w, f.x0 - 1, y) == INK)
            .count();
        let bottom = (f.x0..f.x1)
            .filter(|&x| pixel(&buf, w, x, f.y1) == INK)
            .count();
        assert!(left * 2 > (f.y1 - f.y0) as usize && bottom * 2 > (f.x1 - f.x0) as usize);
    }

    #[test]
    fn svg_is_well_formed_with_title_legend_and_escaping() {
        let mut chart = sample();
        chart.title = "Q & A <test> \"quoted\"".into();
        let svg = chart.to_svg();
        check_well_formed(&svg).unwrap();
        assert!(svg.starts_with("<svg"));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains(r#"width="720" height="440""#));
        assert!(svg.contains("Q &amp; A &lt;test&gt; &quot;quoted&quot;"));
        assert!(svg.contains(">up</text>"));
        assert!(svg.contains(">down &amp; left</text>"));
        assert!(svg.contains(">Nash: 0.5</text>"));
        assert!(svg.contains(">iterations</text>"));
        assert!(svg.contains(">probability</text>"));
        assert!(!svg.contains("down & left"));
        // Series colours, dashed reference line, clipping.
        assert!(svg.contains(&PALETTE[0].hex()) && svg.contains(&PALETTE[1].hex()));
        assert!(svg.contains("stroke-dasharray"));
        assert!(svg.contains(r#"clip-path="url(#plot-area)""#));
    }

    #[test]
    fn svg_checker_rejects_malformed_documents() {
        assert!(check_well_formed("<svg><g></svg>").is_err());
        assert!(check_well_formed("<svg>a & b</svg>").is_err());
        assert!(check_well_formed("<svg></svg><svg></svg>").is_err());
        assert!(check_well_formed("<svg><text>x</g></svg>").is_err());
        assert!(check_well_formed("<svg><rect x=\"1/></svg>").is_err());
        assert!(check_well_formed("<svg><rect x=\"1\"/>&amp;</svg>").is_ok());
    }

    #[test]
    fn png_has_signature_size_and_series_pixels_inside_frame() {
        let chart = sample();
        let png = chart.to_png();
        assert_eq!(&png[..8], &[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]);
        let (w, h, _) = decode(&png);
        assert_eq!((w, h), (720, 440));
        for (i, _) in chart.series.iter().enumerate() {
            let (inside, _) = count_color(&chart, series_color(i));
            assert!(
                inside > 200,
                "series {i}: only {inside} pixels in the frame"
            );
        }
        // The reference line is drawn in its grey.
        let (inside, _) = count_color(&chart, REFERENCE);
        assert!(inside > 100);
        render_ok(&chart);
    }

    #[test]
    fn lines_are_two_pixels_wide() {
        let chart = Chart {
            series: vec![Series::new("flat", vec![(0.0, 0.5), (1.0, 0.5)])],
            y_range: Some((0.0, 1.0)),
            ..Chart::default()
        };
        let f = chart.scene().frame;
        let (w, _, buf) = decode(&chart.to_png());
        let x = (f.x0 + f.x1) / 2;
        let rows = (f.y0..f.y1)
            .filter(|&y| pixel(&buf, w, x, y) == PALETTE[0])
            .count();
        assert_eq!(rows, 2);
    }

    #[test]
    fn empty_chart_renders_empty_axes() {
        let chart = Chart::default();
        render_ok(&chart);
        let scene = chart.scene();
        // Default range (0, 1) still gets tick labels.
        let labels: Vec<&str> = scene
            .prims
            .iter()
            .filter_map(|p| match p {
                Prim::Text { text, .. } => Some(text.as_str()),
                _ => None,
            })
            .collect();
        assert!(labels.contains(&"0") && labels.contains(&"1"), "{labels:?}");
        let titled = Chart::new("Nothing yet", "x", "y");
        render_ok(&titled);
        assert!(titled.to_svg().contains(">Nothing yet</text>"));
    }

    #[test]
    fn degenerate_series_do_not_crash() {
        let nan = f64::NAN;
        let chart = Chart {
            title: "degenerate".into(),
            series: vec![
                Series::new("empty", vec![]),
                Series::new("single", vec![(3.0, 2.0)]),
                Series::new("nan", vec![(0.0, nan), (nan, 1.0), (nan, nan)]),
                Series::new(
                    "gaps",
                    vec![
                        (0.0, 1.0),
                        (1.0, nan),
                        (2.0, 2.0),
                        (3.0, 1.5),
                        (4.0, f64::INFINITY),
                    ],
                ),
                Series::new("inf", vec![(f64::NEG_INFINITY, 0.0), (5.0, f64::INFINITY)]),
            ],
            ..Chart::default()
        };
        render_ok(&chart);
        // The single point shows as a dot in its colour.
        let (inside, _) = count_color(&chart, series_color(1));
        assert!(inside >= 9, "single point drawn with {inside} pixels");
        assert!(chart.to_svg().contains("<circle"));

        // Only one point in the whole chart, and a constant series.
        for points in [
            vec![(7.0, 7.0)],
            vec![(0.0, 3.0), (10.0, 3.0)],
            vec![(0.0, 0.0); 3],
        ] {
            let chart = Chart {
                series: vec![Series::new("s", points)],
                ..Chart::default()
            };
            render_ok(&chart);
            let (inside, outside) = count_color(&chart, PALETTE[0]);
            assert!(inside > 0);
            // Only the legend swatch lies outside the frame.
            assert!(outside <= 2 * (LEGEND_SWATCH as usize + 2));
        }

        // Only NaN points: same as an empty chart.
        let chart = Chart {
            series: vec![Series::new("nan", vec![(nan, nan)])],
            reference_lines: vec![(nan, "nan".into())],
            y_range: Some((nan, 1.0)),
            ..Chart::default()
        };
        render_ok(&chart);
    }

    #[test]
    fn lines_outside_a_fixed_range_are_clipped_to_the_frame() {
        let chart = Chart {
            series: vec![Series::new(
                "",
                vec![
                    (0.0, -5.0),
                    (1.0, 5.0),
                    (2.0, 0.5),
                    (3.0, 1e300),
                    (4.0, -1e300),
                    (5.0, 0.2),
                ],
            )],
            y_range: Some((0.0, 1.0)),
            ..Chart::default()
        };
        render_ok(&chart);
        let (inside, outside) = count_color(&chart, PALETTE[0]);
        assert!(inside > 100);
        assert_eq!(
            outside, 0,
            "no legend (empty label), so nothing outside the frame"
        );
        // Huge values do not break the SVG.
        assert!(!chart.to_svg().contains("NaN") && !chart.to_svg().contains("inf"));
    }

    #[test]
    fn reversed_or_empty_y_range_is_handled() {
        let s = vec![Series::new("s", vec![(0.0, 0.2), (1.0, 0.8)])];
        let reversed = Chart {
            series: s.clone(),
            y_range: Some((1.0, 0.0)),
            ..Chart::default()
        };
        render_ok(&reversed);
        let scene = reversed.scene();
        let f = scene.frame;
        // y = 0.8 is in the upper half of the frame.
        let line = scene.prims.iter().find_map(|p| match p {
            Prim::Line {
                pts, clip: true, ..
            } => Some(pts.clone()),
            _ => None,
        });
        let pts = line.expect("series line");
        assert!(pts.last().unwrap().1 < ((f.y0 + f.y1) / 2) as f64);
        let flat = Chart {
            series: s,
            y_range: Some((0.5, 0.5)),
            ..Chart::default()
        };
        render_ok(&flat);
    }

    #[test]
    fn reference_lines_are_dashed_and_skipped_out_of_range() {
        let chart = Chart {
            series: vec![Series::new("v", vec![(0.0, 0.0), (10.0, 1.0)])],
            y_range: Some((0.0, 1.0)),
            reference_lines: vec![(0.25, "quarter".into()), (7.0, "off the chart".into())],
            ..Chart::default()
        };
        let svg = chart.to_svg();
        assert!(svg.contains(">quarter</text>"));
        assert!(!svg.contains("off the chart"));
        let scene = chart.scene();
        let f = scene.frame;
        let row = scene
            .prims
            .iter()
            .find_map(|p| match p {
                Prim::Line {
                    pts, dash: Some(_), ..
                } => Some(pts[0].1 as i32),
                _ => None,
            })
            .expect("dashed reference line");
        let (w, _, buf) = decode(&chart.to_png());
        let run: Vec<bool> = (f.x0..f.x1)
            .map(|x| pixel(&buf, w, x, row) == REFERENCE)
            .collect();
        let on = run.iter().filter(|b| **b).count();
        assert!(
            on > run.len() / 3 && on < run.len() * 3 / 4,
            "{on} of {}",
            run.len()
        );
        render_ok(&chart);
    }

    #[test]
    fn nice_ticks_use_1_2_5_steps() {
        let labels = |min: f64, max: f64, len: f64| -> Vec<String> {
            plan_axis(min, max, len, 100.0, |_, _| true)
                .ticks
                .into_iter()
                .map(|t| t.1)
                .collect()
        };
        assert_eq!(
            labels(0.0, 1e6, 500.0),
            ["0", "200k", "400k", "600k", "800k", "1M"]
        );
        assert_eq!(
            labels(0.0, 1.0, 500.0),
            ["0", "0.2", "0.4", "0.6", "0.8", "1"]
        );
        assert_eq!(labels(-4.0, 6.5, 500.0), ["-4", "-2", "0", "2", "4", "6"]);
        assert_eq!(
            labels(0.0, 3e6, 600.0),
            ["0", "500k", "1M", "1.5M", "2M", "2.5M", "3M"]
        );
        assert_eq!(
            labels(1.0, 1.0005, 500.0),
            ["1", "1.0001", "1.0002", "1.0003", "1.0004", "1.0005"]
        );
        for step in [1e-3, 0.02, 0.5, 1.0, 2.0, 50.0, 2e5] {
            assert_eq!(nice_step_at_least(step), step);
        }
        assert_eq!(nice_step_at_least(0.3), 0.5);
        assert_eq!(nice_step_at_least(7.0), 10.0);
        assert_eq!(next_step(1.0), 2.0);
        assert_eq!(next_step(2.0), 5.0);
        assert_eq!(next_step(5.0), 10.0);
    }

    #[test]
    fn tick_labels_are_short_and_exact() {
        assert_eq!(format_tick(0.25, 0.05), "0.25");
        assert_eq!(format_tick(-4.0, 1.0), "-4");
        assert_eq!(format_tick(6.5, 0.5), "6.5");
        assert_eq!(format_tick(0.1 + 0.2, 0.1), "0.3");
        assert_eq!(format_tick(-0.0, 0.1), "0");
        assert_eq!(format_tick(200_000.0, 100_000.0), "200k");
        assert_eq!(format_tick(1e6, 200_000.0), "1M");
        assert_eq!(format_tick(1_050_000.0, 50_000.0), "1.05M");
        assert_eq!(format_tick(1500.0, 500.0), "1.5k");
        assert_eq!(format_tick(1050.0, 50.0), "1050");
        assert_eq!(format_tick(2e9, 1e9), "2e9");
        assert_eq!(format_tick(5e-7, 1e-7), "5e-7");
        assert_eq!(format_tick(2.5e-6, 5e-7), "2.5e-6");
    }

    #[test]
    fn x_tick_labels_do_not_overlap() {
        for (max, n) in [
            (1e6, 1),
            (1_234_567.0, 1),
            (1e6 + 123.0, 1),
            (0.001, 1),
            (10.0, 9),
        ] {
            let chart = Chart {
                series: (0..n)
                    .map(|i| {
                        Series::new(format!("series number {i}"), vec![(0.0, 0.0), (max, 1.0)])
                    })
                    .collect(),
                ..Chart::default()
            };
            let scene = chart.scene();
            let f = scene.frame;
            let mut boxes: Vec<(i32, i32)> = scene
                .prims
                .iter()
                .filter_map(|p| match p {
                    Prim::Text {
                        x,
                        y,
                        text,
                        anchor: Anchor::Middle,
                        ..
                    } if *y > f.y1 && *y < f.y1 + 20 => {
                        let w = text_width(text);
                        Some((x - w / 2, x + w - w / 2))
                    }
                    _ => None,
                })
                .collect();
            boxes.sort();
            assert!(boxes.len() >= 2, "max {max}: {boxes:?}");
            for pair in boxes.windows(2) {
                assert!(pair[0].1 + 8 <= pair[1].0, "max {max}: {boxes:?}");
            }
        }
    }

    #[test]
    fn all_text_lies_inside_the_image() {
        let mut long = sample();
        long.title = "A rather long title that certainly needs more than one line to fit across \
                      the width of the image"
            .into();
        long.series.push(Series::dashed(
            "a legend label that is far too long for the legend column",
            vec![(0.0, 0.1), (1e6, 0.9)],
        ));
        long.series
            .push(Series::new("naïve ünïcode → ok", vec![(0.0, 0.3)]));
        for chart in [sample(), long] {
            render_ok(&chart);
            assert_text_inside(&chart.scene());
        }
    }

    /// Every horizontal text box lies inside the image.
    fn assert_text_inside(scene: &Scene) {
        for p in &scene.prims {
            if let Prim::Text {
                x,
                y,
                text,
                anchor,
                vertical: false,
                ..
            } = p
            {
                let w = text_width(text);
                let left = match anchor {
                    Anchor::Start => *x,
                    Anchor::Middle => x - w / 2,
                    Anchor::End => x - w,
                };
                assert!(left >= 0 && left + w <= scene.width, "{text:?} at {x}");
                assert!(*y >= 0 && y + TEXT_H <= scene.height, "{text:?} at y {y}");
            }
        }
    }

    #[test]
    fn eight_series_get_eight_distinct_colours() {
        let chart = Chart {
            series: (0..8)
                .map(|i| {
                    let y = i as f64;
                    Series::new(format!("s{i}"), vec![(0.0, y), (1.0, y + 0.5)])
                })
                .collect(),
            ..Chart::default()
        };
        let mut colours: Vec<Rgb> = (0..8).map(series_color).collect();
        colours.dedup();
        assert_eq!(colours.len(), 8);
        assert!(!colours.contains(&BACKGROUND) && !colours.contains(&GRID));
        for (i, c) in colours.iter().enumerate() {
            let (inside, outside) = count_color(&chart, *c);
            assert!(inside > 50, "series {i}");
            if *c != INK {
                assert!(outside > 0, "legend swatch of series {i}");
            }
        }
        // More series than colours wrap around without panicking.
        let mut many = chart.clone();
        many.series.extend(chart.series.iter().cloned());
        render_ok(&many);
    }

    #[test]
    fn an_overlong_legend_stops_inside_the_image() {
        let chart = Chart {
            series: (0..40)
                .map(|i| Series::new(format!("s{i}"), vec![(0.0, i as f64), (1.0, 0.0)]))
                .collect(),
            ..Chart::default()
        };
        render_ok(&chart);
        let scene = chart.scene();
        let texts: Vec<(i32, &str)> = scene
            .prims
            .iter()
            .filter_map(|p| match p {
                Prim::Text { y, text, .. } => Some((*y, text.as_str())),
                _ => None,
            })
            .collect();
        assert_text_inside(&scene);
        assert!(
            texts
                .iter()
                .any(|(_, t)| t.starts_with('+') && t.ends_with(" more"))
        );
        assert!(texts.iter().any(|(_, t)| *t == "s0"));
    }

    #[test]
    fn many_points_stay_fast_and_small() {
        let points: Vec<(f64, f64)> = (0..1_000_000)
            .map(|i| (i as f64, ((i as f64) / 5e4).sin()))
            .collect();
        let chart = Chart {
            series: vec![Series::new("sin", points)],
            ..Chart::default()
        };
        let svg = chart.to_svg();
        assert!(svg.len() < 200_000, "{} bytes", svg.len());
        render_ok(&chart);
    }

    #[test]
    fn font_covers_printable_ascii() {
        for c in '!'..='~' {
            assert!(glyph(c).iter().any(|col| *col != 0), "{c:?} is blank");
            let descends = glyph(c).iter().any(|col| *col >= 0x80);
            assert_eq!(descends, "gjpqy".contains(c), "{c:?} descender");
        }
        assert_eq!(glyph(' '), &[0; 5]);
        assert_eq!(glyph('é'), glyph('?'));
        let mut seen = std::collections::HashSet::new();
        for c in ' '..='~' {
            assert!(seen.insert(*glyph(c)), "{c:?} duplicates another glyph");
        }
    }

    #[test]
    fn wrap_breaks_words_and_truncates() {
        assert_eq!(wrap("a bb ccc", 4, 3), ["a bb", "ccc"]);
        assert_eq!(wrap("abcdefghij", 4, 3), ["abcd", "efgh", "ij"]);
        assert_eq!(wrap("one two three four", 5, 2), ["one", "two.."]);
        assert!(wrap("   ", 10, 2).is_empty());
    }
}

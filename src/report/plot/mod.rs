//! Line charts to SVG and PNG, drawn by `plotters`.
//!
//! A [`Chart`] says what a figure shows: a title, axis labels, series (solid or dashed) and
//! dashed horizontal reference lines such as an exact Nash value. This module lays the
//! figure out and lets plotters draw it: its SVG backend for [`Chart::to_svg`], its bitmap
//! backend for [`Chart::to_png`] (encoded by the `png` crate). Text is measured, and drawn
//! in the PNG, with DejaVu Sans embedded in the binary (`assets/fonts/`, with its licence),
//! so a figure comes out the same on a machine with no fonts installed; the SVG names the
//! family `sans-serif` and leaves the glyphs to its viewer.
//!
//! Layout: the title on top (wrapped to the width), the frame with plotters' ticks and
//! light grid lines, the x label below it and the y label turned on its left, the legend to
//! its right ("+N more" when it does not fit). A NaN or infinite point breaks a line; an
//! isolated point is drawn as a dot; plotters draws points beyond a fixed y range at the
//! frame's edge.
//!
//! One thing plotters 0.3.7 gets wrong is drawn here instead: its `ab_glyph` text places each
//! glyph without the glyph's left side bearing, so letters crowd and gap ("minim ax"). The
//! PNG goes through `Raster`, plotters' bitmap backend with text drawn by `ab_glyph` at
//! each glyph's own offset, and wide lines drawn as parallel one-pixel lines so that they
//! keep their width at every angle; everything else passes straight through.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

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
    /// The title above the frame (wrapped when it is long).
    pub title: String,
    /// The label under the x axis.
    pub x_label: String,
    /// The label beside the y axis.
    pub y_label: String,
    /// The lines, coloured in turn from a colour-blind-friendly palette.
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
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
            self.draw(&root)
                .and_then(|()| root.present())
                .unwrap_or_else(|e| panic!("drawing a chart into memory failed: {e}"));
        }
        svg
    }

    /// The chart as PNG bytes (the layout of the SVG, 720 x 440 px, 8-bit RGB).
    pub fn to_png(&self) -> Vec<u8> {
        let mut rgb = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
        {
            let root =
                Raster(BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT))).into_drawing_area();
            self.draw(&root)
                .and_then(|()| root.present())
                .unwrap_or_else(|e| panic!("drawing a chart into memory failed: {e}"));
        }
        encode_png(WIDTH, HEIGHT, &rgb)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn<DB> {
        register_font();
        root.fill(&BACKGROUND)?;
        let (xr, yr) = self.ranges();

        // Title, wrapped to the width of the image.
        let title_font = text_style(TITLE_SIZE);
        let title = wrap(root, &self.title, &title_font, WIDTH as i32 - 24, 3);
        let line_h = TITLE_SIZE as i32 + 4;
        for (k, line) in title.iter().enumerate() {
            root.draw(&Text::new(
                line.clone(),
                (WIDTH as i32 / 2, 10 + k as i32 * line_h),
                title_font.pos(Pos::new(HPos::Center, VPos::Top)),
            ))?;
        }
        let title_h = if title.is_empty() {
            12
        } else {
            18 + title.len() as i32 * line_h
        };
        let (_, body) = root.split_vertically(title_h);

        // The legend's column on the right, as wide as its widest label.
        let legend = self.legend(root);
        let legend_w = legend
            .iter()
            .flat_map(|e| e.lines.iter())
            .map(|l| text_width(root, l, &text_style(LEGEND_SIZE)))
            .max()
            .map_or(16, |w| 14 + SWATCH + 8 + w.max(60) + 10);
        let (plot, legend_area) = body.split_horizontally(WIDTH as i32 - legend_w);

        // The y tick labels decide the room left of the frame.
        let y_keys = RangedCoordf64::from(yr.0..yr.1).key_points(Y_TICKS);
        let y_tick_w = y_keys
            .iter()
            .map(|v| text_width(root, &tick_label(*v), &text_style(TICK_SIZE)))
            .max()
            .unwrap_or(0);
        let y_desc_w = if self.y_label.trim().is_empty() {
            0
        } else {
            26
        };
        let mut chart = ChartBuilder::on(&plot)
            .margin_top(4)
            .margin_right(if legend.is_empty() { 24 } else { 8 })
            .margin_bottom(8)
            .margin_left(4)
            .x_label_area_size(if self.x_label.trim().is_empty() {
                26
            } else {
                48
            })
            .y_label_area_size(y_tick_w + 12 + y_desc_w)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .x_labels(X_TICKS)
            .y_labels(Y_TICKS)
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v))
            .x_desc(self.x_label.trim())
            .y_desc(self.y_label.trim())
            .label_style(text_style(TICK_SIZE))
            .axis_desc_style(text_style(LABEL_SIZE))
            .axis_style(INK)
            .bold_line_style(GRID)
            .max_light_lines(0)
            .draw()?;
        // Close the frame on the top and the right.
        chart.plotting_area().draw(&PathElement::new(
            vec![(xr.0, yr.1), (xr.1, yr.1), (xr.1, yr.0)],
            INK,
        ))?;

        for (i, s) in self.series.iter().enumerate() {
            let style = series_color(i).stroke_width(2);
            for run in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())) {
                // Values far outside a fixed range are pulled in to a few hundred frame
                // heights: the frame clips them the same, and their pixel coordinates
                // stay within the backend's integers.
                let reach = 512.0 * (yr.1 - yr.0).abs().max(f64::MIN_POSITIVE);
                let mut run: Vec<(f64, f64)> = run
                    .iter()
                    .map(|&(x, y)| (x, y.max(yr.0 - reach).min(yr.1 + reach)))
                    .collect();
                // Consecutive points on the same pixel draw nothing new.
                run.dedup_by_key(|p| chart.backend_coord(p));
                match run.as_slice() {
                    [] => {}
                    [p] => {
                        chart.draw_series([Circle::new(*p, 3, style.filled())])?;
                    }
                    _ if s.dashed => {
                        chart.draw_series(DashedLineSeries::new(run, DASH.0, DASH.1, style))?;
                    }
                    _ => {
                        chart.draw_series(LineSeries::new(run, style))?;
                    }
                }
            }
        }
        // The reference lines over the series, so that a series on its value leaves it seen.
        for (k, &(v, _)) in self.references(yr).iter().enumerate() {
            let (on, off) = REFERENCE_DASHES[k % REFERENCE_DASHES.len()];
            chart.draw_series(DashedLineSeries::new(
                [(xr.0, v), (xr.1, v)],
                on,
                off,
                REFERENCE.stroke_width(2),
            ))?;
        }
        draw_legend(&legend_area, &legend)
    }

    /// The x range (the data's, exactly) and the y range (fixed, or the data's and the
    /// reference lines' with a margin of 5%).
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let finite = || {
            self.series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|p| p.0.is_finite() && p.1.is_finite())
        };
        let bounds = |values: &mut dyn Iterator<Item = f64>| {
            values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
        };
        let (xlo, xhi) = bounds(&mut finite().map(|p| p.0));
        let references = self
            .reference_lines
            .iter()
            .map(|r| r.0)
            .filter(|v| v.is_finite());
        let (ylo, yhi) = bounds(&mut finite().map(|p| p.1).chain(references));
        let y = match self.y_range {
            Some((a, b)) if a.is_finite() && b.is_finite() && a != b => (a.min(b), a.max(b)),
            _ => usable_range(ylo, yhi, 0.05),
        };
        (usable_range(xlo, xhi, 0.0), y)
    }

    /// The reference lines inside the y range (value, label).
    fn references(&self, (ymin, ymax): (f64, f64)) -> Vec<(f64, &str)> {
        self.reference_lines
            .iter()
            .filter(|(v, _)| v.is_finite() && *v >= ymin && *v <= ymax)
            .map(|(v, label)| (*v, label.trim()))
            .collect()
    }

    /// The legend: every labelled series, then every labelled reference line in range.
    fn legend<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Vec<LegendEntry> {
        let font = text_style(LEGEND_SIZE);
        let lines = |label: &str| wrap(root, label, &font, LEGEND_TEXT_W, 3);
        let series = self
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.label.trim().is_empty())
            .map(|(i, s)| LegendEntry {
                lines: lines(&s.label),
                color: series_color(i),
                dash: s.dashed.then_some(DASH),
            });
        let (_, yr) = self.ranges();
        let references = self
            .references(yr)
            .into_iter()
            .enumerate()
            .filter(|(_, (_, label))| !label.is_empty())
            .map(|(k, (_, label))| LegendEntry {
                lines: lines(label),
                color: REFERENCE,
                dash: Some(REFERENCE_DASHES[k % REFERENCE_DASHES.len()]),
            });
        series.chain(references).collect()
    }
}

type Drawn<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

// ---------------------------------------------------------------------------------------
// Style

const BACKGROUND: RGBColor = RGBColor(255, 255, 255);
const INK: RGBColor = RGBColor(0, 0, 0);
const GRID: RGBColor = RGBColor(232, 232, 232);
const REFERENCE: RGBColor = RGBColor(90, 90, 90);

/// The Okabe-Ito colour-blind-friendly palette, ordered so that the first colours contrast
/// best on white (yellow last).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0x00, 0x72, 0xB2), // blue
    RGBColor(0xD5, 0x5E, 0x00), // vermillion
    RGBColor(0x00, 0x9E, 0x73), // bluish green
    RGBColor(0xCC, 0x79, 0xA7), // reddish purple
    RGBColor(0xE6, 0x9F, 0x00), // orange
    RGBColor(0x56, 0xB4, 0xE9), // sky blue
    RGBColor(0x00, 0x00, 0x00), // black
    RGBColor(0xF0, 0xE4, 0x42), // yellow
];

fn series_color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Dash pattern (on, off) in pixels of dashed series.
const DASH: (i32, i32) = (7, 5);
/// Dash patterns of successive reference lines (all grey).
const REFERENCE_DASHES: [(i32, i32); 4] = [(7, 5), (2, 4), (14, 4), (4, 2)];

/// Text sizes in pixels (plotters' size: the height of a line of text).
const TITLE_SIZE: u32 = 19;
const LABEL_SIZE: u32 = 17;
const TICK_SIZE: u32 = 16;
const LEGEND_SIZE: u32 = 16;

/// At most this many ticks on each axis (plotters picks round values).
const X_TICKS: usize = 6;
const Y_TICKS: usize = 8;

/// Length of a legend entry's line sample, and the widest a legend label may be.
const SWATCH: i32 = 24;
const LEGEND_TEXT_W: i32 = 150;
/// Height of one line of legend text.
const LEGEND_LINE_H: i32 = 19;

/// The family name of the embedded font. Registering it as `sans-serif` makes plotters
/// measure and draw with it, and lets the SVG ask its viewer for a sans-serif font.
const FAMILY: &str = "sans-serif";

/// DejaVu Sans 2.37 (`assets/fonts/LICENSE`).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static REGISTERED: Once = Once::new();
    REGISTERED.call_once(|| {
        if plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            panic!("the embedded font is not a TrueType font");
        }
    });
}

fn text_style(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&INK)
}

// ---------------------------------------------------------------------------------------
// Text

fn text_width<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
) -> i32 {
    area.estimate_text_size(text, style)
        .map_or(0, |(w, _)| w as i32)
}

/// Greedy word wrap of `text` to lines at most `max_w` pixels wide and at most `max_lines`
/// lines (the last one cut with "..." when the text does not fit); a word wider than a line
/// is broken.
fn wrap<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    max_w: i32,
    max_lines: usize,
) -> Vec<String> {
    let fits = |s: &str| text_width(area, s, style) <= max_w;
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let joined = if cur.is_empty() {
            word.to_string()
        } else {
            format!("{cur} {word}")
        };
        if fits(&joined) {
            cur = joined;
            continue;
        }
        if !cur.is_empty() {
            lines.push(std::mem::take(&mut cur));
        }
        // The word alone; broken where it is wider than a line.
        for c in word.chars() {
            cur.push(c);
            if !fits(&cur) && cur.chars().count() > 1 {
                let last = cur.pop().expect("two characters");
                lines.push(std::mem::replace(&mut cur, last.to_string()));
            }
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    if lines.len() > max_lines {
        lines.truncate(max_lines);
        let last = lines.last_mut().expect("max_lines >= 1");
        while !last.is_empty() && !fits(&format!("{last}...")) {
            last.pop();
        }
        last.push_str("...");
    }
    lines
}

/// A tick label with the digits its value needs: "0", "0.25", "-4", "6.5", and "k" or "M"
/// for large values ("200k", "1.5M").
fn tick_label(v: f64) -> String {
    let (scaled, suffix) = if v.abs() >= 1e6 {
        (v / 1e6, "M")
    } else if v.abs() >= 1e4 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let mut s = format!("{scaled:.4}");
    while s.contains('.') && (s.ends_with('0') || s.ends_with('.')) {
        s.pop();
    }
    if s == "-0" {
        s = "0".into();
    }
    s + suffix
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
    if span <= hi.abs().max(lo.abs()) * 1e-12 {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - pad, hi + pad);
    }
    (lo - span * margin, hi + span * margin)
}

// ---------------------------------------------------------------------------------------
// Legend

/// One legend row: the (wrapped) label and a sample of the line.
struct LegendEntry {
    lines: Vec<String>,
    color: RGBColor,
    dash: Option<(i32, i32)>,
}

/// The legend, top down in `area`; what does not fit becomes "+N more".
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    legend: &[LegendEntry],
) -> Drawn<DB> {
    let font = text_style(LEGEND_SIZE);
    let (_, height) = area.dim_in_pixel();
    let (x, text_x) = (14, 14 + SWATCH + 8);
    let mut y = 4;
    for (k, entry) in legend.iter().enumerate() {
        let need = entry.lines.len() as i32 * LEGEND_LINE_H;
        let more_after = if k + 1 < legend.len() {
            LEGEND_LINE_H
        } else {
            0
        };
        if y + need + more_after > height as i32 - 4 {
            area.draw(&Text::new(
                format!("+{} more", legend.len() - k),
                (text_x, y),
                font.clone(),
            ))?;
            break;
        }
        let mid = y + LEGEND_LINE_H / 2 - 1;
        let style = entry.color.stroke_width(2);
        match entry.dash {
            Some((on, off)) => area.draw(&DashedPathElement::new(
                [(x, mid), (x + SWATCH, mid)],
                on,
                off,
                style,
            ))?,
            None => area.draw(&PathElement::new(vec![(x, mid), (x + SWATCH, mid)], style))?,
        }
        for line in &entry.lines {
            area.draw(&Text::new(line.clone(), (text_x, y), font.clone()))?;
            y += LEGEND_LINE_H;
        }
        y += 6;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// PNG backend

use raster::Raster;

mod raster {
    use std::sync::LazyLock;

    use ab_glyph::{Font as _, FontRef, PxScale, ScaleFont as _, point};
    use plotters::prelude::*;
    use plotters::style::text_anchor::{HPos, VPos};
    use plotters_backend::{
        BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
    };

    /// The embedded font, parsed once.
    static GLYPHS: LazyLock<FontRef<'static>> = LazyLock::new(|| {
        FontRef::try_from_slice(super::FONT).expect("the embedded font is a TrueType font")
    });

    /// plotters' bitmap backend with text drawn by `ab_glyph`, each glyph at its pen position
    /// plus its own bearing (see the module documentation). Text keeps plotters' layout: the
    /// box it measures (advances and kerning), its anchors and its quarter turns.
    pub(super) struct Raster<'a>(pub(super) BitMapBackend<'a>);

    type RasterResult =
        Result<(), DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

    impl DrawingBackend for Raster<'_> {
        type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

        fn get_size(&self) -> (u32, u32) {
            self.0.get_size()
        }

        fn ensure_prepared(&mut self) -> RasterResult {
            self.0.ensure_prepared()
        }

        fn present(&mut self) -> RasterResult {
            self.0.present()
        }

        fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> RasterResult {
            self.0.draw_pixel(point, color)
        }

        fn draw_line<S: BackendStyle>(
            &mut self,
            from: BackendCoord,
            to: BackendCoord,
            style: &S,
        ) -> RasterResult {
            self.0.draw_line(from, to, style)
        }

        fn draw_rect<S: BackendStyle>(
            &mut self,
            upper_left: BackendCoord,
            bottom_right: BackendCoord,
            style: &S,
            fill: bool,
        ) -> RasterResult {
            self.0.draw_rect(upper_left, bottom_right, style, fill)
        }

        /// A wide line as parallel one-pixel lines, side by side across the segment's
        /// minor axis, and a square at each joint: the same width at every angle (plotters
        /// fills a polygon whose corners it rounds to whole pixels, so a 2 px line comes
        /// out 1 to 4 px wide along its length).
        fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            path: I,
            style: &S,
        ) -> RasterResult {
            let width = style.stroke_width() as i32;
            if width <= 1 {
                return self.0.draw_path(path, style);
            }
            let color = style.color();
            let points: Vec<BackendCoord> = path.into_iter().collect();
            for (k, pair) in points.windows(2).enumerate() {
                let (a, b) = (pair[0], pair[1]);
                let across = if (b.0 - a.0).abs() >= (b.1 - a.1).abs() {
                    (0, 1)
                } else {
                    (1, 0)
                };
                for i in 0..width {
                    let o = i - (width - 1) / 2;
                    let shift = |p: BackendCoord| (p.0 + o * across.0, p.1 + o * across.1);
                    self.0.draw_line(shift(a), shift(b), &color)?;
                }
                if k > 0 {
                    let lo = -(width - 1) / 2;
                    let corner = |d: i32| (a.0 + d, a.1 + d);
                    self.0
                        .draw_rect(corner(lo), corner(lo + width - 1), &color, true)?;
                }
            }
            Ok(())
        }

        fn draw_circle<S: BackendStyle>(
            &mut self,
            center: BackendCoord,
            radius: u32,
            style: &S,
            fill: bool,
        ) -> RasterResult {
            self.0.draw_circle(center, radius, style, fill)
        }

        fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
            &mut self,
            vert: I,
            style: &S,
        ) -> RasterResult {
            self.0.fill_polygon(vert, style)
        }

        fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> RasterResult {
            self.0.blit_bitmap(pos, size, src)
        }

        fn draw_text<T: BackendTextStyle>(
            &mut self,
            text: &str,
            style: &T,
            pos: BackendCoord,
        ) -> RasterResult {
            let color = style.color();
            if color.alpha == 0.0 {
                return Ok(());
            }
            let ((x0, y0), (x1, y1)) = style
                .layout_box(text)
                .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
            let (w, h) = (x1 - x0, y1 - y0);
            let dx = match style.anchor().h_pos {
                HPos::Left => 0,
                HPos::Center => -w / 2,
                HPos::Right => -w,
            };
            let dy = match style.anchor().v_pos {
                VPos::Top => 0,
                VPos::Center => -h / 2,
                VPos::Bottom => -h,
            };
            let scale = PxScale::from(style.size() as f32);
            let font = GLYPHS.as_scaled(scale);
            // Capitals centred in the box that plotters measured.
            let cap = font
                .outline_glyph(font.scaled_glyph('H'))
                .map_or(0.0, |g| g.px_bounds().height());
            let baseline = (h as f32 + cap) / 2.0;
            let turn = style.transform();
            let (width, height) = self.get_size();
            let mut pixels = Vec::new();
            let (mut pen, mut previous) = (0.0f32, None);
            for c in text.chars() {
                let id = font.glyph_id(c);
                if let Some(p) = previous {
                    pen += font.kern(p, id);
                }
                previous = Some(id);
                let glyph = id.with_scale_and_position(scale, point(pen, baseline));
                pen += font.h_advance(id);
                let Some(outline) = font.outline_glyph(glyph) else {
                    continue; // a space
                };
                let b = outline.px_bounds();
                outline.draw(|gx, gy, coverage| {
                    let (x, y) = (
                        b.min.x as i32 + gx as i32 + dx,
                        b.min.y as i32 + gy as i32 + dy,
                    );
                    let (x, y) = turn.transform(x, y);
                    pixels.push(((pos.0 + x, pos.1 + y), coverage));
                });
            }
            for ((x, y), coverage) in pixels {
                if x >= 0 && y >= 0 && x < width as i32 && y < height as i32 {
                    let alpha = color.alpha * f64::from(coverage);
                    self.draw_pixel(
                        (x, y),
                        BackendColor {
                            alpha,
                            rgb: color.rgb,
                        },
                    )?;
                }
            }
            Ok(())
        }
    }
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

#[cfg(test)]
mod tests;

use super::*;

fn sample() -> Chart {
    Chart {
        title: "A1: <self-play> & \"quotes\"".into(),
        x_label: "iterations".into(),
        y_label: "probability".into(),
        series: vec![
            Series::new("defender up", vec![(0.0, 0.9), (5e5, 0.6), (1e6, 0.5)]),
            Series::dashed("invader right", vec![(0.0, 0.1), (1e6, 0.5)]),
        ],
        y_range: Some((0.0, 1.0)),
        reference_lines: vec![(0.25, "quarter".into())],
    }
}

fn svg_doc(svg: &str) -> roxmltree::Document<'_> {
    roxmltree::Document::parse(svg).expect("well-formed SVG")
}

/// The texts of the chart's SVG, trimmed.
fn texts(chart: &Chart) -> Vec<String> {
    let svg = chart.to_svg();
    svg_doc(&svg)
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or_default().trim().to_string())
        .collect()
}

/// The frame (x0, y0, x1, y1) in pixels: the box of the SVG's long black lines.
fn frame(chart: &Chart) -> (i32, i32, i32, i32) {
    let svg = chart.to_svg();
    let doc = svg_doc(&svg);
    let mut f = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
    for n in doc.descendants().filter(|n| n.has_tag_name("polyline")) {
        if n.attribute("stroke") != Some("#000000") {
            continue;
        }
        let pts: Vec<(i32, i32)> = n
            .attribute("points")
            .unwrap()
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        let (xs, ys): (Vec<i32>, Vec<i32>) = pts.iter().copied().unzip();
        let span = (xs.iter().max().unwrap() - xs.iter().min().unwrap())
            .max(ys.iter().max().unwrap() - ys.iter().min().unwrap());
        if span > 100 {
            f = (
                f.0.min(*xs.iter().min().unwrap()),
                f.1.min(*ys.iter().min().unwrap()),
                f.2.max(*xs.iter().max().unwrap()),
                f.3.max(*ys.iter().max().unwrap()),
            );
        }
    }
    assert!(f.2 - f.0 > 200 && f.3 - f.1 > 150, "frame {f:?}");
    f
}

fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("a size")];
    let info = reader.next_frame(&mut buf).expect("one frame");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn pixel(buf: &[u8], w: u32, x: i32, y: i32) -> RGBColor {
    let i = ((y as u32 * w + x as u32) * 3) as usize;
    RGBColor(buf[i], buf[i + 1], buf[i + 2])
}

/// Whether `p` is colour `c`, or nearly (an antialiased line's core).
fn near(p: RGBColor, c: RGBColor) -> bool {
    let d = |a: u8, b: u8| (i32::from(a) - i32::from(b)).abs();
    d(p.0, c.0) + d(p.1, c.1) + d(p.2, c.2) <= 40
}

/// Pixels of colour `c` (or nearly) inside the frame (its border included) and outside.
fn count_color(chart: &Chart, c: RGBColor) -> (usize, usize) {
    let (w, h, buf) = decode(&chart.to_png());
    let (x0, y0, x1, y1) = frame(chart);
    let (mut inside, mut outside) = (0, 0);
    for y in 0..h as i32 {
        for x in 0..w as i32 {
            if near(pixel(&buf, w, x, y), c) {
                if x >= x0 - 1 && x <= x1 + 1 && y >= y0 - 1 && y <= y1 + 1 {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
    }
    (inside, outside)
}

fn render_ok(chart: &Chart) {
    svg_doc(&chart.to_svg());
    let (w, h, _) = decode(&chart.to_png());
    assert_eq!((w, h), (WIDTH, HEIGHT));
}

#[test]
fn svg_is_well_formed_with_title_axes_legend_and_escaping() {
    let chart = sample();
    let t = texts(&chart);
    for want in [
        "A1: <self-play> & \"quotes\"",
        "iterations",
        "probability",
        "defender up",
        "invader right",
        "quarter",
        "0",
        "1",
        "200k",
        "1M",
    ] {
        assert!(t.iter().any(|s| s == want), "{want:?} not in {t:?}");
    }
    assert!(chart.to_svg().contains("&lt;self-play&gt; &amp;"));
}

#[test]
fn png_shows_every_series_inside_the_frame_and_in_the_legend() {
    let chart = sample();
    let png = chart.to_png();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    for (i, _) in chart.series.iter().enumerate() {
        let (inside, outside) = count_color(&chart, series_color(i));
        assert!(inside > 100, "series {i}: {inside} pixels in the frame");
        assert!(outside > 10, "series {i}: legend sample");
    }
    // Text is drawn with the embedded font: dark pixels in the title band.
    let (w, _, buf) = decode(&png);
    let dark = (0..36)
        .flat_map(|y| (0..w as i32).map(move |x| (x, y)))
        .filter(|&(x, y)| pixel(&buf, w, x, y).0 < 100)
        .count();
    assert!(dark > 200, "{dark} dark pixels in the title");
}

#[test]
fn lines_keep_their_width_at_every_angle() {
    // A horizontal and a vertical line: exactly two pixels across, all along.
    let chart = Chart {
        series: vec![
            Series::new("", vec![(0.0, 0.5), (10.0, 0.5)]),
            Series::new("", vec![(5.0, 0.0), (5.0, 1.0)]),
        ],
        y_range: Some((0.0, 1.0)),
        ..Chart::default()
    };
    let (w, _, buf) = decode(&chart.to_png());
    let (x0, y0, x1, y1) = frame(&chart);
    let blue = series_color(0);
    let vermillion = series_color(1);
    for x in (x0 + 5..x1 / 2 - 10).step_by(7) {
        let rows = (y0..=y1).filter(|&y| pixel(&buf, w, x, y) == blue).count();
        assert_eq!(rows, 2, "column {x}");
    }
    for y in (y0 + 5..y1 - 5).step_by(7) {
        let cols = (x0..=x1)
            .filter(|&x| pixel(&buf, w, x, y) == vermillion)
            .count();
        assert_eq!(cols, 2, "row {y}");
    }
}

#[test]
fn empty_chart_renders_empty_axes() {
    let chart = Chart::default();
    render_ok(&chart);
    let t = texts(&chart);
    assert!(
        t.iter().any(|s| s == "0") && t.iter().any(|s| s == "1"),
        "{t:?}"
    );
    let titled = Chart::new("Nothing yet", "x", "y");
    render_ok(&titled);
    assert!(texts(&titled).iter().any(|s| s == "Nothing yet"));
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
    // The single point, and the isolated first point of "gaps", show as dots.
    assert_eq!(chart.to_svg().matches("<circle").count(), 2);
    let (inside, _) = count_color(&chart, series_color(1));
    assert!(inside >= 9, "single point drawn with {inside} pixels");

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
        let (inside, _) = count_color(&chart, PALETTE[0]);
        assert!(inside > 0);
    }

    // Only NaN: the same as an empty chart.
    let chart = Chart {
        series: vec![Series::new("nan", vec![(nan, nan)])],
        reference_lines: vec![(nan, "nan".into())],
        y_range: Some((nan, 1.0)),
        ..Chart::default()
    };
    render_ok(&chart);
}

#[test]
fn lines_outside_a_fixed_range_stay_in_the_frame() {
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
        "no legend (empty label): nothing outside the frame"
    );
    let svg = chart.to_svg();
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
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
    assert_eq!(reversed.ranges().1, (0.0, 1.0));
    let flat = Chart {
        series: s,
        y_range: Some((0.5, 0.5)),
        ..Chart::default()
    };
    render_ok(&flat);
    let (lo, hi) = flat.ranges().1;
    assert!(lo < 0.2 && hi > 0.8, "fitted to the data: {lo}..{hi}");
}

#[test]
fn reference_lines_are_dashed_and_skipped_out_of_range() {
    let chart = Chart {
        series: vec![Series::new("v", vec![(0.0, 0.0), (10.0, 1.0)])],
        y_range: Some((0.0, 1.0)),
        reference_lines: vec![(0.25, "quarter".into()), (7.0, "off the chart".into())],
        ..Chart::default()
    };
    let t = texts(&chart);
    assert!(t.iter().any(|s| s == "quarter"));
    assert!(!t.iter().any(|s| s == "off the chart"));
    // In the PNG the row of 0.25 is grey for some of the frame's width, not all of it.
    let (w, _, buf) = decode(&chart.to_png());
    let (x0, y0, x1, y1) = frame(&chart);
    let row = y1 - ((y1 - y0) as f64 * 0.25).round() as i32;
    let best = (row - 2..=row + 2)
        .map(|y| {
            (x0..x1)
                .filter(|&x| pixel(&buf, w, x, y) == REFERENCE)
                .count()
        })
        .max()
        .unwrap();
    let len = (x1 - x0) as usize;
    assert!(best > len / 3 && best < len * 3 / 4, "{best} of {len}");
}

#[test]
fn tick_labels_are_short_and_exact() {
    assert_eq!(tick_label(0.25), "0.25");
    assert_eq!(tick_label(-4.0), "-4");
    assert_eq!(tick_label(6.5), "6.5");
    assert_eq!(tick_label(0.1 + 0.2), "0.3");
    assert_eq!(tick_label(-0.0), "0");
    assert_eq!(tick_label(1500.0), "1500");
    assert_eq!(tick_label(200_000.0), "200k");
    assert_eq!(tick_label(1e6), "1M");
    assert_eq!(tick_label(1_500_000.0), "1.5M");
    assert_eq!(tick_label(5e6), "5M");
}

#[test]
fn all_text_lies_inside_the_image() {
    let mut long = sample();
    long.title = "A rather long title that certainly needs more than one line to fit across \
                  the width of the image, and then some more words"
        .into();
    long.series.push(Series::dashed(
        "a legend label that is far too long for the legend column",
        vec![(0.0, 0.1), (1e6, 0.9)],
    ));
    long.series
        .push(Series::new("naïve ünïcode → ok", vec![(0.0, 0.3)]));
    for chart in [sample(), long] {
        render_ok(&chart);
        let mut svg = String::new();
        let area = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        register_font();
        let text = chart.to_svg();
        for n in svg_doc(&text)
            .descendants()
            .filter(|n| n.has_tag_name("text"))
        {
            if n.attribute("transform").is_some() {
                continue;
            }
            let s = n.text().unwrap_or_default().trim();
            let x: i32 = n.attribute("x").unwrap().parse().unwrap();
            let y: i32 = n.attribute("y").unwrap().parse().unwrap();
            let size = n.attribute("font-size").unwrap().parse::<f64>().unwrap() * 1.24;
            let w = text_width(&area, s, &text_style(size.round() as u32));
            let left = match n.attribute("text-anchor").unwrap() {
                "start" => x,
                "middle" => x - w / 2,
                _ => x - w,
            };
            assert!(
                left >= 0 && left + w <= WIDTH as i32,
                "{s:?} at {x} ({w} px)"
            );
            assert!(y >= 0 && y <= HEIGHT as i32, "{s:?} at y {y}");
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
    let mut colours: Vec<RGBColor> = (0..8).map(series_color).collect();
    colours.dedup();
    assert_eq!(colours.len(), 8);
    assert!(!colours.contains(&BACKGROUND) && !colours.contains(&GRID));
    for (i, c) in colours.iter().enumerate() {
        let (inside, outside) = count_color(&chart, *c);
        assert!(inside > 50, "series {i}");
        if *c != INK {
            assert!(outside > 0, "legend sample of series {i}");
        }
    }
    // More series than colours wrap around.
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
    let t = texts(&chart);
    assert!(t.iter().any(|s| s == "s0"));
    assert!(!t.iter().any(|s| s == "s39"));
    assert!(
        t.iter().any(|s| s.starts_with('+') && s.ends_with(" more")),
        "{t:?}"
    );
}

#[test]
fn many_points_stay_small() {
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
fn wrap_breaks_words_and_truncates() {
    let mut svg = String::new();
    let area = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
    register_font();
    let style = text_style(16);
    let width = |s: &str| text_width(&area, s, &style);
    let w = width("abcd");
    assert_eq!(
        wrap(&area, "ab cd efgh", &style, w, 3),
        ["ab", "cd", "efgh"]
    );
    assert_eq!(
        wrap(&area, "abcdefghij", &style, w, 3),
        ["abcd", "efgh", "ij"]
    );
    let cut = wrap(&area, "one two three four", &style, width("three"), 2);
    assert_eq!(cut.len(), 2);
    assert_eq!(cut[0], "one");
    assert!(cut[1].ends_with("..."), "{cut:?}");
    assert!(wrap(&area, "   ", &style, w, 2).is_empty());
    for line in wrap(&area, "a few words of text to wrap", &style, 60, 9) {
        assert!(width(&line) <= 60, "{line:?}");
    }
}

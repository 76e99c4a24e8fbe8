//! The reproduction's figures, read back from their SVG: each figure the report links
//! exists as SVG and PNG, and shows what the paper's experiment needs: its title, both axis
//! labels, every series in the legend and drawn in the frame in its legend colour, and the
//! exact value (Nash, or the best response) as a dashed line at that height on the y axis.
//!
//! The expected labels and values come from the rules and the paper (GAME.md, PAPER.md),
//! not from the program: on paper-2x2 the defender moves up or left and the invader down or
//! right, both Nash policies at s1 are 0.5/0.5; on paper-6x6 Nash play ends at distance 2,
//! and the best response to the random invader scores 6.59.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// The grey of reference lines.
const REFERENCE: &str = "#5A5A5A";

/// One `<text>` element.
#[derive(Debug)]
struct Text {
    text: String,
    x: f64,
    y: f64,
    anchor: String,
    rotated: bool,
}

/// One `<polyline>` element.
#[derive(Debug)]
struct Line {
    stroke: String,
    points: Vec<(f64, f64)>,
}

struct Figure {
    name: String,
    texts: Vec<Text>,
    lines: Vec<Line>,
}

fn number(s: &str) -> f64 {
    s.parse()
        .unwrap_or_else(|_| panic!("{s:?} is not a number"))
}

fn parse(name: &str, svg: &str) -> Figure {
    let doc = roxmltree::Document::parse(svg)
        .unwrap_or_else(|e| panic!("{name} is not well-formed XML: {e}"));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{name}");
    assert_eq!(root.attribute("width"), Some("720"), "{name}");
    assert_eq!(root.attribute("height"), Some("440"), "{name}");
    let mut texts = Vec::new();
    let mut lines = Vec::new();
    for node in root.descendants().filter(|n| n.is_element()) {
        let attr = |a: &str| node.attribute(a).unwrap_or_default();
        match node.tag_name().name() {
            "text" => texts.push(Text {
                text: node.text().unwrap_or_default().trim().to_string(),
                x: number(attr("x")),
                y: number(attr("y")),
                anchor: attr("text-anchor").to_string(),
                rotated: node.attribute("transform").is_some(),
            }),
            "polyline" => lines.push(Line {
                stroke: attr("stroke").to_ascii_uppercase(),
                points: attr("points")
                    .split_whitespace()
                    .map(|p| {
                        let (x, y) = p.split_once(',').expect("x,y");
                        (number(x), number(y))
                    })
                    .collect(),
            }),
            _ => {}
        }
    }
    Figure {
        name: name.to_string(),
        texts,
        lines,
    }
}

/// (left, top, right, bottom) of a set of points.
fn bounds(points: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64, f64) {
    points.fold(
        (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ),
        |(l, t, r, b), (x, y)| (l.min(x), t.min(y), r.max(x), b.max(y)),
    )
}

impl Figure {
    /// The frame: the box of the long black lines (the axes and their closing sides).
    fn frame(&self) -> (f64, f64, f64, f64) {
        let long = self.lines.iter().filter(|l| {
            let (l0, t, r, b) = bounds(l.points.iter().copied());
            l.stroke == "#000000" && (r - l0).max(b - t) > 100.0
        });
        let frame = bounds(long.flat_map(|l| l.points.iter().copied()));
        assert!(
            frame.2 - frame.0 > 300.0 && frame.3 - frame.1 > 200.0,
            "{}: frame {frame:?}",
            self.name
        );
        frame
    }

    fn has_text(&self, text: &str) -> bool {
        self.texts.iter().any(|t| t.text == text)
    }

    /// The pixel row of value `v` on the y axis, from two of its tick labels.
    fn row_of(&self, v: f64) -> f64 {
        let (left, ..) = self.frame();
        let ticks: Vec<(f64, f64)> = self
            .texts
            .iter()
            .filter(|t| t.anchor == "end" && !t.rotated && t.x < left)
            .map(|t| (number(&t.text), t.y))
            .collect();
        let (lo, hi) = (ticks.first().unwrap(), ticks.last().unwrap());
        assert!(
            ticks.len() >= 3 && lo.0 != hi.0,
            "{}: y ticks {ticks:?}",
            self.name
        );
        lo.1 + (v - lo.0) / (hi.0 - lo.0) * (hi.1 - lo.1)
    }

    /// The colour of the legend entry `label`: its sample line, left of it on its row.
    fn legend_color(&self, label: &str) -> String {
        let t = self
            .texts
            .iter()
            .find(|t| t.text == label && t.anchor == "start")
            .unwrap_or_else(|| panic!("{}: no legend entry {label:?}", self.name));
        let (_, _, right, _) = self.frame();
        let sample = self.lines.iter().find(|l| {
            let (l0, t0, r, b) = bounds(l.points.iter().copied());
            l0 > right && r < t.x && t0 >= t.y && b <= t.y + 20.0
        });
        sample
            .unwrap_or_else(|| panic!("{}: no line sample beside {label:?}", self.name))
            .stroke
            .clone()
    }

    /// Checks that the series `label` is in the legend and drawn inside the frame, and
    /// returns its colour.
    fn check_series(&self, label: &str) -> String {
        let color = self.legend_color(label);
        let (left, top, right, bottom) = self.frame();
        let drawn = self
            .lines
            .iter()
            .filter(|l| l.stroke == color)
            .flat_map(|l| l.points.iter())
            .filter(|(x, y)| *x >= left && *x <= right && *y >= top && *y <= bottom)
            .count();
        assert!(
            drawn >= 2,
            "{}: series {label:?} ({color}) is not drawn",
            self.name
        );
        color
    }

    /// Checks the dashed reference line `label` at `value`.
    fn check_reference(&self, label: &str, value: f64) {
        assert_eq!(
            self.legend_color(label),
            REFERENCE,
            "{}: {label}",
            self.name
        );
        let (left, _, right, _) = self.frame();
        // The dashes of this line: those on the row of `value` (a chart may have several
        // reference lines, one row each).
        let want = self.row_of(value);
        let dashes: Vec<&Line> = self
            .lines
            .iter()
            .filter(|l| l.stroke == REFERENCE && l.points.iter().all(|p| p.0 <= right))
            .filter(|l| {
                let (_, t, _, b) = bounds(l.points.iter().copied());
                ((t + b) / 2.0 - want).abs() <= 1.5
            })
            .collect();
        // Many short pieces on one row, spanning the frame.
        assert!(
            dashes.len() >= 10,
            "{}: {} dashes of {label} at row {want}",
            self.name,
            dashes.len()
        );
        let (l0, t, r, b) = bounds(dashes.iter().flat_map(|l| l.points.iter().copied()));
        assert!(b - t < 1.0, "{}: the dashes are not on one row", self.name);
        // From edge to edge, give or take one dash and its gap.
        assert!(
            l0 <= left + 12.0 && r >= right - 12.0,
            "{}: dashes {l0}..{r} in a frame {left}..{right}",
            self.name
        );
        let longest = dashes
            .iter()
            .map(|l| bounds(l.points.iter().copied()))
            .map(|(a, _, c, _)| c - a)
            .fold(0.0, f64::max);
        assert!(
            longest < 20.0,
            "{}: a dash {longest} px long is a line",
            self.name
        );
    }
}

fn reproduce(out: &Path) -> String {
    let status = Command::new(env!("CARGO_BIN_EXE_territory"))
        .args(["reproduce", "--quick", "--out"])
        .arg(out)
        .output()
        .expect("the binary runs");
    assert!(
        status.status.success(),
        "reproduce failed: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    std::fs::read_to_string(out.join("report.md")).expect("report.md")
}

#[test]
fn every_figure_shows_its_series_axes_and_exact_value() {
    let dir = tempfile::tempdir().unwrap();
    let report = reproduce(dir.path());

    // The figures the report links, each as SVG and PNG.
    let linked: BTreeSet<String> = report
        .split('`')
        .skip(1)
        .step_by(2)
        .filter_map(|s| s.strip_suffix(".svg"))
        .map(str::to_string)
        .collect();
    let expected: BTreeSet<String> = [
        "A1-policy",
        "A2-policy",
        "A3-minimax-q-policy",
        "A3-wolf-phc-policy",
        "B1-distance",
        "B2-distance",
        "B3-minimax-q-distance",
        "B3-wolf-phc-distance",
        "efficiency",
    ]
    .map(String::from)
    .into();
    assert_eq!(linked, expected, "figures linked from report.md");

    for name in &linked {
        let svg = std::fs::read_to_string(dir.path().join(format!("{name}.svg"))).unwrap();
        let png = std::fs::read(dir.path().join(format!("{name}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}.png");
        let fig = parse(name, &svg);
        if name == "efficiency" {
            // NashConv of every learner against iterations, both on log scales, with the
            // thresholds of the efficiency table dashed at their heights.
            assert!(fig.has_text("log10 iterations"), "{name}: x label");
            assert!(
                fig.texts
                    .iter()
                    .any(|t| t.text == "log10 NashConv over every start" && t.rotated),
                "{name}: y label"
            );
            let learners = [
                "minimax-q",
                "wolf-phc",
                "nash-q",
                "smooth-fp",
                "model-based",
            ];
            let colors: BTreeSet<String> = learners.iter().map(|l| fig.check_series(l)).collect();
            assert_eq!(colors.len(), learners.len(), "{name}: {colors:?}");
            for t in [0.1f64, 0.05, 0.01] {
                fig.check_reference(&format!("NashConv {t}"), t.log10());
            }
            continue;
        }
        let id = name
            .trim_end_matches("-policy")
            .trim_end_matches("-distance");
        assert!(
            fig.texts
                .iter()
                .any(|t| t.text.starts_with(&format!("{id}: "))),
            "{name}: no title starting with {id}"
        );
        assert!(fig.has_text("iterations"), "{name}: x label");
        if name.ends_with("-policy") {
            assert!(
                fig.texts
                    .iter()
                    .any(|t| t.text == "probability" && t.rotated),
                "{name}: y label"
            );
            // Every action of both roles at s1, in four different colours.
            let colors: BTreeSet<String> = [
                "defender up",
                "defender left",
                "invader down",
                "invader right",
            ]
            .iter()
            .map(|label| fig.check_series(label))
            .collect();
            assert_eq!(colors.len(), 4, "{name}: {colors:?}");
            fig.check_reference("Nash 0.5", 0.5);
        } else {
            assert!(
                fig.texts
                    .iter()
                    .any(|t| t.text == "average terminal distance" && t.rotated),
                "{name}: y label"
            );
            let seeds: Vec<&str> = fig
                .texts
                .iter()
                .map(|t| t.text.as_str())
                .filter(|t| t.starts_with("seed "))
                .collect();
            assert!(seeds.len() >= 2, "{name}: seeds {seeds:?}");
            let colors: BTreeSet<String> = seeds.iter().map(|s| fig.check_series(s)).collect();
            assert_eq!(colors.len(), seeds.len(), "{name}: {colors:?}");
            if name.starts_with("B3") {
                fig.check_reference("best response 6.59", 6.59);
            } else {
                fig.check_reference("Nash 2", 2.0);
            }
        }
    }
}

//! Figures: a few chart kinds over plotters, each written as PNG and SVG
//! from one description, with an embedded font (DejaVu Sans) so a fresh
//! machine needs no system fonts.

use crate::CliError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; a failure here would
        // only make the text fall back to nothing, which the PNG test sees.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A polyline.
    Line,
    /// A dashed polyline (predictions beside measured points).
    Dashed,
    /// Circles, with error bars when given.
    Points,
    /// Upward triangles (events).
    Events,
    /// A staircase (held values between steps).
    Step,
}

/// One series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub mark: Mark,
    /// Palette index (same index, same colour across panels).
    pub color: usize,
    pub points: Vec<(f64, f64)>,
    /// Vertical error bars: (low, high) per point.
    pub y_err: Option<Vec<(f64, f64)>>,
    /// Horizontal error bars: (low, high) per point.
    pub x_err: Option<Vec<(f64, f64)>>,
}

impl Series {
    pub fn new(
        label: impl Into<String>,
        mark: Mark,
        color: usize,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Series {
            label: label.into(),
            mark,
            color,
            points,
            y_err: None,
            x_err: None,
        }
    }
}

/// One panel: axes, labels and series.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Force y = 0 into the range.
    pub y_from_zero: bool,
    /// Where the legend goes.
    pub legend: Legend,
    /// Extra room above the data, as a fraction of its range (for the
    /// legend).
    pub headroom: f64,
}

/// Legend corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Legend {
    UpperRight,
    UpperLeft,
    LowerRight,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        series: Vec<Series>,
    ) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series,
            y_from_zero: false,
            legend: Legend::UpperRight,
            headroom: 0.0,
        }
    }
}

/// Tick labels: integers without decimals, no "-0", small numbers in
/// scientific notation, otherwise at most four decimals.
fn tick(v: f64) -> String {
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    if v == 0.0 {
        return "0".into();
    }
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round());
    }
    if v.abs() < 1e-3 || v.abs() >= 1e5 {
        return format!("{v:.2e}");
    }
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Colour-blind-safe palette (Okabe–Ito), then grey.
const PALETTE: [(u8, u8, u8); 8] = [
    (0, 114, 178),
    (213, 94, 0),
    (0, 158, 115),
    (204, 121, 167),
    (230, 159, 0),
    (86, 180, 233),
    (0, 0, 0),
    (120, 120, 120),
];

fn color(i: usize) -> RGBColor {
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    RGBColor(r, g, b)
}

/// Writes `stem.png` and `stem.svg`: the panels stacked vertically, each
/// `panel_height` pixels tall and `width` wide.
pub fn write_figure(
    stem: &Path,
    panels: &[Panel],
    width: u32,
    panel_height: u32,
) -> Result<(), CliError> {
    register_font();
    let size = (width, panel_height * panels.len() as u32);
    let err = |e: String| CliError::internal(format!("{}: drawing failed: {e}", stem.display()));
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let png_tmp = tmp_name(&png);
    let svg_tmp = tmp_name(&svg);
    {
        let root = BitMapBackend::new(&png_tmp, size).into_drawing_area();
        draw(&root, panels).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg_tmp, size).into_drawing_area();
        draw(&root, panels).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    for (t, p) in [(png_tmp, png), (svg_tmp, svg)] {
        std::fs::rename(&t, &p).map_err(|e| CliError::internal(format!("{}: {e}", p.display())))?;
    }
    Ok(())
}

fn tmp_name(p: &Path) -> std::path::PathBuf {
    let name = p
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Keep the extension last: the bitmap backend picks the format from it.
    p.with_file_name(format!(".tmp{}-{name}", std::process::id()))
}

/// Range of the finite values with 5 % padding on each side.
fn range(vals: impl Iterator<Item = f64>, from_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if from_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * hi.abs().max(1.0) {
        let d = 0.5 * hi.abs().max(1e-3);
        return (lo - d, hi + d);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let xs = p.series.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|q| q.0)
            .chain(s.x_err.iter().flatten().flat_map(|e| [e.0, e.1]))
    });
    let ys = p.series.iter().flat_map(|s| {
        s.points
            .iter()
            .map(|q| q.1)
            .chain(s.y_err.iter().flatten().flat_map(|e| [e.0, e.1]))
    });
    let (x0, x1) = range(xs, false);
    let (y0, mut y1) = range(ys, p.y_from_zero);
    y1 += p.headroom * (y1 - y0);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(74)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for s in &p.series {
        let c = color(s.color);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|q| q.0.is_finite() && q.1.is_finite())
            .collect();
        let legend_mark = s.mark;
        let anno = match s.mark {
            Mark::Line => chart.draw_series(LineSeries::new(pts, c.stroke_width(2)))?,
            Mark::Dashed => {
                chart.draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(2)))?
            }
            Mark::Step => {
                let mut st = Vec::with_capacity(2 * pts.len());
                for (i, &(x, y)) in pts.iter().enumerate() {
                    if i > 0 {
                        st.push((x, pts[i - 1].1));
                    }
                    st.push((x, y));
                }
                chart.draw_series(LineSeries::new(st, c.stroke_width(1)))?
            }
            Mark::Points => {
                if let Some(e) = &s.y_err {
                    chart.draw_series(
                        s.points.iter().zip(e).filter(|(q, _)| q.0.is_finite()).map(
                            |(&(x, y), &(lo, hi))| {
                                ErrorBar::new_vertical(x, lo, y, hi, c.stroke_width(1), 6)
                            },
                        ),
                    )?;
                }
                if let Some(e) = &s.x_err {
                    chart.draw_series(
                        s.points.iter().zip(e).filter(|(q, _)| q.1.is_finite()).map(
                            |(&(x, y), &(lo, hi))| {
                                ErrorBar::new_horizontal(y, lo, x, hi, c.stroke_width(1), 6)
                            },
                        ),
                    )?;
                }
                chart.draw_series(pts.iter().map(|&q| Circle::new(q, 4, c.filled())))?
            }
            Mark::Events => {
                chart.draw_series(pts.iter().map(|&q| TriangleMarker::new(q, 5, c.filled())))?
            }
        };
        if s.label.is_empty() {
            continue;
        }
        anno.label(s.label.clone())
            .legend(move |(x, y)| match legend_mark {
                Mark::Points => Circle::new((x + 10, y), 4, c.filled()).into_dyn(),
                Mark::Events => TriangleMarker::new((x + 10, y), 5, c.filled()).into_dyn(),
                Mark::Dashed => {
                    PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2)).into_dyn()
                }
                _ => PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)).into_dyn(),
            });
    }
    chart
        .configure_series_labels()
        .position(match p.legend {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
        })
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()?;
    Ok(())
}

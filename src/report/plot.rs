//! Figures shaped like the study's (plotters, PNG and SVG): (a) the ball position with the
//! beam ends `+/-L`, (b), (c) the altitudes with their references, (d), (e) the lift
//! deviations with their bounds; every run of an experiment overlaid, events marked.

use super::write_atomic;
use crate::control::InputBounds;
use crate::model::{StateLayout, Quantity};
use crate::sim::Run;
use crate::Real;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// Pixel size of every figure.
pub const FIGURE_SIZE: (u32, u32) = (1200, 1000);

/// Ball positions beyond this many half lengths are clipped (the ball keeps its course after
/// it leaves the beam; the interesting part is near the beam).
const BALL_CLIP: Real = 2.5;

/// What one figure shows.
pub struct Figure<'a> {
    /// Title above the panels.
    pub title: String,
    /// State layout of the runs.
    pub layout: StateLayout,
    /// Half beam length `L`, m.
    pub half_length: Real,
    /// Input bounds, N.
    pub bounds: &'a InputBounds,
    /// The runs, with their legend labels.
    pub runs: Vec<(&'a str, &'a Run)>,
    /// Times of the events, s (dashed vertical lines).
    pub events: Vec<Real>,
}

/// Line colours of the runs, in order.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font bytes are a valid TrueType file shipped with the crate.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// A figure that could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("figure: {0}")]
pub struct PlotError(String);

fn failed<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("{e:?}"))
}

/// Writes `<stem>.png` and `<stem>.svg` (each atomically); returns their paths.
pub fn write_figure(stem: &Path, fig: &Figure) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    let (w, h) = FIGURE_SIZE;
    let mut pixels = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        draw(&root, fig)?;
        root.present().map_err(failed)?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        draw(&root, fig)?;
        root.present().map_err(failed)?;
    }
    let image = image::RgbImage::from_raw(w, h, pixels)
        .ok_or_else(|| failed("pixel buffer of the wrong size"))?;
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(failed)?;
    let paths = [stem.with_extension("png"), stem.with_extension("svg")];
    write_atomic(&paths[0], png.get_ref()).map_err(failed)?;
    write_atomic(&paths[1], svg.as_bytes()).map_err(failed)?;
    Ok(paths.to_vec())
}

/// One panel: a caption, axis names, series `(label, colour, points)`, dashed guide lines
/// (horizontal at the given values) and the event times.
struct Panel<'a> {
    caption: String,
    /// Whether the runs' legend is drawn here (once per figure, in panel (a)).
    legend: bool,
    y_desc: String,
    series: Vec<(&'a str, RGBColor, Vec<(Real, Real)>)>,
    guides: Vec<Real>,
    references: Vec<Vec<(Real, Real)>>,
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(failed)?;
    let root = root
        .titled(&fig.title, ("sans-serif", 24))
        .map_err(failed)?;
    let rows = root.split_evenly((3, 1));
    let n = fig.layout.n_drones;
    let t_end = fig
        .runs
        .iter()
        .map(|(_, r)| r.final_time)
        .fold(0.0, Real::max)
        .max(1e-9);
    let ball = fig.layout.position(Quantity::BallPosition);
    let l = fig.half_length;
    let colour = |i: usize| PALETTE[i % PALETTE.len()];
    let held = |r: &Run, j: usize| {
        let ts = r.samples.get(1).map_or(t_end, |s| s.t) - r.samples.first().map_or(0.0, |s| s.t);
        r.samples
            .iter()
            .flat_map(|s| [(s.t, s.u[j]), (s.t + ts, s.u[j])])
            .collect::<Vec<_>>()
    };
    let mut panels: Vec<Panel> = vec![Panel {
        caption: "(a) ball position".into(),
        legend: true,
        y_desc: "x [m]".into(),
        series: fig
            .runs
            .iter()
            .enumerate()
            .map(|(i, (label, r))| {
                let pts = r
                    .samples
                    .iter()
                    .map(|s| (s.t, s.x[ball].clamp(-BALL_CLIP * l, BALL_CLIP * l)))
                    .collect();
                (*label, colour(i), pts)
            })
            .collect(),
        guides: vec![-l, l],
        references: vec![],
    }];
    let letter = |k: usize| (b'b' + k as u8) as char;
    for i in 0..n {
        let k = fig.layout.position(Quantity::Altitude(i));
        panels.push(Panel {
            caption: format!("({}) altitude of drone {}", letter(i), i + 1),
            legend: false,
            y_desc: format!("z{} [m]", i + 1),
            series: fig
                .runs
                .iter()
                .enumerate()
                .map(|(c, (label, r))| {
                    (
                        *label,
                        colour(c),
                        r.samples.iter().map(|s| (s.t, s.x[k])).collect(),
                    )
                })
                .collect(),
            guides: vec![],
            references: fig
                .runs
                .first()
                .map(|(_, r)| r.samples.iter().map(|s| (s.t, s.x_ref[k])).collect())
                .into_iter()
                .collect(),
        });
    }
    for j in 0..n {
        panels.push(Panel {
            caption: format!("({}) lift deviation of drone {}", letter(n + j), j + 1),
            legend: false,
            y_desc: format!("F{} [N]", j + 1),
            series: fig
                .runs
                .iter()
                .enumerate()
                .map(|(c, (label, r))| (*label, colour(c), held(r, j)))
                .collect(),
            guides: vec![fig.bounds.lower[j], fig.bounds.upper[j]],
            references: vec![],
        });
    }
    let mut areas = vec![rows[0].clone()];
    areas.extend(rows[1].split_evenly((1, n)));
    areas.extend(rows[2].split_evenly((1, n)));
    for (area, panel) in areas.iter().zip(&panels) {
        draw_panel(area, panel, t_end, &fig.events)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    t_end: Real,
    events: &[Real],
) -> Result<(), PlotError> {
    let values = p
        .series
        .iter()
        .flat_map(|(_, _, pts)| pts.iter().map(|q| q.1))
        .chain(p.guides.iter().copied())
        .chain(p.references.iter().flatten().map(|q| q.1))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    };
    let pad = 0.06 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(failed)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(p.y_desc.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(failed)?;
    let grey = RGBColor(110, 110, 110);
    for &g in &p.guides {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, g), (t_end, g)],
                8,
                5,
                grey.stroke_width(1),
            ))
            .map_err(failed)?;
    }
    for &t in events {
        chart
            .draw_series(DashedLineSeries::new(
                [(t, lo - pad), (t, hi + pad)],
                4,
                4,
                RGBColor(160, 160, 160).stroke_width(1),
            ))
            .map_err(failed)?;
    }
    for r in &p.references {
        chart
            .draw_series(DashedLineSeries::new(
                r.iter().copied(),
                10,
                5,
                BLACK.stroke_width(2),
            ))
            .map_err(failed)?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    for (label, colour, pts) in &p.series {
        let c = *colour;
        let drawn = chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(failed)?;
        if p.legend {
            drawn.label(*label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            });
        }
    }
    if !p.legend && p.references.is_empty() {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(grey)
        .draw()
        .map_err(failed)?;
    Ok(())
}

//! Drawing a [`FigureData`] with plotters: PNG (bitmap), SVG and PDF (the vector backend
//! of [`super::vector`], text as glyph outlines of the embedded typeface, DejaVu Sans).
//! One drawing routine serves the three formats, so they show the same figure.

use super::figure::{Dash, FigureData, LineStyle, Panel, Rgb};
use super::vector::{Drawing, VectorBackend};
use super::write_atomic;
use crate::Real;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// Width of every figure, px.
pub const FIGURE_WIDTH: u32 = 1200;
/// Height of the title band, with room for two lines of legend, px.
const TITLE_HEIGHT: u32 = 94;
/// Height of the first row (the ball), px.
const FIRST_ROW: u32 = 340;
/// Height of every further row, px.
const ROW: u32 = 250;

/// Pixel size of a figure of the usual five rows (ball, altitudes, forces, cable angles,
/// tilt) with a legend of one or two lines; [`figure_size`] gives any figure's.
pub const FIGURE_SIZE: (u32, u32) = (FIGURE_WIDTH, TITLE_HEIGHT + FIRST_ROW + 4 * ROW);

/// Pixel size of `fig`.
pub fn figure_size(fig: &FigureData) -> (u32, u32) {
    let rows = fig.rows.len().max(1) as u32;
    (
        FIGURE_WIDTH,
        header_height(&fig.legend) + FIRST_ROW + (rows - 1) * ROW,
    )
}

/// Height of a further line of the legend, px.
const LEGEND_LINE: u32 = 22;

/// Width a legend entry takes, px: the line sample, the label (estimated from its length
/// at the legend's size, so the layout does not depend on a backend) and a gap.
fn legend_width(label: &str) -> i32 {
    34 + label.chars().count() as i32 * 8 + 22
}

/// The legend's entries, line by line, each line at most the figure's width less margins.
fn legend_lines(legend: &[(String, LineStyle)]) -> Vec<Vec<usize>> {
    let max = FIGURE_WIDTH as i32 - 60;
    let mut lines: Vec<Vec<usize>> = vec![];
    let mut width = 0;
    for (i, (label, _)) in legend.iter().enumerate() {
        let w = legend_width(label);
        match lines.last_mut() {
            Some(line) if width + w <= max => {
                line.push(i);
                width += w;
            }
            _ => {
                lines.push(vec![i]);
                width = w;
            }
        }
    }
    lines
}

/// A file format of a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Bitmap.
    Png,
    /// Vector, text as outlines.
    Svg,
    /// Vector, one page, text as outlines.
    Pdf,
}

impl Format {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
            Format::Pdf => "pdf",
        }
    }
}

/// The figures' typeface.
fn font() -> &'static [u8] {
    dejavu::sans::regular()
}

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font bytes are a valid TrueType file shipped with the crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, font());
    });
}

/// A figure that could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("figure: {0}")]
pub struct PlotError(String);

impl PlotError {
    /// An error with `message`.
    pub fn new(message: impl Into<String>) -> Self {
        PlotError(message.into())
    }
}

impl From<super::figure::FigureError> for PlotError {
    fn from(e: super::figure::FigureError) -> Self {
        PlotError(e.to_string())
    }
}

fn failed<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError(format!("{e:?}"))
}

/// A drawing that any plotters backend can paint: what [`render_painting`] turns into a
/// PNG, SVG or PDF file (the figures' typeface, text as outlines in the vector formats).
pub trait Painting {
    /// Size, px.
    fn size(&self) -> (u32, u32);
    /// Paints on `root` (the whole canvas).
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>;
}

impl Painting for FigureData {
    fn size(&self) -> (u32, u32) {
        figure_size(self)
    }
    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        draw(root, self)
    }
}

/// `fig` in `format`, as the bytes of the file.
pub fn render(fig: &FigureData, format: Format) -> Result<Vec<u8>, PlotError> {
    render_painting(fig, format)
}

/// Any [`Painting`] in `format`, as the bytes of the file: the one path every colift
/// figure takes to a file.
pub fn render_painting(p: &impl Painting, format: Format) -> Result<Vec<u8>, PlotError> {
    register_font();
    let (w, h) = p.size();
    match format {
        Format::Png => {
            let mut pixels = vec![0u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
                p.paint(&root)?;
                root.present().map_err(failed)?;
            }
            let image = image::RgbImage::from_raw(w, h, pixels)
                .ok_or_else(|| failed("pixel buffer of the wrong size"))?;
            let mut png = std::io::Cursor::new(Vec::new());
            image
                .write_to(&mut png, image::ImageFormat::Png)
                .map_err(failed)?;
            Ok(png.into_inner())
        }
        Format::Svg | Format::Pdf => {
            let mut drawing = Drawing::new((w, h), font()).map_err(failed)?;
            {
                let root = VectorBackend::new(&mut drawing).into_drawing_area();
                p.paint(&root)?;
                root.present().map_err(failed)?;
            }
            Ok(match format {
                Format::Svg => drawing.svg().into_bytes(),
                _ => drawing.pdf(),
            })
        }
    }
}

/// Writes `<stem>.<ext>` for every format (each atomically); returns their paths.
pub fn write_figure(
    stem: &Path,
    fig: &FigureData,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    write_painting(stem, fig, formats)
}

/// [`write_figure`] for any [`Painting`].
pub fn write_painting(
    stem: &Path,
    p: &impl Painting,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    let mut paths = vec![];
    for &f in formats {
        let bytes = render_painting(p, f)?;
        let mut name = stem.as_os_str().to_owned();
        name.push(".");
        name.push(f.extension());
        let path = PathBuf::from(name);
        write_atomic(&path, &bytes).map_err(failed)?;
        paths.push(path);
    }
    Ok(paths)
}

fn rgb((r, g, b): Rgb) -> RGBColor {
    RGBColor(r, g, b)
}

/// A tick label without useless decimals: the value rounded to 6 significant decimals in
/// its shortest form (`5`, `0.5`, `-35`, not `5.0` or `0.30000000000000004`).
pub fn tick(v: Real) -> String {
    tick_on(v, v.abs())
}

/// A tick label on an axis spanning `span`: rounded to a millionth of the span, so a tick
/// at round-off from zero reads `0`.
fn tick_on(v: Real, span: Real) -> String {
    let span = if span.is_finite() && span > 0.0 {
        span
    } else {
        1.0
    };
    let scale = 10f64.powi(6 - span.log10().floor() as i32);
    let r = (v * scale).round() / scale;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Height of the title band with `legend`, px.
pub(crate) fn header_height(legend: &[(String, LineStyle)]) -> u32 {
    TITLE_HEIGHT + (legend_lines(legend).len().max(2) as u32 - 2) * LEGEND_LINE
}

/// Draws the title and, centred under it on as many lines as it needs, the legend (a
/// sample of each line, then its label); returns the area below.
pub(crate) fn header<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title_text: &str,
    legend: &[(String, LineStyle)],
) -> Result<DrawingArea<DB, Shift>, PlotError> {
    let (w, _) = root.dim_in_pixel();
    let (title, body) = root.split_vertically(header_height(legend));
    title
        .draw(&Text::new(
            title_text,
            ((w / 2) as i32, 20),
            ("sans-serif", 22).into_font().color(&BLACK).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ),
            ),
        ))
        .map_err(failed)?;
    let font = ("sans-serif", 14).into_font();
    for (row, line) in legend_lines(legend).iter().enumerate() {
        let total: i32 = line.iter().map(|&i| legend_width(&legend[i].0)).sum();
        let mut x = (w as i32 - total) / 2;
        let y = 52 + row as i32 * LEGEND_LINE as i32;
        for &i in line {
            let (label, style) = &legend[i];
            let c = rgb(style.colour);
            let segments: Vec<(i32, i32)> = match style.dash {
                Dash::Solid => vec![(0, 28)],
                Dash::Dashed => vec![(0, 10), (16, 28)],
                Dash::Dotted => vec![(0, 3), (8, 11), (16, 19), (24, 27)],
            };
            for (a, b) in segments {
                title
                    .draw(&PathElement::new(
                        vec![(x + a, y), (x + b, y)],
                        c.stroke_width(style.width),
                    ))
                    .map_err(failed)?;
            }
            title
                .draw(&Text::new(
                    label.as_str(),
                    (x + 34, y),
                    font.color(&BLACK)
                        .pos(plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Left,
                            plotters::style::text_anchor::VPos::Center,
                        )),
                ))
                .map_err(failed)?;
            x += legend_width(label);
        }
    }
    Ok(body)
}

/// A panel's chart and its mesh, as every figure draws them: caption, margins, tick labels
/// without useless decimals, light grid, the figures' text sizes.
pub(crate) fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    (x0, x1): (Real, Real),
    (y0, y1): (Real, Real),
    (x_desc, y_desc): (&str, &str),
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, PlotError> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(58)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(failed)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| tick_on(*v, x1 - x0))
        .y_label_formatter(&|v| tick_on(*v, y1 - y0))
        .x_labels(8)
        .y_labels(6)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(failed)?;
    Ok(chart)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &FigureData,
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(failed)?;
    let body = header(root, &fig.title, &fig.legend)?;
    let mut rest = body;
    for (r, row) in fig.rows.iter().enumerate() {
        let height = if r == 0 { FIRST_ROW } else { ROW };
        let (this, below) = rest.split_vertically(height);
        rest = below;
        let cells = this.split_evenly((1, row.len().max(1)));
        for (area, panel) in cells.iter().zip(row) {
            draw_panel(area, panel, fig)?;
        }
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    fig: &FigureData,
) -> Result<(), PlotError> {
    let (t0, t1) = fig.t_range;
    let values = p
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|q| q.1))
        .chain(p.guides.iter().map(|g| g.value))
        .chain(p.markers.iter().map(|m| m.y))
        .chain(
            p.bands
                .iter()
                .flat_map(|b| b.points.iter().flat_map(|q| [q.1, q.2])),
        )
        .filter(|v| v.is_finite());
    let (lo, hi) = match p.y_range {
        Some(r) => r,
        None => values.fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        }),
    };
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 1.0, lo + 1.0)
    } else {
        (-1.0, 1.0)
    };
    // Room above for the legend and the event labels.
    let top_room = if p.event_labels { 0.30 } else { 0.08 };
    let bottom_room = if p.guides.is_empty() { 0.06 } else { 0.12 };
    let (ylo, yhi) = (lo - bottom_room * (hi - lo), hi + top_room * (hi - lo));
    let mut chart = chart(
        area,
        &p.caption,
        (t0, t1),
        (ylo, yhi),
        ("t [s]", p.y_label.as_str()),
    )?;
    // Light enough that the shades of several runs overlapping stay readable.
    let shade_alpha = if p
        .shades
        .iter()
        .map(|s| s.colour)
        .collect::<std::collections::BTreeSet<_>>()
        .len()
        > 2
    {
        0.05
    } else {
        0.10
    };
    for s in &p.shades {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(s.from, ylo), (s.to, yhi)],
                rgb(s.colour).mix(shade_alpha).filled(),
            )))
            .map_err(failed)?;
    }
    for b in &p.bands {
        let pts: Vec<(Real, Real)> = b
            .points
            .iter()
            .map(|q| (q.0, q.2))
            .chain(b.points.iter().rev().map(|q| (q.0, q.1)))
            .filter(|q| q.0.is_finite() && q.1.is_finite())
            .map(|(t, y)| (t, y.clamp(ylo, yhi)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                pts,
                rgb(b.colour).mix(0.22).filled(),
            )))
            .map_err(failed)?;
    }
    let grey = RGBColor(120, 120, 120);
    let event_grey = RGBColor(150, 150, 150);
    // Event lines, with labels staggered so neighbours do not overlap.
    let mut levels: Vec<i32> = vec![];
    for e in &fig.events {
        chart
            .draw_series(DashedLineSeries::new(
                [(e.t, ylo), (e.t, yhi)],
                4,
                4,
                event_grey.stroke_width(1),
            ))
            .map_err(failed)?;
        if p.event_labels {
            let (x, _) = chart.backend_coord(&(e.t, yhi));
            let text = format!("{} s: {}", tick(e.t), e.label);
            let width = (text.chars().count() as i32) * 7 + 8;
            let level = match levels.iter().position(|&right| right < x) {
                Some(i) => i,
                None => {
                    levels.push(i32::MIN);
                    levels.len() - 1
                }
            };
            levels[level] = x + width;
            let (right, _) = chart.backend_coord(&(t1, yhi));
            // A label that would leave the panel is written to the left of its line.
            let (dx, h_pos) = if x + width > right {
                (-3, plotters::style::text_anchor::HPos::Right)
            } else {
                (3, plotters::style::text_anchor::HPos::Left)
            };
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((e.t, yhi))
                        + Text::new(
                            text,
                            (dx, 3 + 15 * level as i32),
                            ("sans-serif", 12)
                                .into_font()
                                .color(&RGBColor(70, 70, 70))
                                .pos(plotters::style::text_anchor::Pos::new(
                                    h_pos,
                                    plotters::style::text_anchor::VPos::Top,
                                )),
                        ),
                ))
                .map_err(failed)?;
        }
    }
    for g in &p.guides {
        chart
            .draw_series(DashedLineSeries::new(
                [(t0, g.value), (t1, g.value)],
                8,
                5,
                grey.stroke_width(1),
            ))
            .map_err(failed)?;
        let above = g.value >= 0.0;
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((t1, g.value))
                    + Text::new(
                        g.label.clone(),
                        (-4, if above { -16 } else { 3 }),
                        ("sans-serif", 12)
                            .into_font()
                            .color(&RGBColor(80, 80, 80))
                            .pos(plotters::style::text_anchor::Pos::new(
                                plotters::style::text_anchor::HPos::Right,
                                plotters::style::text_anchor::VPos::Top,
                            )),
                    ),
            ))
            .map_err(failed)?;
    }
    for s in &p.series {
        let style = s.style;
        let stroke = rgb(style.colour).stroke_width(style.width);
        let pts = s.points.iter().copied();
        match style.dash {
            Dash::Solid => chart.draw_series(LineSeries::new(pts, stroke)),
            Dash::Dashed => chart.draw_series(DashedLineSeries::new(pts, 10, 6, stroke)),
            Dash::Dotted => chart.draw_series(DashedLineSeries::new(pts, 2, 4, stroke)),
        }
        .map_err(failed)?;
    }
    // Crossing markers; labels of neighbours on one side are stacked so none overlap.
    let mut markers: Vec<&super::figure::Marker> = p.markers.iter().collect();
    markers.sort_by(|a, b| a.t.total_cmp(&b.t));
    let mut sides: [Vec<i32>; 2] = [vec![], vec![]];
    for m in markers {
        let c = rgb(m.colour);
        let above = m.y >= 0.0;
        let (x, _) = chart.backend_coord(&(m.t, m.y));
        let width = m.label.chars().count() as i32 * 7 + 10;
        let levels = &mut sides[usize::from(above)];
        let level = match levels.iter().position(|&right| right < x) {
            Some(i) => i,
            None => {
                levels.push(i32::MIN);
                levels.len() - 1
            }
        };
        levels[level] = x + width;
        let dy = if above {
            -20 - 14 * level as i32
        } else {
            7 + 14 * level as i32
        };
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((m.t, m.y))
                    + Circle::new((0, 0), 5, c.filled())
                    + Circle::new((0, 0), 5, BLACK.stroke_width(1))
                    + Text::new(
                        m.label.clone(),
                        (6, dy),
                        ("sans-serif", 12).into_font().color(&c),
                    ),
            ))
            .map_err(failed)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_carry_no_useless_decimals() {
        assert_eq!(tick(5.0), "5");
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(-35.0), "-35");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(12.5), "12.5");
        // Round-off from zero on an axis of span 0.08 reads as zero.
        assert_eq!(tick_on(6.9e-18, 0.08), "0");
        assert_eq!(tick_on(-0.02, 0.08), "-0.02");
    }
}

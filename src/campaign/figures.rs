//! Campaign figures (feature `plot`; without it [`write()`] writes nothing): per run, the
//! percentile envelopes (5-95 % band, median line) of the ball position and the altitudes
//! over time (`envelope-<run>.svg/.png`), and the ECDFs of the key metrics with every run
//! overlaid (`ecdf.svg/.png`).

use super::report::CampaignReport;
use super::table::CampaignMeta;
use super::SampleResult;
use std::path::{Path, PathBuf};

/// A figure that could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("campaign figure: {0}")]
pub struct FigureError(pub String);

/// Writes the campaign's figures into `dir` (created); returns the files written.
#[cfg(not(feature = "plot"))]
pub fn write(
    _dir: &Path,
    _meta: &CampaignMeta,
    _report: &CampaignReport,
    _results: &[SampleResult],
) -> Result<Vec<PathBuf>, FigureError> {
    Ok(vec![])
}

/// Writes the campaign's figures into `dir` (created); returns the files written.
#[cfg(feature = "plot")]
pub fn write(
    dir: &Path,
    meta: &CampaignMeta,
    report: &CampaignReport,
    results: &[SampleResult],
) -> Result<Vec<PathBuf>, FigureError> {
    draw::write(dir, meta, report, results)
}

#[cfg(feature = "plot")]
mod draw {
    use super::super::report::KEY_METRICS;
    use super::*;
    use crate::report::write_atomic;
    use crate::Real;
    use plotters::coord::Shift;
    use plotters::prelude::*;

    const SIZE: (u32, u32) = (1200, 900);
    /// The colour of each run: the one every colour figure gives its controller
    /// ([`crate::report::figure::run_styles`]).
    fn colours(meta: &CampaignMeta) -> Vec<RGBColor> {
        let limits = crate::scenario::WorkLimits::unlimited();
        let styles = match meta.scenario.to_scenario_with(&limits) {
            Ok(sc) => {
                let specs: Vec<_> = sc.runs.iter().map(|r| &r.controller).collect();
                crate::report::figure::run_styles(&specs)
            }
            // The campaign ran this scenario, so it converts; keep a colour per run anyway.
            Err(_) => vec![],
        };
        (0..meta.scenario.runs.len())
            .map(|i| match styles.get(i) {
                Some(s) => RGBColor(s.colour.0, s.colour.1, s.colour.2),
                None => RGBColor(90, 90, 90),
            })
            .collect()
    }

    fn failed<E: std::fmt::Debug>(e: E) -> FigureError {
        FigureError(format!("{e:?}"))
    }

    /// The figures' typeface, the one every colift figure uses.
    fn register_font() {
        crate::report::register_font();
    }

    /// Draws `paint` to `<stem>.png` and `<stem>.svg`.
    fn both(
        stem: &Path,
        paint: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), FigureError>,
        paint_png: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), FigureError>,
    ) -> Result<Vec<PathBuf>, FigureError> {
        let (w, h) = SIZE;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            paint(&root)?;
            root.present().map_err(failed)?;
        }
        let mut pixels = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
            paint_png(&root)?;
            root.present().map_err(failed)?;
        }
        let image = image::RgbImage::from_raw(w, h, pixels).ok_or_else(|| failed("buffer size"))?;
        let mut png = std::io::Cursor::new(Vec::new());
        image
            .write_to(&mut png, image::ImageFormat::Png)
            .map_err(failed)?;
        let paths = [stem.with_extension("png"), stem.with_extension("svg")];
        write_atomic(&paths[0], png.get_ref()).map_err(failed)?;
        write_atomic(&paths[1], svg.as_bytes()).map_err(failed)?;
        Ok(paths.to_vec())
    }

    fn range(values: impl Iterator<Item = Real>) -> (Real, Real) {
        let (lo, hi) = values
            .filter(|v| v.is_finite())
            .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            return (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(1e-3);
        (lo - pad, hi + pad)
    }

    fn envelope<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        report: &CampaignReport,
        run: &str,
        colour: RGBColor,
        half_length: Real,
    ) -> Result<(), FigureError> {
        root.fill(&WHITE).map_err(failed)?;
        let root = root
            .titled(
                &format!(
                    "{}: {run}, 5-95 % envelope over {} samples",
                    report.scenario, report.envelope_samples
                ),
                ("sans-serif", 22),
            )
            .map_err(failed)?;
        let envs: Vec<_> = report.envelopes.iter().filter(|e| e.run == run).collect();
        let panels = root.split_evenly((envs.len().max(1), 1));
        for (e, area) in envs.iter().zip(panels.iter()) {
            let t_end = e.t.last().copied().unwrap_or(1.0).max(1e-9);
            let (mut lo, mut hi) = range(e.p5.iter().chain(e.p95.iter()).copied());
            if e.quantity == "x" {
                (lo, hi) = (
                    lo.max(-2.5 * half_length).min(-1.1 * half_length),
                    hi.min(2.5 * half_length).max(1.1 * half_length),
                );
            }
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_end, lo..hi)
                .map_err(failed)?;
            chart
                .configure_mesh()
                .x_label_formatter(&|v| crate::report::tick(*v))
                .y_label_formatter(&|v| crate::report::tick(*v))
                .x_desc("t [s]")
                .y_desc(format!("{} [m]", e.quantity))
                .draw()
                .map_err(failed)?;
            let band: Vec<(Real, Real)> =
                e.t.iter()
                    .zip(&e.p95)
                    .map(|(&t, &v)| (t, v.clamp(lo, hi)))
                    .chain(
                        e.t.iter()
                            .zip(&e.p5)
                            .rev()
                            .map(|(&t, &v)| (t, v.clamp(lo, hi))),
                    )
                    .filter(|p| p.1.is_finite())
                    .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band,
                    colour.mix(0.25).filled(),
                )))
                .map_err(failed)?;
            chart
                .draw_series(LineSeries::new(
                    e.t.iter()
                        .zip(&e.p50)
                        .filter(|p| p.1.is_finite())
                        .map(|(&t, &v)| (t, v.clamp(lo, hi))),
                    colour.stroke_width(2),
                ))
                .map_err(failed)?;
            if e.quantity == "x" {
                for b in [-half_length, half_length] {
                    chart
                        .draw_series(LineSeries::new([(0.0, b), (t_end, b)], BLACK.mix(0.6)))
                        .map_err(failed)?;
                }
            }
        }
        Ok(())
    }

    fn ecdf<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        report: &CampaignReport,
        results: &[SampleResult],
        runs: &[String],
        colours: &[RGBColor],
    ) -> Result<(), FigureError> {
        root.fill(&WHITE).map_err(failed)?;
        let root = root
            .titled(
                &format!(
                    "{}: empirical CDFs over {} samples",
                    report.scenario,
                    results.len()
                ),
                ("sans-serif", 22),
            )
            .map_err(failed)?;
        let metrics = &KEY_METRICS[..6];
        let panels = root.split_evenly((3, 2));
        for (m, area) in metrics.iter().zip(panels.iter()) {
            let j = super::super::table::metric_index(m);
            let columns: Vec<Vec<Real>> = (0..runs.len())
                .map(|i| {
                    let mut v: Vec<Real> = results
                        .iter()
                        .filter_map(|r| r.rows[i].values[j])
                        .filter(|v| v.is_finite())
                        .collect();
                    v.sort_by(|a, b| a.total_cmp(b));
                    v
                })
                .collect();
            let (lo, hi) = range(columns.iter().flatten().copied());
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(40)
                .build_cartesian_2d(lo..hi, 0.0..1.0)
                .map_err(failed)?;
            chart
                .configure_mesh()
                .x_label_formatter(&|v| crate::report::tick(*v))
                .y_label_formatter(&|v| crate::report::tick(*v))
                .x_desc(m.to_string())
                .y_desc("P")
                .draw()
                .map_err(failed)?;
            for (i, v) in columns.iter().enumerate() {
                let n = v.len().max(1) as Real;
                let colour = colours[i];
                chart
                    .draw_series(LineSeries::new(
                        v.iter()
                            .enumerate()
                            .flat_map(|(k, &x)| [(x, k as Real / n), (x, (k + 1) as Real / n)]),
                        colour.stroke_width(2),
                    ))
                    .map_err(failed)?
                    .label(runs[i].clone())
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(failed)?;
        }
        Ok(())
    }

    pub fn write(
        dir: &Path,
        meta: &CampaignMeta,
        report: &CampaignReport,
        results: &[SampleResult],
    ) -> Result<Vec<PathBuf>, FigureError> {
        register_font();
        std::fs::create_dir_all(dir).map_err(failed)?;
        let runs = meta.runs();
        let l = meta.scenario.params.half_length;
        let mut out = vec![];
        let colours = colours(meta);
        for (run, &colour) in runs.iter().zip(&colours) {
            if report.envelope_samples == 0 {
                break;
            }
            out.extend(both(
                &dir.join(format!("envelope-{run}")),
                &|a| envelope(a, report, run, colour, l),
                &|a| envelope(a, report, run, colour, l),
            )?);
        }
        if !results.is_empty() {
            out.extend(both(
                &dir.join("ecdf"),
                &|a| ecdf(a, report, results, &runs, &colours),
                &|a| ecdf(a, report, results, &runs, &colours),
            )?);
        }
        Ok(out)
    }
}

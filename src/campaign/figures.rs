//! Campaign figures (feature `plot`; without it [`write()`] writes nothing), drawn by
//! colift's figure layer ([`crate::report::figure`], [`crate::report::render_painting`]):
//! the same typeface (embedded; SVG and PDF carry their text as glyph outlines, no font
//! request), colours by controller, tick labels and panel styles as every run figure.
//!
//! * `envelope.png`, `.svg`: the percentile envelopes of the ball position and the
//!   altitudes over time, every run overlaid in its controller's colour: the 5-95 % band
//!   filled, the median (50 %) a line; the beam ends `+/-L` and the scenario's events
//!   labelled as in a run figure.
//! * `ecdf.png`, `.svg`: the empirical CDFs `F(v) = #{samples <= v} / N` of the key metrics,
//!   every run overlaid, as steps, from the report's quantile sketches
//!   ([`super::ReportBuilder::ecdf`]): every value up to [`super::report::ECDF_POINTS`]
//!   samples, above that many values at evenly spaced ranks (the title says so).

use super::report::{CampaignReport, Ecdf};
use super::table::CampaignMeta;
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
    _ecdf: &Ecdf,
) -> Result<Vec<PathBuf>, FigureError> {
    Ok(vec![])
}

/// Writes the campaign's figures into `dir` (created); returns the files written.
#[cfg(feature = "plot")]
pub fn write(
    dir: &Path,
    meta: &CampaignMeta,
    report: &CampaignReport,
    ecdf: &Ecdf,
) -> Result<Vec<PathBuf>, FigureError> {
    draw::write(dir, meta, report, ecdf)
}

#[cfg(feature = "plot")]
mod draw {
    use super::super::report::{Envelope, KEY_METRICS};
    use super::super::table::{metric_index, METRICS};
    use super::Ecdf;
    use super::*;
    use crate::report::figure::{
        event_marks, run_styles, Band, Dash, FigureData, Guide, LineStyle, Panel, Series, BALL_CLIP,
    };
    use crate::report::{write_painting, Format, Painting, PlotError};
    use crate::scenario::Scenario;
    use crate::Real;
    use plotters::coord::Shift;
    use plotters::prelude::*;

    /// The formats every campaign figure is written in.
    const FORMATS: [Format; 2] = [Format::Png, Format::Svg];

    fn failed<E: std::fmt::Display>(e: E) -> FigureError {
        FigureError(e.to_string())
    }

    /// The campaign's scenario and the line style of each run (its controller's colour).
    fn scenario_and_styles(meta: &CampaignMeta) -> (Option<Scenario>, Vec<LineStyle>) {
        let limits = crate::scenario::WorkLimits::unlimited();
        match meta.scenario.to_scenario_with(&limits) {
            Ok(sc) => {
                let specs: Vec<_> = sc.runs.iter().map(|r| &r.controller).collect();
                let styles = run_styles(&specs);
                (Some(sc), styles)
            }
            // The campaign ran this scenario, so it converts; keep a style per run anyway.
            Err(_) => (
                None,
                vec![
                    LineStyle {
                        colour: (90, 90, 90),
                        dash: Dash::Solid,
                        width: 2,
                    };
                    meta.scenario.runs.len()
                ],
            ),
        }
    }

    /// The axis name of a series quantity (`x [m]`, `z1 [m]`).
    fn quantity_label(q: &str) -> String {
        format!("{q} [m]")
    }

    /// The envelope figure: one panel for the ball, then one row of the altitudes (and a
    /// row for any further quantity), every run's band and median in its colour.
    pub fn envelope_figure(
        meta: &CampaignMeta,
        report: &CampaignReport,
        styles: &[LineStyle],
        sc: Option<&Scenario>,
    ) -> FigureData {
        let l = meta.scenario.params.half_length;
        let runs = meta.runs();
        let quantities = meta.series_names();
        let t_end = report
            .envelopes
            .iter()
            .filter_map(|e| e.t.last().copied())
            .fold(0.0, Real::max)
            .max(1e-9);
        let of = |run: &str, q: &str| -> Option<&Envelope> {
            report
                .envelopes
                .iter()
                .find(|e| e.run == run && e.quantity == q)
        };
        let panel = |caption: String, q: &str| -> Panel {
            let mut p = Panel {
                caption,
                y_label: quantity_label(q),
                series: vec![],
                guides: vec![],
                event_labels: q == "x",
                shades: vec![],
                markers: vec![],
                y_range: None,
                bands: vec![],
            };
            let clip = |v: Real| {
                if q == "x" {
                    v.clamp(-BALL_CLIP * l, BALL_CLIP * l)
                } else {
                    v
                }
            };
            for (run, style) in runs.iter().zip(styles) {
                let Some(e) = of(run, q) else { continue };
                p.bands.push(Band {
                    colour: style.colour,
                    points: (0..e.t.len())
                        .filter(|&k| e.p5[k].is_finite() && e.p95[k].is_finite())
                        .map(|k| (e.t[k], clip(e.p5[k]), clip(e.p95[k])))
                        .collect(),
                });
                p.series.push(Series {
                    style: *style,
                    points: (0..e.t.len())
                        .filter(|&k| e.p50[k].is_finite())
                        .map(|k| (e.t[k], clip(e.p50[k])))
                        .collect(),
                });
            }
            if q == "x" {
                p.guides = vec![
                    Guide {
                        value: l,
                        label: format!("+L = {} m (beam end)", crate::report::figure::short(l, 4)),
                    },
                    Guide {
                        value: -l,
                        label: format!("-L = {} m", crate::report::figure::short(-l, 4)),
                    },
                ];
            }
            p
        };
        let mut next = 0u8;
        let mut caption = |what: String| {
            let c = format!("({}) {what}", (b'a' + next % 26) as char);
            next += 1;
            c
        };
        let mut rows = vec![];
        let mut altitudes = vec![];
        for q in &quantities {
            if q == "x" {
                rows.push(vec![panel(caption("ball position on the beam".into()), q)]);
            } else if let Some(i) = q.strip_prefix('z').filter(|i| i.parse::<usize>().is_ok()) {
                altitudes.push(panel(caption(format!("altitude of drone {i}")), q));
            } else {
                rows.push(vec![panel(caption(q.clone()), q)]);
            }
        }
        if !altitudes.is_empty() {
            rows.insert(rows.len().min(1), altitudes);
        }
        let legend = runs
            .iter()
            .zip(styles)
            .map(|(r, s)| (format!("{r}: median, band 5-95 %"), *s))
            .collect();
        FigureData {
            title: format!(
                "{}: percentile envelopes over {} samples",
                report.scenario, report.envelope_samples
            ),
            t_range: (0.0, t_end),
            events: sc
                .map(event_marks)
                .unwrap_or_default()
                .into_iter()
                .filter(|e| e.t <= t_end)
                .collect(),
            legend,
            rows,
        }
    }

    /// One metric's ECDF per run: sorted finite values.
    pub struct EcdfPanel {
        /// Metric name (a column of the samples table).
        pub metric: &'static str,
        /// What it is, with its unit.
        pub meaning: &'static str,
        /// Per run, the sorted finite values.
        pub values: Vec<Vec<Real>>,
    }

    /// The ECDF figure: a grid of panels, two per row.
    pub struct EcdfFigure {
        /// Title.
        pub title: String,
        /// The runs' labels and styles (the legend).
        pub legend: Vec<(String, LineStyle)>,
        /// The panels.
        pub panels: Vec<EcdfPanel>,
    }

    /// Panel height, px.
    const ECDF_ROW: u32 = 300;

    impl EcdfFigure {
        /// The ECDFs of the first six key metrics, per run.
        pub fn new(
            report: &CampaignReport,
            ecdf: &Ecdf,
            runs: &[String],
            styles: &[LineStyle],
        ) -> Self {
            let panels = KEY_METRICS[..6]
                .iter()
                .enumerate()
                .map(|(k, &m)| EcdfPanel {
                    metric: m,
                    meaning: METRICS[metric_index(m)].1,
                    values: (0..runs.len())
                        .map(|i| {
                            ecdf.values
                                .get(k)
                                .and_then(|v| v.get(i))
                                .cloned()
                                .unwrap_or_default()
                        })
                        .collect(),
                })
                .collect();
            let title = if ecdf.exact {
                format!(
                    "{}: empirical CDFs over {} samples",
                    report.scenario, ecdf.samples
                )
            } else {
                format!(
                    "{}: empirical CDFs over {} samples ({} points a curve)",
                    report.scenario, ecdf.samples, ecdf.points
                )
            };
            EcdfFigure {
                title,
                legend: runs.iter().cloned().zip(styles.iter().copied()).collect(),
                panels,
            }
        }

        /// The steps of an ECDF: `(v_k, k/N)` to `(v_k, (k+1)/N)`, joined horizontally,
        /// from `P = 0` at the left end of the axis to `P = 1` at the right.
        pub fn steps(v: &[Real], (lo, hi): (Real, Real)) -> Vec<(Real, Real)> {
            let n = v.len().max(1) as Real;
            let mut pts = vec![(lo, 0.0)];
            for (k, &x) in v.iter().enumerate() {
                pts.push((x, k as Real / n));
                pts.push((x, (k + 1) as Real / n));
            }
            if !v.is_empty() {
                pts.push((hi, 1.0));
            }
            pts
        }
    }

    /// The axis range of values: padded, never empty.
    fn range(values: impl Iterator<Item = Real>) -> (Real, Real) {
        let (lo, hi) = values
            .filter(|v| v.is_finite())
            .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        let span = hi - lo;
        // A span at round-off of the values (every sample at a bound) is a single value:
        // padded by its size, so the ticks read `35`, not `35.000000000000002`.
        let pad = if span > 1e-9 * lo.abs().max(hi.abs()) {
            0.05 * span
        } else {
            0.05 * lo.abs().max(1e-3)
        };
        (lo - pad, hi + pad)
    }

    impl Painting for EcdfFigure {
        fn size(&self) -> (u32, u32) {
            let rows = self.panels.len().div_ceil(2).max(1) as u32;
            (
                crate::report::FIGURE_SIZE.0,
                crate::report::plot_header_height(&self.legend) + rows * ECDF_ROW,
            )
        }

        fn paint<DB: DrawingBackend>(
            &self,
            root: &DrawingArea<DB, Shift>,
        ) -> Result<(), PlotError> {
            let fail = |e: &dyn std::fmt::Debug| PlotError::new(format!("{e:?}"));
            root.fill(&WHITE).map_err(|e| fail(&e))?;
            let body = crate::report::plot_header(root, &self.title, &self.legend)?;
            let rows = self.panels.len().div_ceil(2).max(1);
            let cells = body.split_evenly((rows, 2));
            for (k, (p, area)) in self.panels.iter().zip(cells.iter()).enumerate() {
                let (lo, hi) = range(p.values.iter().flatten().copied());
                let caption = format!("({}) {}", (b'a' + k as u8) as char, p.meaning);
                let mut chart = crate::report::plot_chart(
                    area,
                    &caption,
                    (lo, hi),
                    (0.0, 1.04),
                    (p.metric, "fraction of samples"),
                )?;
                for (v, (_, style)) in p.values.iter().zip(&self.legend) {
                    let (r, g, b) = style.colour;
                    chart
                        .draw_series(LineSeries::new(
                            EcdfFigure::steps(v, (lo, hi)),
                            RGBColor(r, g, b).stroke_width(style.width),
                        ))
                        .map_err(|e| fail(&e))?;
                }
            }
            Ok(())
        }
    }

    pub fn write(
        dir: &Path,
        meta: &CampaignMeta,
        report: &CampaignReport,
        ecdf: &Ecdf,
    ) -> Result<Vec<PathBuf>, FigureError> {
        std::fs::create_dir_all(dir).map_err(failed)?;
        let runs = meta.runs();
        let (sc, styles) = scenario_and_styles(meta);
        let mut out = vec![];
        if report.envelope_samples > 0 && !report.envelopes.is_empty() {
            let fig = envelope_figure(meta, report, &styles, sc.as_ref());
            out.extend(write_painting(&dir.join("envelope"), &fig, &FORMATS).map_err(failed)?);
        }
        if ecdf.samples > 0 {
            let fig = EcdfFigure::new(report, ecdf, &runs, &styles);
            out.extend(write_painting(&dir.join("ecdf"), &fig, &FORMATS).map_err(failed)?);
        }
        Ok(out)
    }
}

#[cfg(feature = "plot")]
pub use draw::{envelope_figure, EcdfFigure, EcdfPanel};

#[cfg(all(test, feature = "plot"))]
mod tests {
    use super::EcdfFigure;

    #[test]
    fn ecdf_steps_rise_by_one_over_n_at_each_value() {
        let v = [0.5, 1.0, 1.0, 2.0];
        let pts = EcdfFigure::steps(&v, (0.0, 3.0));
        assert_eq!(pts.first(), Some(&(0.0, 0.0)));
        assert_eq!(pts.last(), Some(&(3.0, 1.0)));
        // F(v) = #{samples <= v} / N just right of each value.
        for (x, f) in [(0.5, 0.25), (1.0, 0.75), (2.0, 1.0)] {
            let top = pts
                .iter()
                .filter(|p| p.0 == x)
                .map(|p| p.1)
                .fold(0.0, f64::max);
            assert_eq!(top, f, "at {x}");
        }
        assert!(pts.windows(2).all(|w| w[1].0 >= w[0].0 && w[1].1 >= w[0].1));
    }
}

//! The estimate figure of a run with an estimator in the loop: the true states against the
//! filter's estimate with its 95 % band `x_hat +/- 1.96 sd` (`sd = sqrt(P_ii)`), and beside
//! each the estimation error `x - x_hat` inside `+/- 1.96 sd`, from the run CSV's
//! `<state>`, `<state>_hat` and `<state>_sd` columns.
//!
//! Rows: (a) the ball position and (b) its error; the altitudes `z_i`, then their errors;
//! the cable angles `phi_i` (degrees), then their errors. A consistent filter keeps about
//! 95 % of the error inside its band; the band narrows where the readings are dense and
//! widens between camera pictures or after a dropout.

use super::figure::{
    run_styles, title_of, Band, Dash, FigureData, FigureError, Guide, LineStyle, Panel, RunTable,
    Series,
};
use crate::model::StateLayout;
use crate::scenario::Scenario;
use crate::Real;

/// The true state's line.
const TRUTH: LineStyle = LineStyle {
    colour: (0, 0, 0),
    dash: Dash::Solid,
    width: 1,
};

/// Most points drawn per line (longer runs are thinned evenly).
const MAX_POINTS: usize = 4000;

/// The 95 % two-sided normal quantile.
const Z95: Real = 1.959963984540054;

/// Whether `table` has the estimate columns of `layout` (`x_hat`, `x_sd`, ..).
pub fn has_estimates(table: &RunTable, layout: StateLayout) -> bool {
    layout
        .reading_order()
        .iter()
        .all(|(n, _)| table.column(&format!("{n}_hat")).is_some())
}

/// The estimate figures of a scenario's runs (`runs`: label and table, in the scenario's
/// run order), each named `<label>-estimates` and drawn in its controller's colour; runs
/// without estimate columns have none.
pub fn estimate_figures<'a>(
    scenario: &Scenario,
    runs: impl IntoIterator<Item = (&'a str, &'a RunTable)>,
) -> Result<Vec<(String, FigureData)>, FigureError> {
    let styles = run_styles(
        &scenario
            .runs
            .iter()
            .map(|r| &r.controller)
            .collect::<Vec<_>>(),
    );
    let layout = scenario.layout();
    let mut out = vec![];
    for ((label, table), style) in runs.into_iter().zip(styles) {
        let title = format!(
            "{}; run {label}: true and estimated states",
            title_of(scenario)
        );
        if let Some(fig) = estimate_figure(&title, style, layout, table)? {
            out.push((format!("{label}-estimates"), fig));
        }
    }
    Ok(out)
}

/// The estimate figure of one run (module documentation), titled `title`, the estimate in
/// `style`'s colour (the truth black); `None` when the table has no estimate columns.
pub fn estimate_figure(
    title: &str,
    style: LineStyle,
    layout: StateLayout,
    table: &RunTable,
) -> Result<Option<FigureData>, FigureError> {
    if !has_estimates(table, layout) {
        return Ok(None);
    }
    let need = |name: &str| {
        table
            .column(name)
            .ok_or_else(|| FigureError::MissingColumn {
                name: name.into(),
                header: "the run CSV".into(),
            })
    };
    let t = need("t")?;
    let step = t.len().div_ceil(MAX_POINTS).max(1);
    let style = LineStyle {
        dash: Dash::Solid,
        ..style
    };
    let light = style.colour;
    let deg = 180.0 / std::f64::consts::PI;
    // The panels of one state: true vs estimate with the band, and the error with its band.
    let panels =
        |name: &str, what: &str, unit: &str, scale: Real| -> Result<(Panel, Panel), FigureError> {
            let (x, xh, sd) = (
                need(name)?,
                need(&format!("{name}_hat"))?,
                need(&format!("{name}_sd"))?,
            );
            let (mut truth, mut est, mut band, mut err, mut err_band) =
                (vec![], vec![], vec![], vec![], vec![]);
            for k in (0..t.len()).step_by(step) {
                if x[k].is_finite() {
                    truth.push((t[k], x[k] * scale));
                }
                if xh[k].is_finite() && sd[k].is_finite() {
                    let w = Z95 * sd[k] * scale;
                    est.push((t[k], xh[k] * scale));
                    band.push((t[k], xh[k] * scale - w, xh[k] * scale + w));
                    err_band.push((t[k], -w, w));
                    if x[k].is_finite() {
                        err.push((t[k], (x[k] - xh[k]) * scale));
                    }
                }
            }
            let values = Panel {
                caption: format!("{what}: true and estimated"),
                y_label: format!("{name} [{unit}]"),
                series: vec![
                    Series {
                        style: TRUTH,
                        points: truth,
                    },
                    Series {
                        style: LineStyle {
                            dash: Dash::Dashed,
                            ..style
                        },
                        points: est,
                    },
                ],
                guides: vec![],
                event_labels: false,
                shades: vec![],
                markers: vec![],
                y_range: None,
                bands: vec![Band {
                    colour: light,
                    points: band,
                }],
            };
            // The error panel's range: the start's wide band (the initial covariance) would
            // flatten the rest, so the range holds 98 % of the samples' errors and bands.
            let mut sizes: Vec<Real> = err
                .iter()
                .map(|p: &(Real, Real)| p.1.abs())
                .chain(err_band.iter().map(|b: &(Real, Real, Real)| b.2))
                .filter(|v| v.is_finite())
                .collect();
            sizes.sort_by(Real::total_cmp);
            let y_range = sizes
                .get((sizes.len() as Real * 0.98) as usize)
                .or(sizes.last())
                .filter(|&&r| r > 0.0)
                .map(|&r| (-1.2 * r, 1.2 * r));
            let error = Panel {
                caption: format!("{what}: estimation error"),
                y_label: format!("{name} - {name}_hat [{unit}]"),
                series: vec![Series { style, points: err }],
                guides: vec![Guide {
                    value: 0.0,
                    label: String::new(),
                }],
                event_labels: false,
                shades: vec![],
                markers: vec![],
                y_range,
                bands: vec![Band {
                    colour: light,
                    points: err_band,
                }],
            };
            Ok((values, error))
        };
    let n = layout.n_drones;
    let (ball, ball_error) = panels("x", "ball position", "m", 1.0)?;
    let (mut z, mut z_err, mut phi, mut phi_err) = (vec![], vec![], vec![], vec![]);
    for i in 1..=n {
        let (a, b) = panels(&format!("z{i}"), &format!("altitude {i}"), "m", 1.0)?;
        z.push(a);
        z_err.push(b);
    }
    for i in 1..=n {
        let (a, b) = panels(&format!("phi{i}"), &format!("cable angle {i}"), "deg", deg)?;
        phi.push(a);
        phi_err.push(b);
    }
    let mut rows = vec![vec![ball, ball_error], z, z_err, phi, phi_err];
    // Letters in reading order, row by row.
    for (i, p) in rows.iter_mut().flatten().enumerate() {
        p.caption = format!("({}) {}", (b'a' + (i % 26) as u8) as char, p.caption);
    }
    let end = t.last().copied().unwrap_or(0.0).max(1e-9);
    Ok(Some(FigureData {
        title: title.to_string(),
        t_range: (t[0].min(end), end),
        events: vec![],
        legend: vec![
            ("true state".into(), TRUTH),
            (
                "estimate x_hat (dashed), error x - x_hat (solid)".into(),
                style,
            ),
            (
                "95 % band: x_hat +/- 1.96 sd (shaded)".into(),
                LineStyle { width: 8, ..style },
            ),
        ],
        rows,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::figure::{controller_style, Family};

    fn table(with_estimates: bool) -> RunTable {
        let layout = StateLayout::new(2);
        let mut head = vec!["t".to_string()];
        head.extend(layout.reading_order().into_iter().map(|(n, _)| n));
        if with_estimates {
            for s in ["hat", "sd"] {
                head.extend(
                    layout
                        .reading_order()
                        .into_iter()
                        .map(|(n, _)| format!("{n}_{s}")),
                );
            }
        }
        let mut text = head.join(",") + "\n";
        for k in 0..5 {
            let row: Vec<String> = head
                .iter()
                .enumerate()
                .map(|(i, h)| match h.as_str() {
                    "t" => format!("{}", k as Real * 0.2),
                    h if h.ends_with("_sd") => "0.01".into(),
                    h if h.ends_with("_hat") => format!("{}", 0.001 * i as Real),
                    _ => "0.0".into(),
                })
                .collect();
            text += &(row.join(",") + "\n");
        }
        RunTable::parse_csv(&text).unwrap()
    }

    /// The band is `x_hat +/- 1.96 sd`, the error panel's band `+/- 1.96 sd` around 0; no
    /// figure without estimate columns.
    #[test]
    fn bands_are_the_estimate_plus_minus_1_96_sd() {
        let layout = StateLayout::new(2);
        let fig = estimate_figure("t", controller_style(Family::Lqr, 0), layout, &table(true))
            .unwrap()
            .unwrap();
        assert_eq!(fig.rows.len(), 5);
        assert_eq!(fig.rows[1].len(), 2);
        assert!(fig.rows[1][1].caption.starts_with("(d) altitude 2"));
        let ball = &fig.rows[0][0];
        let (_, lo, hi) = ball.bands[0].points[0];
        let x_hat = ball.series[1].points[0].1;
        assert!((hi - x_hat - Z95 * 0.01).abs() < 1e-15);
        assert!((x_hat - lo - Z95 * 0.01).abs() < 1e-15);
        let err = &fig.rows[0][1];
        assert_eq!(err.bands[0].points[0].1, -Z95 * 0.01);
        assert_eq!(err.series[0].points[0].1, -x_hat);
        // Cable angles in degrees.
        let phi = &fig.rows[3][0].bands[0].points[0];
        assert!((phi.2 - phi.1 - 2.0 * Z95 * 0.01 * 180.0 / std::f64::consts::PI).abs() < 1e-12);
        assert!(
            estimate_figure("t", controller_style(Family::Lqr, 0), layout, &table(false))
                .unwrap()
                .is_none()
        );
    }
}

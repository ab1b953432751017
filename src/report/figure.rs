//! The figures' data layer: what a figure shows, computed from run tables (the run CSVs,
//! or a recorded run through the same CSV), without drawing anything, so that every mark
//! can be tested on numbers instead of pixels.
//!
//! Panels: (a) the ball position `x` with the beam ends `+/-L`, every crossing of `|x| = L`
//! outward marked with its time, the intervals with `|x| > L` shaded and the trace beyond
//! the beam drawn dotted (the plant's model has no beam there); the altitudes `z_i` with
//! their references; the lift deviations `F_i` (held over each period) with their bounds;
//! the cable angles `phi_i`; the beam tilt `theta = atan2(e_n,z - e_1,z, e_n,x - e_1,x)`
//! from the cable ends `e_1 = (-L + h sin phi_1, z_1 - h cos phi_1)` and
//! `e_n = (L - h sin phi_n, z_n - h cos phi_n)` (DESIGN.md section 1); the cable tensions
//! when the run table has columns `T1..Tn` (or `tension1..`). Events are vertical lines,
//! labelled with what they do in panel (a).
//!
//! Colours: one per controller family and design, the same in every figure
//! ([`controller_style`]): LQR in blue for the study's `R = 0.004 I` (green for 0.008,
//! purple for 0.001, then further colours for other weights), MPC in red (orange, pink,
//! .. for further MPC variants in one figure); a saturated LQR has its unsaturated
//! twin's colour, dashed.

use super::run_csv_with;
use crate::control::InputBounds;
use crate::model::StateLayout;
use crate::scenario::{ControllerSpec, Scenario};
use crate::sim::{Crossing, EventAction, Run};
use crate::Real;

/// A colour, red, green, blue.
pub type Rgb = (u8, u8, u8);

/// How a line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    /// A continuous line.
    Solid,
    /// Long dashes (a saturated controller; references).
    Dashed,
    /// Short dots (the ball off the beam).
    Dotted,
}

/// Colour, dash and width of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineStyle {
    /// Colour.
    pub colour: Rgb,
    /// Dash.
    pub dash: Dash,
    /// Width, px.
    pub width: u32,
}

/// The kind of a controller, which decides its hue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// A linear-quadratic regulator, unsaturated.
    Lqr,
    /// An LQR whose input is clipped to the bounds.
    SaturatedLqr,
    /// A model-predictive controller.
    Mpc,
}

impl Family {
    /// The family of a controller.
    pub fn of(spec: &ControllerSpec) -> Family {
        match spec {
            ControllerSpec::Lqr {
                saturate: false, ..
            } => Family::Lqr,
            ControllerSpec::Lqr { saturate: true, .. } => Family::SaturatedLqr,
            ControllerSpec::Mpc(_) | ControllerSpec::SparseMpc(_) | ControllerSpec::Dmpc(_) => {
                Family::Mpc
            }
        }
    }
}

/// LQR colours: the study's `R = 0.004 I` first, then 0.008, 0.001, then others.
const LQR_COLOURS: [Rgb; 6] = [
    (31, 119, 180),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (23, 190, 207),
    (188, 189, 34),
];
/// MPC colours, in the order MPC variants appear in a figure.
const MPC_COLOURS: [Rgb; 4] = [(214, 39, 40), (255, 127, 14), (227, 119, 194), (127, 39, 4)];
/// The LQR input weights that have a fixed colour (fig3, fig4, fig5).
const LQR_WEIGHTS: [Real; 3] = [0.004, 0.008, 0.001];

/// The style of a controller: colour by family and shade (`shade` 0 is the family's main
/// colour), dashed if it saturates. [`run_styles`] picks the shades of a figure's runs.
pub fn controller_style(family: Family, shade: usize) -> LineStyle {
    let colour = match family {
        Family::Lqr | Family::SaturatedLqr => LQR_COLOURS[shade % LQR_COLOURS.len()],
        Family::Mpc => MPC_COLOURS[shade % MPC_COLOURS.len()],
    };
    LineStyle {
        colour,
        dash: if family == Family::SaturatedLqr {
            Dashed
        } else {
            Solid
        },
        width: 2,
    }
}
use Dash::{Dashed, Dotted, Solid};

/// The styles of a figure's runs: an LQR's shade is fixed by its input weight when it is
/// one of the study's (so fig3's LQR, fig4's `R = 0.004` pair and fig5's saturated LQR
/// share a colour); other LQR weights and MPC variants take the next free shade of their
/// family in the order they appear. Runs with the same controller but for saturation
/// share a colour.
pub fn run_styles(specs: &[&ControllerSpec]) -> Vec<LineStyle> {
    let mut mpc_keys: Vec<String> = vec![];
    let mut extra_lqr = LQR_WEIGHTS.len();
    let mut styles = vec![];
    let mut lqr_shades: Vec<(String, usize)> = vec![];
    for spec in specs {
        let family = Family::of(spec);
        let shade = match spec {
            ControllerSpec::Lqr { q, r, .. } => {
                let key = format!("{q:?}{r:?}");
                let fixed =
                    r.iter().all(|v| *v == r[0]) && q.iter().all(|v| *v == 1.0) && !r.is_empty();
                let known = LQR_WEIGHTS.iter().position(|w| fixed && r[0] == *w);
                match (known, lqr_shades.iter().find(|(k, _)| *k == key)) {
                    (Some(i), _) => i,
                    (None, Some((_, s))) => *s,
                    (None, None) => {
                        let s = extra_lqr;
                        extra_lqr += 1;
                        lqr_shades.push((key.clone(), s));
                        s
                    }
                }
            }
            ControllerSpec::Mpc(_) | ControllerSpec::SparseMpc(_) | ControllerSpec::Dmpc(_) => {
                let key = format!("{spec:?}");
                match mpc_keys.iter().position(|k| *k == key) {
                    Some(i) => i,
                    None => {
                        mpc_keys.push(key);
                        mpc_keys.len() - 1
                    }
                }
            }
        };
        styles.push(controller_style(family, shade));
    }
    styles
}

/// A run's trajectory as columns by name (the run CSV's header).
#[derive(Debug, Clone, PartialEq)]
pub struct RunTable {
    names: Vec<String>,
    columns: Vec<Vec<Real>>,
}

/// Why a figure could not be made from the data given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FigureError {
    /// A CSV line could not be read.
    #[error("line {line}: {message}")]
    Csv {
        /// Line number (1 is the header).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A column the figure needs is missing.
    #[error("no column `{name}` (the header has {header})")]
    MissingColumn {
        /// The column.
        name: String,
        /// The header found.
        header: String,
    },
    /// A time range that selects nothing or is malformed.
    #[error("time range {from} to {to} s: {why}")]
    Range {
        /// Start, s.
        from: Real,
        /// End, s.
        to: Real,
        /// What is allowed.
        why: String,
    },
    /// No run to draw.
    #[error("no run to draw")]
    NoRuns,
}

impl RunTable {
    /// Parses a run CSV: a header, then numbers (an empty or non-numeric cell, such as the
    /// `status` column, reads as not-a-number); at least one row, `t` increasing.
    pub fn parse_csv(text: &str) -> Result<RunTable, FigureError> {
        let mut lines = text.lines();
        let header = lines.next().ok_or(FigureError::Csv {
            line: 1,
            message: "empty file (no header)".into(),
        })?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let mut columns: Vec<Vec<Real>> = vec![vec![]; names.len()];
        for (i, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells.len() != names.len() {
                return Err(FigureError::Csv {
                    line: i + 2,
                    message: format!("{} cells, the header has {}", cells.len(), names.len()),
                });
            }
            for (c, cell) in cells.iter().enumerate() {
                columns[c].push(cell.trim().parse::<Real>().unwrap_or(Real::NAN));
            }
        }
        let table = RunTable { names, columns };
        let t = table.need("t")?;
        if t.is_empty() {
            return Err(FigureError::Csv {
                line: 2,
                message: "no rows after the header".into(),
            });
        }
        for (k, w) in t.windows(2).enumerate() {
            if !(w[0].is_finite() && w[1].is_finite() && w[1] >= w[0]) {
                return Err(FigureError::Csv {
                    line: k + 3,
                    message: format!("`t` = {} after {}: times must increase", w[1], w[0]),
                });
            }
        }
        Ok(table)
    }

    /// A recorded run, through the CSV it is written as (so a figure of a run in memory
    /// and of its CSV file are the same figure).
    pub fn of_run(layout: StateLayout, run: &Run) -> RunTable {
        Self::of_run_with(layout, run, vec![])
    }

    /// [`RunTable::of_run`] with further columns (such as the cable tensions,
    /// [`super::TensionColumns`]).
    pub fn of_run_with(
        layout: StateLayout,
        run: &Run,
        extra: Vec<Box<dyn super::CsvColumns + Send>>,
    ) -> RunTable {
        Self::parse_csv(&run_csv_with(layout, run, extra)).expect("colift's own CSV parses")
    }

    /// A column by name.
    pub fn column(&self, name: &str) -> Option<&[Real]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    /// A column the figure needs.
    fn need(&self, name: &str) -> Result<&[Real], FigureError> {
        self.column(name).ok_or_else(|| FigureError::MissingColumn {
            name: name.into(),
            header: self.names.join(","),
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One run to draw.
pub struct FigureRun<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Its controller (for its colour).
    pub controller: &'a ControllerSpec,
    /// Its trajectory.
    pub table: &'a RunTable,
    /// The crossings as the simulation located them (inside the step); `None`: found by
    /// linear interpolation between the table's rows.
    pub crossings: Option<&'a [Crossing]>,
}

/// A horizontal guide line and its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Guide {
    /// Value.
    pub value: Real,
    /// Label, at the right end.
    pub label: String,
}

/// A vertical event line.
#[derive(Debug, Clone, PartialEq)]
pub struct EventMark {
    /// Time, s.
    pub t: Real,
    /// What happened (`x = 0.5 m`).
    pub label: String,
}

/// A shaded time interval (the ball off the beam).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shade {
    /// Start, s.
    pub from: Real,
    /// End, s.
    pub to: Real,
    /// Colour (drawn light).
    pub colour: Rgb,
}

/// A marked point with a label (a crossing).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Time, s.
    pub t: Real,
    /// Value.
    pub y: Real,
    /// Label (`0.79 s`).
    pub label: String,
    /// Colour.
    pub colour: Rgb,
}

/// A line of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Style.
    pub style: LineStyle,
    /// Points `(t, y)`.
    pub points: Vec<(Real, Real)>,
}

/// A filled band between a lower and an upper line (a percentile envelope).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Colour (drawn light).
    pub colour: Rgb,
    /// Points `(t, lower, upper)`, in time order.
    pub points: Vec<(Real, Real, Real)>,
}

/// One panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Caption (`(a) ball position`).
    pub caption: String,
    /// Y axis name with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Horizontal guides.
    pub guides: Vec<Guide>,
    /// Whether the event lines carry their labels here.
    pub event_labels: bool,
    /// Shaded intervals.
    pub shades: Vec<Shade>,
    /// Marked points.
    pub markers: Vec<Marker>,
    /// Fixed y range, if the data should not decide it.
    pub y_range: Option<(Real, Real)>,
    /// Filled bands, drawn under the lines.
    pub bands: Vec<Band>,
}

/// What one figure shows, row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureData {
    /// Title.
    pub title: String,
    /// Time axis, s.
    pub t_range: (Real, Real),
    /// The event lines (every panel), with their labels.
    pub events: Vec<EventMark>,
    /// The legend, under the title, for every panel: the runs, then the reference and
    /// the off-beam trace where drawn.
    pub legend: Vec<(String, LineStyle)>,
    /// Rows of panels.
    pub rows: Vec<Vec<Panel>>,
}

/// The altitude references' line.
const REFERENCE: LineStyle = LineStyle {
    colour: (0, 0, 0),
    dash: Dashed,
    width: 2,
};

/// Ball positions beyond this many half lengths are clipped.
pub const BALL_CLIP: Real = 2.5;

/// A number in its shortest form with at most `digits` decimals (`0.79`, `15`, `-35`).
pub fn short(v: Real, digits: i32) -> String {
    let p = 10f64.powi(digits);
    let r = (v * p).round() / p;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// The scenario's events, one mark per distinct time, saying what each does
/// (`x = 0.5 m`, `z1 = 1.2 m`, `z1_ref, z2_ref = 3.5 m`).
pub fn event_marks(sc: &Scenario) -> Vec<EventMark> {
    let layout = sc.layout();
    let names = layout.state_names();
    let unit = |i: usize| {
        let (_, rest) = (i, names.get(i).map_or("", String::as_str));
        if rest.starts_with("phi") {
            if rest.ends_with("_dot") {
                "rad/s"
            } else {
                "rad"
            }
        } else if rest.ends_with("_dot") {
            "m/s"
        } else {
            "m"
        }
    };
    let mut marks: Vec<(Real, Vec<(String, Real, &str)>)> = vec![];
    for e in &sc.events {
        let (name, value, u) = match e.action {
            EventAction::SetState { index, value } => (
                names
                    .get(index)
                    .cloned()
                    .unwrap_or_else(|| format!("state {index}")),
                value,
                unit(index),
            ),
            EventAction::SetReference { index, value } => (
                format!(
                    "{}_ref",
                    names
                        .get(index)
                        .cloned()
                        .unwrap_or_else(|| format!("state {index}"))
                ),
                value,
                unit(index),
            ),
        };
        match marks.last_mut() {
            Some((t, list)) if *t == e.t => list.push((name, value, u)),
            _ => marks.push((e.t, vec![(name, value, u)])),
        }
    }
    marks
        .into_iter()
        .map(|(t, list)| {
            // Several components set to the same value read as one.
            let mut parts: Vec<(Vec<String>, Real, &str)> = vec![];
            for (name, value, u) in list {
                match parts.iter_mut().find(|p| p.1 == value && p.2 == u) {
                    Some(p) => p.0.push(name),
                    None => parts.push((vec![name], value, u)),
                }
            }
            let text: Vec<String> = parts
                .iter()
                .map(|(n, v, u)| format!("{} = {} {u}", n.join(", "), short(*v, 4)))
                .collect();
            EventMark {
                t,
                label: text.join("; "),
            }
        })
        .collect()
}

/// The ball trace split at `|x| = L`: on-beam pieces, off-beam pieces (clipped), the
/// intervals with `|x| > L`, and the outward crossings `(t, side)` (the given ones where
/// the simulation located them, else linearly interpolated).
#[derive(Debug, Clone, PartialEq)]
pub struct BallTrace {
    /// Pieces with `|x| <= L`.
    pub on: Vec<Vec<(Real, Real)>>,
    /// Pieces with `|x| >= L`, clipped at `BALL_CLIP L`.
    pub off: Vec<Vec<(Real, Real)>>,
    /// Intervals off the beam, s.
    pub intervals: Vec<(Real, Real)>,
    /// Outward crossings: time, side (`+1` past drone n's end).
    pub crossings: Vec<(Real, i8)>,
}

/// Splits a ball trace `(t_k, x_k)` at `|x| = L` (see [`BallTrace`]).
pub fn ball_trace(t: &[Real], x: &[Real], l: Real, given: Option<&[Crossing]>) -> BallTrace {
    let clip = |v: Real| v.clamp(-BALL_CLIP * l, BALL_CLIP * l);
    let mut tr = BallTrace {
        on: vec![],
        off: vec![],
        intervals: vec![],
        crossings: vec![],
    };
    let pts: Vec<(Real, Real)> = t
        .iter()
        .zip(x)
        .filter(|(_, v)| v.is_finite())
        .map(|(&a, &b)| (a, b))
        .collect();
    let Some(&(t0, x0)) = pts.first() else {
        return tr;
    };
    let mut off = x0.abs() > l;
    let mut piece = vec![(t0, clip(x0))];
    let mut since = t0;
    let mut used = vec![false; given.map_or(0, <[Crossing]>::len)];
    for w in pts.windows(2) {
        let ((ta, xa), (tb, xb)) = (w[0], w[1]);
        let now_off = xb.abs() > l;
        if now_off != off {
            // Where the segment meets the bound it crosses (the side of the off end).
            let side: i8 = if (if now_off { xb } else { xa }) > 0.0 {
                1
            } else {
                -1
            };
            let bound = Real::from(side) * l;
            let s = ((bound - xa) / (xb - xa)).clamp(0.0, 1.0);
            let mut tc = ta + s * (tb - ta);
            if now_off {
                // Prefer the crossing the simulation located, if one lies in this step.
                if let Some(g) = given {
                    let dt = (tb - ta).max(1e-12);
                    if let Some(i) = (0..g.len()).find(|&i| {
                        !used[i] && g[i].side == side && g[i].t >= ta - dt && g[i].t <= tb + dt
                    }) {
                        used[i] = true;
                        tc = g[i].t;
                    }
                }
                tr.crossings.push((tc, side));
            }
            piece.push((tc, bound));
            if off {
                tr.off.push(std::mem::take(&mut piece));
                tr.intervals.push((since, tc));
            } else {
                tr.on.push(std::mem::take(&mut piece));
                since = tc;
            }
            piece.push((tc, bound));
            off = now_off;
        }
        piece.push((tb, clip(xb)));
    }
    let t_end = pts.last().map_or(t0, |p| p.0);
    if off {
        tr.off.push(piece);
        tr.intervals.push((since, t_end));
    } else {
        tr.on.push(piece);
    }
    // A crossing the simulation found inside a step whose samples stay on the beam (the
    // ball went out and back between two samples) is still a crossing.
    if let Some(g) = given {
        for (i, c) in g.iter().enumerate() {
            if !used[i] {
                tr.crossings.push((c.t, c.side));
            }
        }
        tr.crossings.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    tr
}

/// Keeps the points inside `[from, to]` (with the segment ends cut at the range).
fn window(points: &[(Real, Real)], (from, to): (Real, Real)) -> Vec<(Real, Real)> {
    let mut out = vec![];
    for (i, &(t, y)) in points.iter().enumerate() {
        if t >= from && t <= to {
            if out.is_empty() && i > 0 && points[i - 1].0 < from {
                let (ta, ya) = points[i - 1];
                let s = if t > ta { (from - ta) / (t - ta) } else { 0.0 };
                out.push((from, ya + s * (y - ya)));
            }
            out.push((t, y));
        } else if t > to {
            if let Some(&(ta, ya)) = points.get(i.wrapping_sub(1)) {
                if ta <= to && ta >= from && t > ta {
                    let s = (to - ta) / (t - ta);
                    out.push((to, ya + s * (y - ya)));
                }
            }
            break;
        }
    }
    out
}

/// At most about `2 * buckets` points: per bucket the first, smallest, largest and last
/// (in time order), so peaks survive on long runs.
fn decimate(points: Vec<(Real, Real)>, buckets: usize) -> Vec<(Real, Real)> {
    if points.len() <= 4 * buckets {
        return points;
    }
    let size = points.len().div_ceil(buckets);
    let mut out = vec![];
    for chunk in points.chunks(size) {
        let mut idx = vec![0, chunk.len() - 1];
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        idx.extend([lo, hi]);
        idx.sort_unstable();
        idx.dedup();
        out.extend(idx.into_iter().map(|i| chunk[i]));
    }
    out
}

/// Points kept per line (about twice the figure's width in pixels).
const BUCKETS: usize = 1200;

/// What [`FigureData::build`] is given.
pub struct FigureSpec<'a> {
    /// Title.
    pub title: String,
    /// The scenario the runs ran (parameters, bounds, events).
    pub scenario: &'a Scenario,
    /// The runs.
    pub runs: Vec<FigureRun<'a>>,
    /// Time range, s (`None`: the whole run).
    pub range: Option<(Real, Real)>,
}

/// Tension column of drone `i` (1-based), if the table has one.
fn tension<'t>(table: &'t RunTable, i: usize) -> Option<&'t [Real]> {
    table
        .column(&format!("T{i}"))
        .or_else(|| table.column(&format!("tension{i}")))
}

impl FigureData {
    /// The figure of `spec`'s runs.
    pub fn build(spec: &FigureSpec) -> Result<FigureData, FigureError> {
        let sc = spec.scenario;
        let layout = sc.layout();
        let n = layout.n_drones;
        let l = sc.params.half_length;
        let h = sc.params.cable;
        let bounds: &InputBounds = &sc.input_bounds;
        if spec.runs.is_empty() {
            return Err(FigureError::NoRuns);
        }
        let styles = run_styles(&spec.runs.iter().map(|r| r.controller).collect::<Vec<_>>());
        let t_end = spec
            .runs
            .iter()
            .filter_map(|r| r.table.column("t").and_then(|t| t.last().copied()))
            .fold(0.0, Real::max);
        let range = match spec.range {
            None => (0.0, t_end.max(1e-9)),
            Some((from, to)) => {
                let bad = |why: String| Err(FigureError::Range { from, to, why });
                if !(from.is_finite() && to.is_finite()) {
                    return bad("both ends must be finite".into());
                }
                if from < 0.0 {
                    return bad("the start must be 0 or later".into());
                }
                if to <= from {
                    return bad("the end must come after the start".into());
                }
                if from >= t_end {
                    return bad(format!("the runs end at {} s", short(t_end, 6)));
                }
                (from, to.min(t_end))
            }
        };
        let in_range = |pts: &[(Real, Real)]| decimate(window(pts, range), BUCKETS);
        let column_points =
            |table: &RunTable, name: &str, scale: Real| -> Result<Vec<(Real, Real)>, FigureError> {
                let t = table.need("t")?;
                let y = table.need(name)?;
                Ok(t.iter()
                    .zip(y)
                    .filter(|(_, v)| v.is_finite())
                    .map(|(&a, &b)| (a, b * scale))
                    .collect())
            };
        let deg = 180.0 / std::f64::consts::PI;

        // (a) the ball.
        let mut ball = Panel {
            caption: "(a) ball position on the beam".into(),
            y_label: "x [m]".into(),
            series: vec![],
            guides: vec![
                Guide {
                    value: l,
                    label: format!("+L = {} m (beam end)", short(l, 4)),
                },
                Guide {
                    value: -l,
                    label: format!("-L = {} m", short(-l, 4)),
                },
            ],
            event_labels: true,
            shades: vec![],
            markers: vec![],
            y_range: None,
            bands: vec![],
        };
        let mut any_off = false;
        for (run, style) in spec.runs.iter().zip(&styles) {
            let trace = ball_trace(run.table.need("t")?, run.table.need("x")?, l, run.crossings);
            for piece in &trace.on {
                ball.series.push(Series {
                    style: *style,
                    points: in_range(piece),
                });
            }
            for piece in &trace.off {
                any_off = true;
                ball.series.push(Series {
                    style: LineStyle {
                        colour: style.colour,
                        dash: Dotted,
                        width: 1,
                    },
                    points: in_range(piece),
                });
            }
            for &(a, b) in &trace.intervals {
                let (a, b) = (a.max(range.0), b.min(range.1));
                if b > a {
                    ball.shades.push(Shade {
                        from: a,
                        to: b,
                        colour: style.colour,
                    });
                }
            }
            for &(t, side) in &trace.crossings {
                if t >= range.0 && t <= range.1 {
                    ball.markers.push(Marker {
                        t,
                        y: Real::from(side) * l,
                        label: format!("{} s", short(t, 2)),
                        colour: style.colour,
                    });
                }
            }
        }
        let mut legend: Vec<(String, LineStyle)> = spec
            .runs
            .iter()
            .zip(&styles)
            .map(|(r, s)| (r.label.to_string(), *s))
            .collect();
        legend.push(("reference".into(), REFERENCE));
        if any_off {
            legend.push((
                "ball off the beam (dotted, shaded: no beam there)".into(),
                LineStyle {
                    colour: (120, 120, 120),
                    dash: Dotted,
                    width: 2,
                },
            ));
        }
        ball.series.retain(|s| !s.points.is_empty());
        let letter = |k: usize| -> String {
            let mut s = String::new();
            let mut k = k;
            loop {
                s.insert(0, (b'a' + (k % 26) as u8) as char);
                if k < 26 {
                    break;
                }
                k = k / 26 - 1;
            }
            s
        };
        let mut next = 1;
        let mut caption = |what: String| {
            let c = format!("({}) {what}", letter(next));
            next += 1;
            c
        };
        let per_drone = |what: &str,
                         y_label: &dyn Fn(usize) -> String,
                         points: &dyn Fn(
            &RunTable,
            usize,
        )
            -> Result<Option<Vec<(Real, Real)>>, FigureError>,
                         guides: &dyn Fn(usize) -> Vec<Guide>,
                         reference: bool,
                         caption: &mut dyn FnMut(String) -> String|
         -> Result<Vec<Panel>, FigureError> {
            let mut row = vec![];
            for i in 0..n {
                let mut series = vec![];
                for (run, style) in spec.runs.iter().zip(&styles) {
                    if let Some(p) = points(run.table, i)? {
                        series.push(Series {
                            style: *style,
                            points: in_range(&p),
                        });
                    }
                }
                if reference {
                    if let Some(run) = spec.runs.first() {
                        let p = column_points(run.table, &format!("z{}_ref", i + 1), 1.0)?;
                        series.push(Series {
                            style: REFERENCE,
                            points: in_range(&p),
                        });
                    }
                }
                row.push(Panel {
                    caption: caption(format!("{what} {}", i + 1)),
                    y_label: y_label(i),
                    series,
                    guides: guides(i),
                    event_labels: false,
                    shades: vec![],
                    markers: vec![],
                    y_range: None,
                    bands: vec![],
                });
            }
            Ok(row)
        };
        let altitudes = per_drone(
            "altitude of drone",
            &|i| format!("z{} [m]", i + 1),
            &|table, i| column_points(table, &format!("z{}", i + 1), 1.0).map(Some),
            &|_| vec![],
            true,
            &mut caption,
        )?;
        let held = |table: &RunTable, i: usize| -> Result<Option<Vec<(Real, Real)>>, FigureError> {
            let t = table.need("t")?;
            let f = table.need(&format!("F{}", i + 1))?;
            let mut p = vec![];
            for k in 0..t.len() {
                if !f[k].is_finite() {
                    continue;
                }
                let next = t.get(k + 1).copied().unwrap_or(t[k] + sc.ts);
                p.push((t[k], f[k]));
                p.push((next, f[k]));
            }
            Ok(Some(p))
        };
        let forces = per_drone(
            "lift deviation of drone",
            &|i| format!("F{} [N]", i + 1),
            &held,
            &|i| {
                vec![
                    Guide {
                        value: bounds.upper[i],
                        label: format!("upper bound {} N", short(bounds.upper[i], 4)),
                    },
                    Guide {
                        value: bounds.lower[i],
                        label: format!("lower bound {} N", short(bounds.lower[i], 4)),
                    },
                ]
            },
            false,
            &mut caption,
        )?;
        let angles = per_drone(
            "cable angle of drone",
            &|i| format!("phi{} [deg]", i + 1),
            &|table, i| column_points(table, &format!("phi{}", i + 1), deg).map(Some),
            &|_| vec![],
            false,
            &mut caption,
        )?;
        // Beam tilt from the first and last cable ends.
        let mut tilt_series = vec![];
        for (run, style) in spec.runs.iter().zip(&styles) {
            let t = run.table.need("t")?;
            let (z1, zn) = (run.table.need("z1")?, run.table.need(&format!("z{n}"))?);
            let (p1, pn) = (run.table.need("phi1")?, run.table.need(&format!("phi{n}"))?);
            let pts: Vec<(Real, Real)> = (0..t.len())
                .map(|k| (t[k], beam_tilt(l, h, [z1[k], p1[k]], [zn[k], pn[k]]) * deg))
                .filter(|p| p.1.is_finite())
                .collect();
            tilt_series.push(Series {
                style: *style,
                points: in_range(&pts),
            });
        }
        let tilt = Panel {
            caption: caption("beam tilt (from the cable ends)".into()),
            y_label: "theta [deg]".into(),
            series: tilt_series,
            guides: vec![],
            event_labels: false,
            shades: vec![],
            markers: vec![],
            y_range: None,
            bands: vec![],
        };
        let mut rows = vec![vec![ball], altitudes, forces, angles, vec![tilt]];
        let has_tension = spec
            .runs
            .iter()
            .any(|r| (1..=n).all(|i| tension(r.table, i).is_some()));
        if has_tension {
            let tensions = per_drone(
                "cable tension of drone",
                &|i| format!("T{} [N]", i + 1),
                &|table, i| {
                    Ok(tension(table, i + 1).map(|y| {
                        let t = table.column("t").unwrap_or(&[]);
                        t.iter()
                            .zip(y)
                            .filter(|(_, v)| v.is_finite())
                            .map(|(&a, &b)| (a, b))
                            .collect()
                    }))
                },
                &|_| vec![],
                false,
                &mut caption,
            )?;
            rows.push(tensions);
        }
        let events = event_marks(sc)
            .into_iter()
            .filter(|e| e.t >= range.0 && e.t <= range.1)
            .collect();
        Ok(FigureData {
            title: spec.title.clone(),
            t_range: range,
            events,
            legend,
            rows,
        })
    }
}

/// A figure's title: the scenario, its plant and design model
/// (`fig5: plant exact, controllers designed on the paper model`).
pub fn title_of(sc: &Scenario) -> String {
    let design = match sc.design {
        crate::model::Variant::Paper => "paper",
        crate::model::Variant::Exact => "exact",
    };
    format!(
        "{}: plant {}, controllers designed on the {design} model",
        sc.name,
        sc.plant.name()
    )
}

/// Beam tilt, rad: the direction from the first cable end to the last,
/// `e_1 = (-L + h sin phi_1, z_1 - h cos phi_1)`, `e_n = (L - h sin phi_n, z_n - h cos phi_n)`.
pub fn beam_tilt(l: Real, h: Real, [z1, phi1]: [Real; 2], [zn, phin]: [Real; 2]) -> Real {
    let e1 = (-l + h * phi1.sin(), z1 - h * phi1.cos());
    let en = (l - h * phin.sin(), zn - h * phin.cos());
    (en.1 - e1.1).atan2(en.0 - e1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::builtin;

    fn styles_of(name: &str) -> Vec<(String, LineStyle)> {
        let sc = builtin(name).unwrap();
        let specs: Vec<&ControllerSpec> = sc.runs.iter().map(|r| &r.controller).collect();
        sc.runs
            .iter()
            .map(|r| r.label.clone())
            .zip(run_styles(&specs))
            .collect()
    }

    #[test]
    fn a_controller_has_one_colour_in_every_figure() {
        let (f3, f4, f5) = (styles_of("fig3"), styles_of("fig4"), styles_of("fig5"));
        let get = |v: &[(String, LineStyle)], l: &str| v.iter().find(|s| s.0 == l).unwrap().1;
        let mpc = get(&f3, "mpc");
        assert_eq!(mpc, get(&f5, "mpc"));
        assert_eq!(mpc.colour, MPC_COLOURS[0]);
        // fig3's LQR (R = 0.004) = fig4's R = 0.004 pair = fig5's saturated LQR, in colour.
        let lqr = get(&f3, "lqr");
        assert_eq!(lqr, get(&f4, "lqr-r0.004"));
        assert_eq!(lqr.colour, get(&f4, "lqr-r0.004-sat").colour);
        assert_eq!(get(&f5, "lqr-sat"), get(&f4, "lqr-r0.004-sat"));
        assert_eq!(get(&f5, "lqr-sat").dash, Dashed);
        assert_ne!(lqr.colour, mpc.colour);
        // fig4: three colours (R), each once solid and once dashed; six distinct styles.
        let mut colours: Vec<Rgb> = f4.iter().map(|s| s.1.colour).collect();
        colours.dedup();
        assert_eq!(colours.len(), 3, "{f4:?}");
        for pair in f4.chunks(2) {
            assert_eq!(pair[0].1.colour, pair[1].1.colour);
            assert_eq!((pair[0].1.dash, pair[1].1.dash), (Solid, Dashed));
        }
        // The palette function itself: fixed by family and shade.
        assert_eq!(controller_style(Family::Lqr, 0).colour, LQR_COLOURS[0]);
        assert_eq!(controller_style(Family::SaturatedLqr, 1).dash, Dashed);
        assert_eq!(controller_style(Family::Mpc, 0), mpc);
    }

    #[test]
    fn other_variants_get_distinct_colours() {
        let sc = builtin("fig3").unwrap();
        let ControllerSpec::Mpc(m) = sc.runs[1].controller.clone() else {
            panic!()
        };
        let mut m2 = m.clone();
        m2.horizon = 20;
        let (a, b) = (ControllerSpec::Mpc(m), ControllerSpec::Mpc(m2));
        let lqr = ControllerSpec::Lqr {
            q: vec![1.0; 10],
            r: vec![0.05; 2],
            saturate: false,
        };
        let s = run_styles(&[&a, &b, &lqr, &a]);
        assert_ne!(s[0].colour, s[1].colour);
        assert_eq!(s[0], s[3]);
        assert!(!LQR_COLOURS[..3].contains(&s[2].colour));
    }

    #[test]
    fn crossings_are_marked_where_the_ball_leaves_the_beam() {
        // x rises through L = 1 between t = 1 and 2 (at 1.5), comes back at 3.25, leaves
        // through -1 at 4.5.
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let x = [0.0, 0.5, 1.5, 1.5, -0.5, -1.5];
        let tr = ball_trace(&t, &x, 1.0, None);
        assert_eq!(tr.crossings, vec![(1.5, 1), (4.5, -1)]);
        assert_eq!(tr.intervals.len(), 2);
        let (a, b) = tr.intervals[0];
        assert_eq!(a, 1.5);
        assert_eq!(b, 3.25);
        assert_eq!(tr.intervals[1], (4.5, 5.0));
        // The on-beam pieces end on the bound: no solid line beyond the beam.
        for piece in &tr.on {
            assert!(piece.iter().all(|p| p.1.abs() <= 1.0 + 1e-12), "{piece:?}");
        }
        assert_eq!(tr.on[0].last(), Some(&(1.5, 1.0)));
        // Crossings the simulation located inside the step are used as given.
        let given = [Crossing { t: 1.61, side: 1 }, Crossing { t: 4.4, side: -1 }];
        let tr = ball_trace(&t, &x, 1.0, Some(&given));
        assert_eq!(tr.crossings, vec![(1.61, 1), (4.4, -1)]);
        assert_eq!(tr.intervals[0].0, 1.61);
        assert_eq!(tr.on[0].last(), Some(&(1.61, 1.0)));
    }

    #[test]
    fn the_figure_marks_every_crossing_of_a_run_in_range() {
        let sc = builtin("fig3").unwrap();
        let t: Vec<String> = (0..=10).map(|k| format!("{}", k as Real * 0.5)).collect();
        let mut csv = String::from("t,x,z1,z2,phi1,phi2,F1,F2,z1_ref,z2_ref\n");
        for (k, tk) in t.iter().enumerate() {
            let x = [0.0, 0.5, 1.5, 0.5, 0.0, -0.5, -2.0, -2.0, 0.0, 0.0, 0.0][k];
            csv.push_str(&format!("{tk},{x},2,2,0,0,1,-1,2,2\n"));
        }
        let table = RunTable::parse_csv(&csv).unwrap();
        let runs = vec![FigureRun {
            label: "lqr",
            controller: &sc.runs[0].controller,
            table: &table,
            crossings: None,
        }];
        let spec = FigureSpec {
            title: "t".into(),
            scenario: &sc,
            runs,
            range: None,
        };
        let fig = FigureData::build(&spec).unwrap();
        let ball = &fig.rows[0][0];
        let times: Vec<Real> = ball.markers.iter().map(|m| m.t).collect();
        // 0.5 -> 1.5 over [0.5, 1]: L at 0.75; -0.5 -> -2 over [2.5, 3]: -L at 2.5 + 0.5 / 3.
        assert_eq!(times, vec![0.75, 2.5 + 0.5 / 3.0]);
        assert_eq!(ball.markers[0].label, "0.75 s");
        assert_eq!(ball.markers[1].y, -1.0);
        assert_eq!(ball.shades.len(), 2);
        // Rows: ball, altitudes, forces, cable angles, tilt (no tension columns).
        assert_eq!(fig.rows.len(), 5);
        // A range that starts after the first crossing keeps only the second.
        let fig = FigureData::build(&FigureSpec {
            range: Some((1.0, 4.0)),
            ..spec
        })
        .unwrap();
        let times: Vec<Real> = fig.rows[0][0].markers.iter().map(|m| m.t).collect();
        assert_eq!(times, vec![2.5 + 0.5 / 3.0]);
        assert_eq!(fig.t_range, (1.0, 4.0));
    }

    #[test]
    fn tension_columns_add_a_row_and_bad_ranges_are_refused() {
        let sc = builtin("fig3").unwrap();
        let csv = "t,x,z1,z2,phi1,phi2,F1,F2,z1_ref,z2_ref,T1,T2\n0,0,2,2,0,0,0,0,2,2,70,71\n0.2,0,2,2,0,0,0,0,2,2,72,69\n";
        let table = RunTable::parse_csv(csv).unwrap();
        let spec = |range| FigureSpec {
            title: "t".into(),
            scenario: &sc,
            runs: vec![FigureRun {
                label: "lqr",
                controller: &sc.runs[0].controller,
                table: &table,
                crossings: None,
            }],
            range,
        };
        let fig = FigureData::build(&spec(None)).unwrap();
        assert_eq!(fig.rows.len(), 6);
        assert_eq!(fig.rows[5][1].y_label, "T2 [N]");
        assert_eq!(
            fig.rows[5][1].series[0].points,
            vec![(0.0, 71.0), (0.2, 69.0)]
        );
        for (a, b) in [(1.0, 0.5), (-1.0, 0.1), (5.0, 9.0), (0.0, Real::NAN)] {
            let e = FigureData::build(&spec(Some((a, b)))).unwrap_err();
            assert!(matches!(e, FigureError::Range { .. }), "{e}");
        }
    }

    #[test]
    fn fig5_events_say_what_happened() {
        let marks = event_marks(&builtin("fig5").unwrap());
        let text: Vec<(Real, &str)> = marks.iter().map(|m| (m.t, m.label.as_str())).collect();
        assert_eq!(
            text,
            vec![
                (15.0, "x = 0.5 m"),
                (20.0, "z1 = 1.2 m"),
                (28.0, "z1 = 2.7 m"),
                (30.0, "z1_ref, z2_ref = 3.5 m"),
                (40.0, "z1_ref, z2_ref = 2 m"),
            ]
        );
    }

    #[test]
    fn tilt_follows_the_geometry() {
        // Cables vertical, drone n 2L higher than drone 1 (beam ends 2L apart in x):
        // 45 degrees.
        let t = beam_tilt(1.0, 1.0, [2.0, 0.0], [4.0, 0.0]);
        assert!((t - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        // Level and at rest: 0.
        assert_eq!(beam_tilt(1.0, 1.0, [2.0, 0.0], [2.0, 0.0]), 0.0);
    }

    #[test]
    fn csv_errors_name_the_line() {
        let e = RunTable::parse_csv("t,x\n0,1\n0.2\n").unwrap_err();
        assert_eq!(e.to_string(), "line 3: 1 cells, the header has 2");
        let e = RunTable::parse_csv("t,x\n1,0\n0.5,0\n").unwrap_err();
        assert!(
            e.to_string().starts_with("line 3: `t` = 0.5 after 1"),
            "{e}"
        );
        assert!(RunTable::parse_csv("").is_err());
        assert!(RunTable::parse_csv("t,x\n").is_err());
        let e = RunTable::parse_csv("a,b\n1,2\n").unwrap_err();
        assert!(matches!(e, FigureError::MissingColumn { .. }));
    }
}

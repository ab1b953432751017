//! The scene: what is drawn at each frame, as primitives in world coordinates (m, +x from
//! drone 1 towards drone n, +z up) with named styles. The page and the GIF both draw these
//! and nothing else, so the two show the same picture.
//!
//! Geometry (DESIGN.md section 1, through [`Multibody::positions`], the model's own point
//! map, so the paper model and the exact plant are drawn by the same formulas):
//!
//! ```text
//! drone i     (a_i, z_i)                       a_i = -L + 2L (i-1)/(n-1)
//! cable end i e_i = (a_i + s_i h sin phi_i, z_i - h cos phi_i)   s_i = +1 left of the centre, -1 right
//! beam        e_1 .. e_n     c = (e_n - e_1) / 2L,  O = e_1 + L c
//! ball        O + x c        (drawn resting on the beam: + r n, n the beam's upward normal)
//! lift i      an arrow up from drone i, of length  f_i / (m_di g) * LIFT_LENGTH,  f_i = hover_i + F_i
//! reference i a dash at (a_i, z_ref_i)
//! ```

use crate::control::InputBounds;
use crate::model::{
    Ball, Multibody, MultibodyError, ParamError, Params, Quantity, StateLayout, Variant,
};
use crate::sim::{Crossing, Event, EventAction, Sample};
use crate::Real;
use serde::Serialize;

/// Length of a lift arrow at the drone's own weight `m_di g`, in cable lengths.
pub const LIFT_LENGTH: Real = 0.5;
/// The ball's drawn radius, in half beam lengths.
pub const BALL_RADIUS: Real = 0.07;
/// A ball off the beam is drawn at most this many half lengths from the centre (on the
/// beam's line; the model keeps integrating it there, which is not physics).
pub const BALL_CLIP: Real = 1.6;
/// How long an event's caption stays in the picture after it, s.
pub const EVENT_CAPTION: Real = 3.0;
/// Text height, in thousandths of the picture's height.
pub const TEXT_SIZE: Real = 40.0;
/// Most frames per run (longer runs are drawn every k-th sample).
pub const MAX_FRAMES: usize = 3000;

/// What a primitive stands for; each renderer maps a style to one colour and width
/// ([`Style::colour`], [`Style::width`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Style {
    /// The ground `z = 0`.
    Ground,
    /// The scale bar and its text.
    Scale,
    /// A drone's body.
    Drone,
    /// A cable.
    Cable,
    /// The beam.
    Beam,
    /// The ball on the beam (`|x| <= L`).
    BallOn,
    /// The ball off the beam (`|x| > L`), and the caption saying so.
    BallOff,
    /// A lift force within its bounds.
    Lift,
    /// A lift force outside its bounds.
    LiftOutside,
    /// An altitude reference.
    Reference,
    /// Captions (run, time).
    Text,
    /// An event's caption.
    Event,
}

impl Style {
    /// Every style, in palette order.
    pub const ALL: [Style; 12] = [
        Style::Ground,
        Style::Scale,
        Style::Drone,
        Style::Cable,
        Style::Beam,
        Style::BallOn,
        Style::BallOff,
        Style::Lift,
        Style::LiftOutside,
        Style::Reference,
        Style::Text,
        Style::Event,
    ];

    /// Colour, RGB.
    pub fn colour(self) -> [u8; 3] {
        match self {
            Style::Ground => [120, 110, 95],
            Style::Scale => [90, 90, 90],
            Style::Drone => [40, 40, 48],
            Style::Cable => [110, 110, 110],
            Style::Beam => [139, 90, 43],
            Style::BallOn => [31, 119, 180],
            Style::BallOff => [214, 39, 40],
            Style::Lift => [44, 160, 44],
            Style::LiftOutside => [255, 127, 14],
            Style::Reference => [148, 103, 189],
            Style::Text => [20, 20, 20],
            Style::Event => [140, 86, 75],
        }
    }

    /// Line width, in thousandths of the picture's height.
    pub fn width(self) -> Real {
        match self {
            Style::Beam => 9.0,
            Style::Lift | Style::LiftOutside => 5.0,
            Style::Cable | Style::Ground | Style::Scale => 3.0,
            _ => 4.0,
        }
    }
}

/// A point in world coordinates `[x, z]`, m.
pub type Point = [Real; 2];

/// One drawing primitive.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "k", rename_all = "snake_case")]
pub enum Shape {
    /// A segment from `a` to `b`.
    Line {
        /// Start.
        a: Point,
        /// End.
        b: Point,
        /// Style.
        s: Style,
    },
    /// A filled disc.
    Disc {
        /// Centre.
        c: Point,
        /// Radius, m.
        r: Real,
        /// Style.
        s: Style,
    },
    /// A filled axis-aligned rectangle.
    Rect {
        /// Centre.
        c: Point,
        /// Width and height, m.
        size: [Real; 2],
        /// Style.
        s: Style,
    },
    /// An arrow from `a` to `b` (head at `b`).
    Arrow {
        /// Tail.
        a: Point,
        /// Head.
        b: Point,
        /// Style.
        s: Style,
    },
    /// A reference marker: a dash of half width `w` with a diamond at `c`.
    Marker {
        /// Centre.
        c: Point,
        /// Half width, m.
        w: Real,
        /// Style.
        s: Style,
    },
    /// Text whose top-left corner is at `at`.
    Text {
        /// Top-left corner.
        at: Point,
        /// The text.
        text: String,
        /// Style.
        s: Style,
    },
}

impl Shape {
    /// Its style.
    pub fn style(&self) -> Style {
        match self {
            Shape::Line { s, .. }
            | Shape::Disc { s, .. }
            | Shape::Rect { s, .. }
            | Shape::Arrow { s, .. }
            | Shape::Marker { s, .. }
            | Shape::Text { s, .. } => *s,
        }
    }

    /// Its anchor points (for extents).
    fn points(&self) -> Vec<Point> {
        match self {
            Shape::Line { a, b, .. } | Shape::Arrow { a, b, .. } => vec![*a, *b],
            Shape::Disc { c, .. } | Shape::Rect { c, .. } | Shape::Marker { c, .. } => vec![*c],
            Shape::Text { at, .. } => vec![*at],
        }
    }
}

/// The bodies at one sample, in world coordinates (what the test of the geometry reads).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bodies {
    /// Drone positions `(a_i, z_i)`.
    pub drones: Vec<Point>,
    /// Cable ends `e_i`.
    pub cable_ends: Vec<Point>,
    /// Beam ends `O - L c`, `O + L c`.
    pub beam: [Point; 2],
    /// The ball's point on the beam's line, `O + x c`.
    pub ball: Point,
    /// Whether `|x| <= L`.
    pub ball_on: bool,
}

/// One frame: its time and what is drawn.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Time, s.
    pub t: Real,
    /// Primitives, in drawing order. Every frame of a run has the same sequence of shape
    /// kinds, so a renderer may interpolate coordinates between frames.
    pub shapes: Vec<Shape>,
}

/// The view box in world coordinates, m: `[x_min, x_max]`, `[z_min, z_max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct View {
    /// Horizontal range.
    pub x: [Real; 2],
    /// Vertical range.
    pub z: [Real; 2],
}

/// A timed event with its caption (`20 s: z1 set to 1.2 m`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventMark {
    /// Time, s.
    pub t: Real,
    /// What happened.
    pub text: String,
}

/// One run's animation and its plotted series (sample grid).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunScene {
    /// The run's label.
    pub label: String,
    /// Frames, in time order.
    pub frames: Vec<Frame>,
    /// Times of the plotted series, s.
    pub t: Vec<Real>,
    /// Ball position `x`, m.
    pub x: Vec<Real>,
    /// Altitudes `z_i`, m, per drone.
    pub z: Vec<Vec<Real>>,
    /// Altitude references, m, per drone.
    pub z_ref: Vec<Vec<Real>>,
    /// Lift deviations `F_i`, N, per drone.
    pub f: Vec<Vec<Real>>,
    /// Cable tensions `T_i`, N, per cable (empty on the linear plants).
    pub tension: Vec<Vec<Real>>,
    /// Times the ball left the beam, s.
    pub falls: Vec<Real>,
    /// Why the run stopped early, if it did.
    pub stopped: Option<String>,
}

/// Everything an animation shows: a title, the view shared by all runs (one scale), the
/// static shapes, the runs side by side on one clock, the events, and the bounds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scene {
    /// Title.
    pub title: String,
    /// The view box of every run's panel.
    pub view: View,
    /// Shapes drawn under every frame (ground, scale bar).
    pub background: Vec<Shape>,
    /// The runs, side by side.
    pub runs: Vec<RunScene>,
    /// The events.
    pub events: Vec<EventMark>,
    /// Half beam length `L`, m.
    pub half_length: Real,
    /// Lift bounds, N: lower and upper per drone.
    pub bounds: [Vec<Real>; 2],
    /// Time of the last frame of any run, s (the shared clock's end).
    pub t_end: Real,
    /// Colours and line widths of the styles, by name.
    pub palette: Vec<(Style, [u8; 3], Real)>,
    /// Text height, thousandths of the picture's height ([`TEXT_SIZE`]).
    pub text_size: Real,
}

/// What an animation is made of: the system (parameters, layout, bounds), the events and
/// the runs' samples.
#[derive(Debug, Clone)]
pub struct Animation<'a> {
    /// Title.
    pub title: String,
    /// Parameters (lengths, masses: the geometry and the hover lifts).
    pub params: &'a Params,
    /// Lift bounds.
    pub bounds: &'a InputBounds,
    /// The scenario's events.
    pub events: &'a [Event],
    /// The runs: label, samples (state, input, reference per step), ball crossings, and
    /// why the run stopped early, if it did.
    pub runs: Vec<RunInput<'a>>,
    /// The cable tensions of the plant the runs flew on (`None`: not shown, as on the
    /// linear plants): plotted, and written beside each frame's time.
    pub tensions: Option<crate::report::TensionColumns>,
}

/// One run of an [`Animation`].
#[derive(Debug, Clone, Copy)]
pub struct RunInput<'a> {
    /// Label.
    pub label: &'a str,
    /// The control steps.
    pub samples: &'a [Sample],
    /// Outward crossings of `|x| = L`.
    pub crossings: &'a [Crossing],
    /// Why the run stopped early.
    pub stopped: Option<&'a str>,
}

/// A scene that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The parameters are not a valid system.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The model refused a configuration.
    #[error(transparent)]
    Model(#[from] MultibodyError),
    /// A sample's state or input has the wrong length.
    #[error(
        "run `{run}`: sample {k} has {got} states, the layout of {drones} drones needs {want}"
    )]
    Size {
        /// The run's label.
        run: String,
        /// Sample index.
        k: usize,
        /// Its length.
        got: usize,
        /// The expected length.
        want: usize,
        /// Drones.
        drones: usize,
    },
    /// Nothing to draw.
    #[error("nothing to animate: {0}")]
    Empty(String),
}

/// The geometry of a team: the model's point map and the cable directions.
pub struct Geometry {
    model: Multibody,
    layout: StateLayout,
    params: Params,
}

impl Geometry {
    /// The geometry of the system `params` describes.
    pub fn new(params: &Params) -> Result<Self, SceneError> {
        // Point positions do not depend on the paper switches (they change the kinetic
        // weights and the constraints only), so one map serves every plant.
        let model = Multibody::new(params, Variant::Paper, Ball::Sliding)?;
        Ok(Geometry {
            layout: model.layout(),
            params: params.clone(),
            model,
        })
    }

    /// The bodies at state `x` (state order).
    pub fn bodies(&self, x: &[Real]) -> Bodies {
        let n = self.layout.n_drones;
        let np = self.layout.n_positions();
        let q = &x[np..2 * np];
        let (p, _) = self.model.positions(q);
        let (l, h) = (self.params.half_length, self.params.cable);
        let drones: Vec<Point> = (0..n).map(|i| [p[2 * i], p[2 * i + 1]]).collect();
        let cable_ends = drones
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let phi = q[self.layout.position(Quantity::CableAngle(i)) - np];
                // Positive angles tilt inward (the model's convention: +1 at and left of
                // the centre).
                let inward = if d[0] > 0.0 { -1.0 } else { 1.0 };
                [d[0] + inward * h * phi.sin(), d[1] - h * phi.cos()]
            })
            .collect();
        let k = 2 * n;
        let (o, c) = ([p[k], p[k + 1]], [p[k + 2], p[k + 3]]);
        let xb = q[0];
        Bodies {
            drones,
            cable_ends,
            beam: [
                [o[0] - l * c[0], o[1] - l * c[1]],
                [o[0] + l * c[0], o[1] + l * c[1]],
            ],
            ball: [p[k + 4], p[k + 5]],
            ball_on: xb.abs() <= l,
        }
    }
}

/// Rounds to 0.1 mm (or 1e-4 of the unit): the page's JSON stays short.
fn round(v: Real) -> Real {
    (v * 1e4).round() / 1e4
}

fn rp(p: Point) -> Point {
    [round(p[0]), round(p[1])]
}

/// A number for a caption: up to 3 significant decimals, no trailing zeros.
fn num(v: Real) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Captions of the events (`15 s: x set to 0.5 m`, `30 s: reference z1 to 3.5 m`).
pub fn event_marks(layout: StateLayout, events: &[Event]) -> Vec<EventMark> {
    let names = layout.state_names();
    let unit = |i: usize| {
        if names[i].starts_with("phi") {
            "rad"
        } else {
            "m"
        }
    };
    events
        .iter()
        .map(|e| {
            let what = match &e.action {
                EventAction::SetState { index, value } => {
                    format!("{} set to {} {}", names[*index], num(*value), unit(*index))
                }
                EventAction::SetReference { index, value } => {
                    format!(
                        "reference {} to {} {}",
                        names[*index],
                        num(*value),
                        unit(*index)
                    )
                }
            };
            EventMark {
                t: e.t,
                text: format!("{} s: {what}", num(e.t)),
            }
        })
        .collect()
}

impl Animation<'_> {
    /// The scene: frames on the sample grid (every k-th sample beyond [`MAX_FRAMES`]).
    pub fn scene(&self) -> Result<Scene, SceneError> {
        let geometry = Geometry::new(self.params)?;
        let layout = geometry.layout;
        let n = layout.n_drones;
        if self.runs.is_empty() {
            return Err(SceneError::Empty("no runs".into()));
        }
        let events = event_marks(layout, self.events);
        let (l, h) = (self.params.half_length, self.params.cable);
        let hover: Vec<Real> = (0..n).map(|i| self.params.hover_lift(i)).collect();
        let weight: Vec<Real> = (0..n)
            .map(|i| self.params.m_drones[i] * self.params.gravity)
            .collect();
        let ix = layout.position(Quantity::BallPosition);
        let mut runs = vec![];
        for run in &self.runs {
            let samples: Vec<&Sample> = run
                .samples
                .iter()
                .filter(|s| s.x.iter().chain(&s.u).all(|v| v.is_finite()))
                .collect();
            for (k, s) in samples.iter().enumerate() {
                if s.x.len() != layout.n_states() || s.u.len() != n || s.x_ref.len() != s.x.len() {
                    return Err(SceneError::Size {
                        run: run.label.into(),
                        k,
                        got: s.x.len(),
                        want: layout.n_states(),
                        drones: n,
                    });
                }
            }
            // Tensions at every sample, per cable (as the run CSV's T1..Tn).
            let mut tension: Vec<Vec<Real>> = vec![];
            if let Some(source) = &self.tensions {
                use crate::report::CsvColumns;
                let mut source = source.clone();
                let mut values = vec![0.0; n];
                tension = vec![Vec::with_capacity(samples.len()); n];
                for (k, s) in samples.iter().enumerate() {
                    let ok = source.step(&s.view(k), &mut values);
                    for (c, &v) in tension.iter_mut().zip(&values) {
                        c.push(if ok { round(v) } else { Real::NAN });
                    }
                }
            }
            let stride = samples.len().div_ceil(MAX_FRAMES).max(1);
            let mut frames = vec![];
            for (k, s) in samples.iter().enumerate().step_by(stride) {
                let t: Vec<Real> = tension.iter().map(|c| c[k]).collect();
                frames.push(self.frame(&geometry, s, run.label, &events, &hover, &weight, &t));
            }
            let series = |v: &dyn Fn(&Sample) -> Real| -> Vec<Real> {
                samples.iter().map(|s| round(v(s))).collect()
            };
            runs.push(RunScene {
                label: run.label.into(),
                frames,
                t: samples.iter().map(|s| round(s.t)).collect(),
                x: samples.iter().map(|s| round(s.x[ix])).collect(),
                z: (0..n)
                    .map(|i| {
                        let j = layout.position(Quantity::Altitude(i));
                        series(&|s: &Sample| s.x[j])
                    })
                    .collect(),
                z_ref: (0..n)
                    .map(|i| {
                        let j = layout.position(Quantity::Altitude(i));
                        series(&|s: &Sample| s.x_ref[j])
                    })
                    .collect(),
                f: (0..n).map(|i| series(&|s: &Sample| s.u[i])).collect(),
                tension,
                falls: run.crossings.iter().map(|c| round(c.t)).collect(),
                stopped: run.stopped.map(Into::into),
            });
        }
        if runs.iter().all(|r| r.frames.is_empty()) {
            return Err(SceneError::Empty("no finite sample in any run".into()));
        }
        let view = view_of(&runs, l, h);
        let t_end = runs
            .iter()
            .filter_map(|r| r.frames.last().map(|f| f.t))
            .fold(0.0, Real::max);
        let mut scene = Scene {
            title: self.title.clone(),
            background: background(&view),
            view,
            runs,
            events,
            half_length: l,
            bounds: [self.bounds.lower.clone(), self.bounds.upper.clone()],
            t_end,
            palette: Style::ALL
                .iter()
                .map(|&s| (s, s.colour(), s.width()))
                .collect(),
            text_size: TEXT_SIZE,
        };
        place_captions(&mut scene);
        Ok(scene)
    }

    /// The shapes at sample `s`.
    fn frame(
        &self,
        geometry: &Geometry,
        s: &Sample,
        label: &str,
        events: &[EventMark],
        hover: &[Real],
        weight: &[Real],
        tension: &[Real],
    ) -> Frame {
        let layout = geometry.layout;
        let (l, h) = (self.params.half_length, self.params.cable);
        let b = geometry.bodies(&s.x);
        let mut shapes = vec![];
        let dir = [
            (b.beam[1][0] - b.beam[0][0]) / (2.0 * l),
            (b.beam[1][1] - b.beam[0][1]) / (2.0 * l),
        ];
        // Cables, then the beam, then the ball on it.
        for (d, e) in b.drones.iter().zip(&b.cable_ends) {
            shapes.push(Shape::Line {
                a: rp(*d),
                b: rp(*e),
                s: Style::Cable,
            });
        }
        shapes.push(Shape::Line {
            a: rp(b.beam[0]),
            b: rp(b.beam[1]),
            s: Style::Beam,
        });
        let x = s.x[layout.position(Quantity::BallPosition)];
        let xc = x.clamp(-BALL_CLIP * l, BALL_CLIP * l);
        let centre = [b.ball[0] + (xc - x) * dir[0], b.ball[1] + (xc - x) * dir[1]];
        let norm = dir[0].hypot(dir[1]).max(1e-12);
        let up = [-dir[1] / norm, dir[0] / norm];
        let r = BALL_RADIUS * l;
        shapes.push(Shape::Disc {
            c: rp([centre[0] + r * up[0], centre[1] + r * up[1]]),
            r: round(r),
            s: if b.ball_on {
                Style::BallOn
            } else {
                Style::BallOff
            },
        });
        // Drones, their lifts and references.
        for (i, d) in b.drones.iter().enumerate() {
            let f = hover[i] + s.u[i];
            let len = f / weight[i] * LIFT_LENGTH * h;
            let outside = s.u[i] < self.bounds.lower[i] || s.u[i] > self.bounds.upper[i];
            shapes.push(Shape::Arrow {
                a: rp([d[0], d[1] + 0.06 * l]),
                b: rp([d[0], d[1] + 0.06 * l + len]),
                s: if outside {
                    Style::LiftOutside
                } else {
                    Style::Lift
                },
            });
            let zr = s.x_ref[layout.position(Quantity::Altitude(i))];
            shapes.push(Shape::Marker {
                c: rp([d[0], zr]),
                w: round(0.3 * l),
                s: Style::Reference,
            });
            shapes.push(Shape::Rect {
                c: rp(*d),
                size: [round(0.5 * l), round(0.1 * l)],
                s: Style::Drone,
            });
        }
        Frame {
            t: round(s.t),
            shapes,
        }
        .with_captions(label, events, b.ball_on, tension)
    }
}

impl Frame {
    /// Captions are placed by the view once it is known; here they are kept at the origin
    /// and moved by [`place_captions`].
    fn with_captions(
        mut self,
        label: &str,
        events: &[EventMark],
        ball_on: bool,
        tension: &[Real],
    ) -> Frame {
        let t = self.t;
        let mut first = format!("{label}   t = {t:.1} s");
        if !tension.is_empty() {
            let values: Vec<String> = tension
                .iter()
                .map(|&v| {
                    if v.is_finite() {
                        format!("{v:.0}")
                    } else {
                        "-".into()
                    }
                })
                .collect();
            first.push_str(&format!("   T = {} N", values.join(", ")));
        }
        self.shapes.push(Shape::Text {
            at: [0.0, 0.0],
            text: first,
            s: Style::Text,
        });
        let recent = events
            .iter()
            .rev()
            .find(|e| e.t <= t + 1e-9 && t < e.t + EVENT_CAPTION);
        self.shapes.push(Shape::Text {
            at: [0.0, 0.0],
            text: recent.map(|e| e.text.clone()).unwrap_or_default(),
            s: Style::Event,
        });
        self.shapes.push(Shape::Text {
            at: [0.0, 0.0],
            text: if ball_on {
                String::new()
            } else {
                "ball off the beam".into()
            },
            s: Style::BallOff,
        });
        self
    }
}

/// The view over every drawn body of every run (altitudes by their 1st-99th percentiles,
/// so a diverging run does not shrink the others to a dot), with room for the lifts above
/// and three caption lines at the top.
fn view_of(runs: &[RunScene], l: Real, h: Real) -> View {
    let mut xs = vec![];
    let mut zs = vec![];
    for f in runs.iter().flat_map(|r| &r.frames) {
        for s in &f.shapes {
            if matches!(s, Shape::Text { .. }) {
                continue;
            }
            for p in s.points() {
                xs.push(p[0]);
                zs.push(p[1]);
            }
        }
    }
    let quantile = |v: &mut Vec<Real>, q: Real| -> Real {
        v.sort_by(|a, b| a.total_cmp(b));
        v[((v.len() - 1) as Real * q).round() as usize]
    };
    let x0 = quantile(&mut xs, 0.0).min(-(BALL_CLIP + BALL_RADIUS) * l) - 0.1 * l;
    let x1 = quantile(&mut xs, 1.0).max((BALL_CLIP + BALL_RADIUS) * l) + 0.1 * l;
    let low = quantile(&mut zs, 0.01);
    // The ground is shown when the team flies within two cable lengths of it.
    let z0 = if low < 2.0 * h {
        low.min(0.0) - 0.15 * h
    } else {
        low - 0.3 * h
    };
    let z1 = quantile(&mut zs, 0.99) + 0.2 * h;
    let width = x1 - x0;
    // Three caption lines, each 5 % of the height.
    let height = (z1 - z0).max(0.6 * width);
    let captions = 0.18 * height / 0.82;
    let z1 = z0 + height + captions;
    View {
        x: [round(x0), round(x1)],
        z: [round(z0), round(z1)],
    }
}

/// Ground (when in view) and a 1 m scale bar in the top-right corner.
fn background(view: &View) -> Vec<Shape> {
    let mut shapes = vec![];
    if view.z[0] < 0.0 && view.z[1] > 0.0 {
        shapes.push(Shape::Line {
            a: [view.x[0], 0.0],
            b: [view.x[1], 0.0],
            s: Style::Ground,
        });
    }
    let height = view.z[1] - view.z[0];
    let bar = 1.0_f64.min(0.4 * (view.x[1] - view.x[0]));
    let (x, z) = (view.x[1] - 0.04 * height - bar, view.z[1] - 0.035 * height);
    shapes.push(Shape::Line {
        a: rp([x, z]),
        b: rp([x + bar, z]),
        s: Style::Scale,
    });
    shapes.push(Shape::Text {
        at: rp([x, z - 0.015 * height]),
        text: format!("{} m", num(bar)),
        s: Style::Scale,
    });
    shapes
}

/// Moves the three captions of every frame to the top-left of the view, one line each.
fn place_captions(scene: &mut Scene) {
    let v = scene.view;
    let height = v.z[1] - v.z[0];
    for f in scene.runs.iter_mut().flat_map(|r| &mut r.frames) {
        let mut line = 0;
        for s in &mut f.shapes {
            if let Shape::Text { at, .. } = s {
                *at = rp([
                    v.x[0] + 0.03 * height,
                    v.z[1] - (0.015 + 0.055 * line as Real) * height,
                ]);
                line += 1;
            }
        }
    }
}

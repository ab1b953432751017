//! The study's set-up as its scenarios define it: parameters, sampling period, controller
//! weights, bounds, start and references (REPORT.md's first table).

use crate::control::{InputBounds, MpcSettings, Softness, Terminal};
use crate::model::{StateLayout, Params};
use crate::scenario::{ControllerSpec, Scenario};
use crate::Real;
use serde::Serialize;

/// A diagonal weight `diag(w)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Weights {
    /// Diagonal of `Q`.
    pub q: Vec<Real>,
    /// Diagonal of `R`.
    pub r: Vec<Real>,
}

/// The MPC's set-up: horizon, weights, terminal cost and the first state bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MpcSetUp {
    /// Horizon `N`.
    pub horizon: usize,
    /// Diagonal of `Q`.
    pub q: Vec<Real>,
    /// Diagonal of `R`.
    pub r: Vec<Real>,
    /// The terminal cost, as text (`no terminal cost`, ..).
    pub terminal: &'static str,
    /// The ball bound, if any.
    pub ball_bound: Option<BoundSetUp>,
}

/// A state bound `lower <= x_i <= upper`, hard or soft.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundSetUp {
    /// State index.
    pub index: usize,
    /// Lower bound.
    pub lower: Real,
    /// Upper bound.
    pub upper: Real,
    /// L1 weight of the slack (`None`: hard).
    pub l1: Option<Real>,
    /// Quadratic weight of the slack (`None`: hard).
    pub quadratic: Option<Real>,
}

impl MpcSetUp {
    fn of(m: &MpcSettings) -> Self {
        MpcSetUp {
            horizon: m.horizon,
            q: m.q.clone(),
            r: m.r.clone(),
            terminal: match m.terminal {
                Terminal::None => "no terminal cost",
                Terminal::Riccati => "Riccati terminal cost",
            },
            ball_bound: m.state_bounds.first().map(|b| {
                let (l1, quadratic) = match b.softness {
                    Softness::Hard => (None, None),
                    Softness::Soft { l1, quadratic } => (Some(l1), Some(quadratic)),
                };
                BoundSetUp {
                    index: b.index,
                    lower: b.lower,
                    upper: b.upper,
                    l1,
                    quadratic,
                }
            }),
        }
    }
}

/// A named state component and its value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateValue {
    /// State name (`z1`, `x_dot`, ..).
    pub name: String,
    /// Value.
    pub value: Real,
    /// Unit.
    pub unit: String,
}

/// The set-up of the study's experiments.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetUp {
    /// Physical parameters.
    pub params: Params,
    /// Sampling period, s (ZOH).
    pub ts: Real,
    /// fig3's LQR weights.
    pub lqr: Option<Weights>,
    /// fig4's LQR input weights `r` (`R = r I`), in order, each once.
    pub fig4_r: Vec<Real>,
    /// fig3's MPC.
    pub mpc: Option<MpcSetUp>,
    /// Input bounds, N (hard).
    pub input_bounds: InputBounds,
    /// Number of states.
    pub n_states: usize,
    /// The start's nonzero components (the rest is 0).
    pub start: Vec<StateValue>,
    /// The references' nonzero components.
    pub references: Vec<StateValue>,
}

/// State components in reading order (positions, then rates) with names and units.
fn components(layout: StateLayout) -> Vec<(usize, String, String)> {
    let qs = layout.quantities();
    let mut out: Vec<(usize, String, String)> = qs
        .iter()
        .map(|&q| {
            (
                layout.position(q),
                StateLayout::name(q),
                StateLayout::unit(q).to_string(),
            )
        })
        .collect();
    out.extend(qs.iter().map(|&q| {
        (
            layout.rate(q),
            format!("{}_dot", StateLayout::name(q)),
            format!("{}/s", StateLayout::unit(q)),
        )
    }));
    out
}

fn nonzero(layout: StateLayout, x: &[Real]) -> Vec<StateValue> {
    components(layout)
        .into_iter()
        .filter_map(|(i, name, unit)| {
            let value = x.get(i).copied().unwrap_or(0.0);
            (value != 0.0).then_some(StateValue { name, value, unit })
        })
        .collect()
}

impl SetUp {
    /// The set-up of fig3 (parameters, start, its LQR and MPC) and fig4 (its LQR weights).
    pub fn of(fig3: &Scenario, fig4: &Scenario) -> Self {
        let lqr = fig3.runs.iter().find_map(|r| match &r.controller {
            ControllerSpec::Lqr { q, r, .. } => Some(Weights {
                q: q.clone(),
                r: r.clone(),
            }),
            _ => None,
        });
        let mpc = fig3.runs.iter().find_map(|r| match &r.controller {
            ControllerSpec::Mpc(m) => Some(MpcSetUp::of(m)),
            _ => None,
        });
        let mut fig4_r: Vec<Real> = vec![];
        for run in &fig4.runs {
            if let ControllerSpec::Lqr { r, .. } = &run.controller {
                if let Some(&r0) = r.first() {
                    if !fig4_r.contains(&r0) {
                        fig4_r.push(r0);
                    }
                }
            }
        }
        let layout = fig3.layout();
        SetUp {
            params: fig3.params.clone(),
            ts: fig3.ts,
            lqr,
            fig4_r,
            mpc,
            input_bounds: fig3.input_bounds.clone(),
            n_states: layout.n_states(),
            start: nonzero(layout, &fig3.x0),
            references: nonzero(layout, &fig3.x_ref),
        }
    }

    /// The set-up as `(quantity, value)` rows.
    pub fn rows(&self) -> Vec<(&'static str, String)> {
        let p = &self.params;
        let mut rows = vec![
            ("ball mass m_b", format!("{} kg", p.m_ball)),
            ("beam mass m_B", format!("{} kg", p.m_beam)),
            ("beam length 2L", format!("{} m", 2.0 * p.half_length)),
            ("drone masses", format!("{:?} kg", p.m_drones)),
            ("cable length h", format!("{} m", p.cable)),
            ("cable damping mu", format!("{} 1/s", p.damping)),
            ("gravity g", format!("{} m/s^2", p.gravity)),
            ("sampling Ts (ZOH)", format!("{} s", self.ts)),
        ];
        if let Some(w) = &self.lqr {
            let fig4: Vec<String> = self.fig4_r.iter().map(|r| r.to_string()).collect();
            rows.push((
                "LQR",
                format!(
                    "Q = {}, R = {} (fig4: {})",
                    weight(&w.q),
                    weight(&w.r),
                    fig4.join(", ")
                ),
            ));
        }
        if let Some(m) = &self.mpc {
            rows.push((
                "MPC",
                format!(
                    "N = {}, Q = {}, R = {}, {}",
                    m.horizon,
                    weight(&m.q),
                    weight(&m.r),
                    m.terminal
                ),
            ));
        }
        let softening = match self.mpc.as_ref().and_then(|m| m.ball_bound.as_ref()) {
            Some(BoundSetUp {
                l1: Some(l1),
                quadratic: Some(quadratic),
                ..
            }) => format!("soft: L1 weight {l1}, quadratic weight {quadratic}"),
            Some(_) => "hard".to_string(),
            None => "none".into(),
        };
        rows.push((
            "bounds",
            format!(
                "F_i in [{}, {}] N (hard), |x| <= {} m ({softening})",
                first(&self.input_bounds.lower),
                first(&self.input_bounds.upper),
                p.half_length
            ),
        ));
        rows.push(("start, references", self.start_and_references()));
        rows
    }

    /// `z1 = 4.5 m, z2 = 3.5 m, rest 0; z_ref = 2 m`.
    fn start_and_references(&self) -> String {
        let list = |v: &[StateValue], suffix: &str| -> Vec<String> {
            v.iter()
                .map(|s| format!("{}{suffix} = {} {}", s.name, s.value, s.unit))
                .collect()
        };
        let mut start = list(&self.start, "");
        if self.start.len() < self.n_states {
            start.push("rest 0".into());
        }
        let altitudes = self.references.iter().all(|s| s.name.starts_with('z'));
        let refs = match self.references.first() {
            None => "references 0".to_string(),
            Some(r0)
                if altitudes
                    && self.references.len() == self.params.m_drones.len()
                    && self.references.iter().all(|s| s.value == r0.value) =>
            {
                format!("z_ref = {} {}", r0.value, r0.unit)
            }
            Some(_) => list(&self.references, "_ref").join(", "),
        };
        format!("{}; {refs}", start.join(", "))
    }
}

fn first(v: &[Real]) -> Real {
    v.first().copied().unwrap_or(Real::NAN)
}

/// `I_10`, `0.004 I_2`, or `diag(1, 2)`.
fn weight(w: &[Real]) -> String {
    match w.first() {
        Some(&c) if w.iter().all(|&v| v == c) => {
            if c == 1.0 {
                format!("I_{}", w.len())
            } else {
                format!("{c} I_{}", w.len())
            }
        }
        _ => format!(
            "diag({})",
            w.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::builtin;

    #[test]
    fn the_set_up_is_read_from_the_scenarios() {
        let (mut fig3, fig4) = (builtin("fig3").unwrap(), builtin("fig4").unwrap());
        let rows = SetUp::of(&fig3, &fig4).rows();
        let get = |rows: &[(&str, String)], k: &str| {
            rows.iter()
                .find(|(q, _)| *q == k)
                .map(|(_, v)| v.clone())
                .unwrap()
        };
        assert_eq!(
            get(&rows, "LQR"),
            "Q = I_10, R = 0.004 I_2 (fig4: 0.008, 0.004, 0.001)"
        );
        assert_eq!(
            get(&rows, "start, references"),
            "z1 = 4.5 m, z2 = 3.5 m, rest 0; z_ref = 2 m"
        );
        // Change the scenario: the set-up follows.
        let z1 = fig3.layout().position(crate::model::Quantity::Altitude(0));
        fig3.x0[z1] = 5.0;
        fig3.x_ref[z1] = 3.0;
        fig3.ts = 0.1;
        if let ControllerSpec::Mpc(m) = &mut fig3.runs[1].controller {
            m.horizon = 20;
            m.r = vec![0.01, 0.02];
        }
        let rows = SetUp::of(&fig3, &fig4).rows();
        assert_eq!(
            get(&rows, "start, references"),
            "z1 = 5 m, z2 = 3.5 m, rest 0; z1_ref = 3 m, z2_ref = 2 m"
        );
        assert_eq!(get(&rows, "sampling Ts (ZOH)"), "0.1 s");
        assert!(get(&rows, "MPC").starts_with("N = 20, Q = I_10, R = diag(0.01, 0.02)"));
    }
}

//! Further columns of a run's CSV ([`super::CsvWriter::with_columns`]): a [`CsvColumns`]
//! source names its columns once and fills one value per column at every control step and
//! at the final row; the writer appends them after `k`, in the order given.
//!
//! [`TensionColumns`] is one such source: the tension of every cable, `T1..Tn` (N), on a
//! multibody plant, from the logged state and the held command, as
//! [`Multibody::cable_tensions_in`] computes it (with the plant's drag and wind):
//! `T_i = (f_i + D_zi - m_di (g + z_i'')) / cos phi_i`, the same values
//! [`crate::sim::TensionWatch`] reduces to its summary at the samples. The linear plants
//! have no cables under tension ([`TensionColumns::of`] gives `None`).

use crate::air::WindField;
use crate::model::{Multibody, Variant, Workspace};
use crate::scenario::{PlantKind, Scenario, ScenarioError};
use crate::sim::{End, Step};
use crate::Real;

/// A source of further CSV columns (see the module documentation). Filling a row must not
/// allocate: the writer hands a slice of [`CsvColumns::names`]' length.
pub trait CsvColumns {
    /// The column names, in order.
    fn names(&self) -> Vec<String>;
    /// The values at control step `step` into `out`; `false` leaves the row's cells empty.
    fn step(&mut self, step: &Step<'_>, out: &mut [Real]) -> bool;
    /// The values at the final row (the last state the plant accepted, under the input
    /// held since the last step); `false` leaves the cells empty.
    fn end(&mut self, end: &End<'_>, out: &mut [Real]) -> bool;
}

/// The cable tensions `T1..Tn`, N, of a multibody plant as CSV columns (see the module
/// documentation). A state where the model is singular leaves the row's cells empty.
#[derive(Debug, Clone)]
pub struct TensionColumns {
    model: Multibody,
    ws: Workspace<Real>,
    wind: Option<WindField>,
    /// `[u, w]`: the held command, then the wind (only with a field).
    input: Vec<Real>,
}

impl TensionColumns {
    /// The tensions of `model`'s cables flying in `wind` (`None`: still air); `model`
    /// carries the plant's drag, if any.
    pub fn new(model: Multibody, wind: Option<WindField>) -> Self {
        let n = model.layout().n_drones;
        let m = n + if wind.is_some() { 2 } else { 0 };
        TensionColumns {
            ws: model.workspace(),
            model,
            wind,
            input: vec![0.0; m],
        }
    }

    /// The tension columns of `sc`'s plant: its multibody model (variant, ball, drag) and
    /// wind; `None` on the linear plants.
    pub fn of(sc: &Scenario) -> Result<Option<Self>, ScenarioError> {
        let variant = match sc.plant {
            PlantKind::Discrete | PlantKind::PaperLinear => return Ok(None),
            PlantKind::PaperNonlinear => Variant::Paper,
            PlantKind::Exact => Variant::Exact,
        };
        let model = sc.with_drag(Multibody::new(&sc.params, variant, sc.ball)?)?;
        let model = sc.with_position_loop(model)?;
        Ok(Some(TensionColumns::new(model, sc.wind_field()?)))
    }

    /// [`TensionColumns::of`] as the further columns of a [`super::CsvWriter`] (none on
    /// the linear plants).
    pub fn columns_of(sc: &Scenario) -> Result<Vec<Box<dyn CsvColumns + Send>>, ScenarioError> {
        let mut columns: Vec<Box<dyn CsvColumns + Send>> = Self::of(sc)?
            .into_iter()
            .map(|c| Box::new(c) as Box<dyn CsvColumns + Send>)
            .collect();
        // The drones' offsets y1..yn on a position loop ([`crate::scenario::OffsetColumns`]).
        columns.extend(
            sc.offset_columns()
                .map(|c| Box::new(c) as Box<dyn CsvColumns + Send>),
        );
        Ok(columns)
    }

    /// The tensions at `t`, state `x`, under the command already in `input[..n]`.
    fn evaluate(&mut self, t: Real, x: &[Real], out: &mut [Real]) -> bool {
        let n = out.len();
        if let Some(field) = &mut self.wind {
            let w = field.at(t);
            self.input[n..n + 2].copy_from_slice(&w);
        }
        self.model
            .cable_tensions_in(x, &self.input, &mut self.ws, out)
            .is_ok()
            && out.iter().all(|v| v.is_finite())
    }
}

impl CsvColumns for TensionColumns {
    fn names(&self) -> Vec<String> {
        (1..=self.model.layout().n_drones)
            .map(|i| format!("T{i}"))
            .collect()
    }

    fn step(&mut self, step: &Step<'_>, out: &mut [Real]) -> bool {
        let n = out.len();
        self.input[..n].copy_from_slice(&step.u[..n]);
        self.evaluate(step.t, step.x, out)
    }

    fn end(&mut self, end: &End<'_>, out: &mut [Real]) -> bool {
        self.evaluate(end.t, end.x, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::CsvWriter;

    /// A short run of two drones on `plant`, with a crosswind on the multibody plants.
    fn scenario(plant: &str, wind: bool) -> Scenario {
        let air = if wind {
            "[air]\nwind_x = 4.0\n[drag]\ndrones = { cd = 1.0, area = 0.15 }\nbeam = { cd = 1.2, area = 0.08 }\n"
        } else {
            ""
        };
        let text = format!(
            "name = \"case\"\ndescription = \"\"\nduration = 2.0\nts = 0.1\nplant = \"{plant}\"\n\
             [initial]\nx = 0.2\nz1 = 2.5\nz2 = 1.8\n[reference]\nz1 = 2.0\nz2 = 2.0\n{air}\
             [[runs]]\nlabel = \"lqr\"\ncontroller = {{ type = \"lqr\", q = 1.0, r = 0.004, saturate = false }}\n"
        );
        crate::scenario::parse("case.toml", &text).unwrap()
    }

    /// The CSV of the scenario's run with the tension columns, and the run.
    fn csv(
        sc: &Scenario,
    ) -> (
        Vec<String>,
        Vec<Vec<String>>,
        crate::sim::Run,
        Vec<crate::sim::Sample>,
    ) {
        let mut controllers = sc.controllers().unwrap();
        let mut w = CsvWriter::with_columns(
            Vec::new(),
            sc.layout(),
            sc.ts,
            TensionColumns::columns_of(sc).unwrap(),
        )
        .unwrap();
        let mut rec = crate::sim::Recorder::default();
        let run = sc
            .run_observed(
                controllers[0].as_mut(),
                &mut [&mut w as &mut dyn crate::sim::Observer, &mut rec],
            )
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        (header, rows, run, rec.samples)
    }

    #[test]
    fn tension_columns_equal_the_models_tensions_at_the_logged_states() {
        for (plant, variant, wind) in [
            ("exact", Variant::Exact, false),
            ("exact", Variant::Exact, true),
            ("paper-nonlinear", Variant::Paper, false),
        ] {
            let sc = scenario(plant, wind);
            let (header, rows, run, samples) = csv(&sc);
            let n = sc.layout().n_drones;
            let first = header.len() - n;
            assert_eq!(header[first - 1], "k");
            assert_eq!(&header[first..], ["T1", "T2"], "{plant}");
            // The model built independently of the column source, with the same drag.
            let model = sc
                .with_drag(Multibody::new(&sc.params, variant, sc.ball).unwrap())
                .unwrap();
            let mut field = sc.wind_field().unwrap();
            let mut ws = model.workspace();
            let mut want = vec![0.0; n];
            assert_eq!(samples.len() + 1, rows.len(), "samples, then the end");
            for (s, row) in samples.iter().zip(&rows) {
                let mut u = s.u.clone();
                if let Some(f) = &mut field {
                    u.extend(f.at(s.t));
                }
                model
                    .cable_tensions_in(&s.x, &u, &mut ws, &mut want)
                    .unwrap();
                let got: Vec<Real> = row[first..].iter().map(|c| c.parse().unwrap()).collect();
                // Printed in the shortest round-trip form: equal to the bit.
                assert_eq!(got, want, "{plant}, wind {wind}, t = {}", s.t);
                // Taut cables carrying about their share of the load's weight and more.
                assert!(got.iter().all(|&v| v > 0.0 && v < 200.0), "{got:?}");
            }
            // The end row: the last state under the held command.
            let last = rows.last().unwrap();
            let s = samples.last().unwrap();
            let mut u = s.u.clone();
            if let Some(f) = &mut field {
                u.extend(f.at(run.final_time));
            }
            model
                .cable_tensions_in(&run.final_state, &u, &mut ws, &mut want)
                .unwrap();
            let got: Vec<Real> = last[first..].iter().map(|c| c.parse().unwrap()).collect();
            assert_eq!(got, want, "{plant}: the end row");
        }
    }

    #[test]
    fn tensions_balance_the_load_at_rest() {
        // Level beam, ball at the centre, vertical cables, the drones at hover: the two
        // tensions carry the beam and the ball, half each (a second method: statics).
        let sc = crate::scenario::parse(
            "rest.toml",
            "name = \"rest\"\ndescription = \"\"\nduration = 0.2\nts = 0.1\nplant = \"exact\"\n\
             [initial]\nz1 = 2.0\nz2 = 2.0\n[reference]\nz1 = 2.0\nz2 = 2.0\n\
             [[runs]]\nlabel = \"lqr\"\ncontroller = { type = \"lqr\", q = 1.0, r = 0.004, saturate = false }\n",
        )
        .unwrap();
        let (_, rows, _, _) = csv(&sc);
        let p = &sc.params;
        let load = (p.m_beam + p.m_ball) * p.gravity;
        let first = rows[0].len() - 2;
        for c in &rows[0][first..] {
            let t: Real = c.parse().unwrap();
            assert!(
                (t - load / 2.0).abs() < 1e-9 * load,
                "{t} vs {}",
                load / 2.0
            );
        }
    }

    #[test]
    fn linear_plants_have_no_tension_columns() {
        for plant in ["discrete", "paper-linear"] {
            let sc = scenario(plant, false);
            assert!(TensionColumns::of(&sc).unwrap().is_none());
            let (header, _, _, _) = csv(&sc);
            assert_eq!(header, crate::report::csv_header(sc.layout()), "{plant}");
        }
    }
}

//! A QP saved as JSON and replayed, so that a bad solve becomes a regression test.
//!
//! The file holds the problem ([`QpProblem`]'s data; an infinite bound is `null`), its
//! settings, optionally a warm start (row multipliers) and a stored solution `z`.
//! [`replay`] solves it and reports the status, the KKT residuals and the distance
//! `||z - z_stored||_inf`.

use super::{QpError, QpKkt, QpProblem, QpSettings, QpStatus, RowSoftness};
use crate::Real;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A QP in its JSON form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QpFile {
    /// What the problem is (free text).
    #[serde(default)]
    pub description: String,
    /// Hessian `H`, by rows.
    pub h: Vec<Vec<Real>>,
    /// Linear term `f`.
    pub f: Vec<Real>,
    /// Constraint rows `G`.
    pub g: Vec<Vec<Real>>,
    /// Lower bounds (`null`: `-inf`).
    pub lower: Vec<Option<Real>>,
    /// Upper bounds (`null`: `+inf`).
    pub upper: Vec<Option<Real>>,
    /// Each row's softness.
    pub softness: Vec<RowSoftness>,
    /// Solver settings.
    #[serde(default)]
    pub settings: QpSettings,
    /// Row multipliers to warm-start from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<Vec<Real>>,
    /// A stored solution `z` to compare with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solution: Option<Vec<Real>>,
}

fn matrix(field: &str, rows: &[Vec<Real>], ncols: Option<usize>) -> Result<DMatrix<Real>, QpError> {
    let nc = ncols.unwrap_or_else(|| rows.first().map_or(0, Vec::len));
    for (i, r) in rows.iter().enumerate() {
        if r.len() != nc {
            return Err(QpError::field(
                format!("{field}[{i}]"),
                format!("{} entries", r.len()),
                &format!("{nc} entries"),
            ));
        }
    }
    Ok(DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j]))
}

impl QpFile {
    /// The file form of `problem`, with an optional warm start and stored solution.
    pub fn from_problem(
        problem: &QpProblem,
        warm_start: Option<&[Real]>,
        solution: Option<&[Real]>,
    ) -> Self {
        let rows = |m: &DMatrix<Real>| -> Vec<Vec<Real>> {
            (0..m.nrows())
                .map(|i| m.row(i).iter().copied().collect())
                .collect()
        };
        let finite = |v: &[Real]| v.iter().map(|x| x.is_finite().then_some(*x)).collect();
        QpFile {
            description: String::new(),
            h: rows(&problem.h()),
            f: problem.f().as_slice().to_vec(),
            g: rows(problem.g()),
            lower: finite(problem.lower()),
            upper: finite(problem.upper()),
            softness: problem.softness().to_vec(),
            settings: *problem.settings(),
            warm_start: warm_start.map(<[Real]>::to_vec),
            solution: solution.map(<[Real]>::to_vec),
        }
    }

    /// The validated problem (warm-started if the file has a warm start).
    pub fn problem(&self) -> Result<QpProblem, QpError> {
        let h = matrix("h", &self.h, None)?;
        let g = matrix("g", &self.g, Some(h.nrows()))?;
        let mut p = QpProblem::new(
            h,
            DVector::from_column_slice(&self.f),
            g,
            self.lower
                .iter()
                .map(|v| v.unwrap_or(Real::NEG_INFINITY))
                .collect(),
            self.upper
                .iter()
                .map(|v| v.unwrap_or(Real::INFINITY))
                .collect(),
            self.softness.clone(),
            self.settings,
        )?;
        if let Some(w) = &self.warm_start {
            p.warm_start(w)?;
        }
        Ok(p)
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        // A struct of numbers, strings and options always serializes.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses JSON (`source` names it in errors).
    pub fn from_json(json: &str, source: &str) -> Result<Self, QpError> {
        serde_json::from_str(json).map_err(|e| QpError::File {
            path: source.to_string(),
            message: e.to_string(),
        })
    }
}

/// The outcome of replaying a QP file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Replay {
    /// Status of the solve.
    pub status: QpStatus,
    /// Active-set changes taken.
    pub iterations: u32,
    /// KKT residuals recomputed from the primal solution.
    pub kkt: QpKkt,
    /// Penalty objective at the solution ([`QpProblem::objective`]).
    pub objective: Real,
    /// `||z - z_stored||_inf` when the file stores a solution.
    pub distance: Option<Real>,
    /// The solution `z`.
    pub z: Vec<Real>,
}

impl std::fmt::Display for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "status: {:?} after {} iterations",
            self.status, self.iterations
        )?;
        writeln!(f, "objective: {:.12e}", self.objective)?;
        writeln!(
            f,
            "KKT: stationarity {:.2e}, primal {:.2e}, dual {:.2e}, complementarity {:.2e}",
            self.kkt.stationarity, self.kkt.primal, self.kkt.dual, self.kkt.complementarity
        )?;
        match self.distance {
            Some(d) => writeln!(f, "distance to the stored solution: {d:.2e}"),
            None => writeln!(f, "no stored solution"),
        }
    }
}

/// Solves the QP in JSON text `json` (`source` names it in errors).
pub fn replay_str(json: &str, source: &str) -> Result<Replay, QpError> {
    let file = QpFile::from_json(json, source)?;
    let mut problem = file.problem()?;
    let sol = problem.solve();
    let z = sol.z().to_vec();
    let distance = match &file.solution {
        Some(stored) if stored.len() == z.len() => Some(
            stored
                .iter()
                .zip(&z)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, Real::max),
        ),
        Some(stored) => {
            return Err(QpError::field(
                "solution",
                format!("{} entries", stored.len()),
                &format!("{} entries (the size of h)", z.len()),
            ))
        }
        None => None,
    };
    Ok(Replay {
        status: sol.status(),
        iterations: sol.iterations(),
        kkt: sol.kkt(),
        objective: problem.objective(&z),
        distance,
        z,
    })
}

/// Reads the QP file at `path` and solves it.
pub fn replay(path: impl AsRef<Path>) -> Result<Replay, QpError> {
    let path = path.as_ref();
    let json = std::fs::read_to_string(path).map_err(|e| QpError::File {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    replay_str(&json, &path.display().to_string())
}

//! Rust errors as Python exceptions: `colift.ColiftValueError` (a `ValueError`) for bad
//! input, with `.key`, `.value` and `.allowed` where the Rust error names them, and
//! `colift.ColiftNumericalError` (an `ArithmeticError`) for numerics that failed on valid
//! input. Both derive from `colift.ColiftError`; the classes live in `colift/_errors.py`.

use colift::control::{LqrError, MpcError};
use colift::lti::LtiError;
use colift::model::{MultibodyError, ParamError};
use colift::scenario::{LoadError, ScenarioError};
use pyo3::prelude::*;
use pyo3::BoundObject;

/// Raises `colift.<class>(message, key, value, allowed)`.
fn raise(
    py: Python<'_>,
    class: &str,
    message: String,
    key: Option<String>,
    value: Option<PyObject>,
    allowed: Option<String>,
) -> PyErr {
    let made = py
        .import("colift._errors")
        .and_then(|m| m.getattr(class))
        .and_then(|cls| cls.call1((message, key, value, allowed)));
    match made {
        Ok(instance) => PyErr::from_value(instance),
        Err(e) => e,
    }
}

/// A `ColiftValueError`.
pub fn value_error(
    py: Python<'_>,
    message: impl Into<String>,
    key: Option<&str>,
    value: Option<PyObject>,
    allowed: Option<&str>,
) -> PyErr {
    raise(
        py,
        "ColiftValueError",
        message.into(),
        key.map(String::from),
        value,
        allowed.map(String::from),
    )
}

/// A `ColiftNumericalError`.
pub fn numerical_error(py: Python<'_>, message: impl Into<String>) -> PyErr {
    raise(py, "ColiftNumericalError", message.into(), None, None, None)
}

/// `v` as a Python object (None if it cannot be converted).
pub fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> Option<PyObject> {
    v.into_pyobject(py)
        .ok()
        .map(|b| b.into_bound().into_any().unbind())
}

/// A parameter out of range.
pub fn param(py: Python<'_>, e: &ParamError) -> PyErr {
    value_error(
        py,
        e.to_string(),
        Some(&e.field),
        obj(py, e.value),
        Some(&e.allowed),
    )
}

/// A linear-system error (`key` names the argument of a size mismatch).
pub fn lti(py: Python<'_>, e: &LtiError) -> PyErr {
    match e {
        LtiError::Dimension(_) => value_error(py, e.to_string(), None, None, None),
        LtiError::NonFinite(m) => value_error(
            py,
            e.to_string(),
            Some(m),
            None,
            Some("finite numbers (no NaN or infinity)"),
        ),
        LtiError::SamplingPeriod(ts) => value_error(
            py,
            e.to_string(),
            Some("ts"),
            obj(py, *ts),
            Some("finite and > 0"),
        ),
    }
}

/// An LQR / DARE error: bad weights and unsolvable problems are `ColiftValueError`, an
/// iteration or decomposition that failed is `ColiftNumericalError`.
pub fn lqr(py: Python<'_>, e: &LqrError) -> PyErr {
    let msg = e.to_string();
    match e {
        LqrError::Dimension(_) => value_error(py, msg, None, None, None),
        LqrError::RNotPositiveDefinite => value_error(
            py,
            msg,
            Some("R"),
            None,
            Some("symmetric positive definite"),
        ),
        LqrError::QNotPositiveSemidefinite => value_error(
            py,
            msg,
            Some("Q"),
            None,
            Some("symmetric positive semidefinite"),
        ),
        LqrError::NonFinite(m) => value_error(py, msg, Some(m), None, Some("finite numbers")),
        LqrError::NotStabilizable(_)
        | LqrError::NoStabilizingSolution { .. }
        | LqrError::SingularGain => value_error(py, msg, None, None, None),
        LqrError::NoConvergence(_) | LqrError::Overflow(_) | LqrError::Linalg(_) => {
            numerical_error(py, msg)
        }
    }
}

/// An MPC settings or step error.
pub fn mpc(py: Python<'_>, e: &MpcError) -> PyErr {
    let msg = e.to_string();
    match e {
        MpcError::Horizon(n) => {
            value_error(py, msg, Some("horizon"), obj(py, *n), Some("1 to 500"))
        }
        MpcError::Weight {
            key,
            value,
            allowed,
        }
        | MpcError::Invalid {
            key,
            value,
            allowed,
        } => value_error(py, msg, Some(key), obj(py, value.as_str()), Some(allowed)),
        MpcError::Bound { key, lower, upper } => value_error(
            py,
            msg,
            Some(key),
            obj(py, (*lower, *upper)),
            Some("lower < upper, at most one side infinite"),
        ),
        MpcError::Index(i, n) => value_error(
            py,
            msg,
            Some("index"),
            obj(py, *i),
            Some(&format!("a state index 0 to {}", n.saturating_sub(1))),
        ),
        MpcError::Terminal(inner) | MpcError::Prestabilization(inner) => {
            let e = lqr(py, inner);
            // Keep the kind of the cause but say where it came from.
            let _ = e.value(py).setattr("context", msg);
            e
        }
        MpcError::Hessian => numerical_error(py, msg),
        MpcError::NoTarget { .. } => value_error(py, msg, Some("reference"), None, None),
    }
}

/// A model (multibody) error.
pub fn multibody(py: Python<'_>, e: &MultibodyError) -> PyErr {
    match e {
        MultibodyError::Param(p) => param(py, p),
        MultibodyError::Inconsistent(_) => value_error(py, e.to_string(), Some("x0"), None, None),
        MultibodyError::Singular(_) => numerical_error(py, e.to_string()),
    }
}

/// A scenario error: the key is the scenario key at fault (`runs[0].controller.horizon`,
/// `params.m_ball`); value and allowed where the error has them.
pub fn scenario(py: Python<'_>, e: &ScenarioError) -> PyErr {
    let key = e.key_path();
    let msg = e.to_string();
    let (value, allowed) = scenario_detail(py, e);
    raise(py, "ColiftValueError", msg, key, value, allowed)
}

fn scenario_detail(py: Python<'_>, e: &ScenarioError) -> (Option<PyObject>, Option<String>) {
    match e {
        ScenarioError::Param(p) => (obj(py, p.value), Some(p.allowed.clone())),
        ScenarioError::Invalid { value, allowed, .. }
        | ScenarioError::Conflict { value, allowed, .. } => {
            (obj(py, value.as_str()), Some(allowed.clone()))
        }
        ScenarioError::Mpc {
            source:
                MpcError::Weight { value, allowed, .. } | MpcError::Invalid { value, allowed, .. },
            ..
        } => (obj(py, value.as_str()), Some(allowed.clone())),
        ScenarioError::Mpc {
            source: MpcError::Horizon(n),
            ..
        } => (obj(py, *n), Some("1 to 500".into())),
        ScenarioError::Unknown(name) => (
            obj(py, name.as_str()),
            Some(format!(
                "a built-in ({}), a scenario file path, TOML text or a dict",
                colift::scenario::BUILTINS.join(", ")
            )),
        ),
        _ => (None, None),
    }
}

/// A scenario file or text that does not load: the message keeps `file:line:column` (for
/// a dict, whose text colift wrote, the location is left out); `detail` is the scenario
/// error behind it, when known, for `.value` and `.allowed`.
pub fn load(
    py: Python<'_>,
    e: &LoadError,
    from_dict: bool,
    detail: Option<&ScenarioError>,
) -> PyErr {
    let (value, allowed) = detail.map_or((None, None), |d| scenario_detail(py, d));
    match e {
        LoadError::Io { .. } => raise(py, "ColiftValueError", e.to_string(), None, None, None),
        LoadError::Invalid {
            key, message, file, ..
        } => {
            let msg = if from_dict {
                match key {
                    Some(k) if !message.contains(&format!("`{k}`")) => {
                        format!("{file}: `{k}`: {message}")
                    }
                    _ => format!("{file}: {message}"),
                }
            } else {
                e.to_string()
            };
            raise(py, "ColiftValueError", msg, key.clone(), value, allowed)
        }
    }
}

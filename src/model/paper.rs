//! The study's linear model (DESIGN.md section 2), in closed form.
//!
//! ```text
//! X' = [[M, A], [I, 0]] X + [[B], [0]] U,   M = diag(0, 0, 0, -mu, -mu)
//! p  = L (4 mB^2 + 2 mB mb + (8 mB + 3 mb)(md1 + md2) + 12 md1 md2)
//! a1 = 3 g mb (2 mB + mb + 2 md2) / p      a2 = 3 g mb (2 mB + mb + 2 md1) / p
//! c1 = g (2 mB + mb) / (4 L mB)            c2 = g (mB + mb) / (4 mB)
//! c3 = g mb / (4 L h mB)                   c4 = g (mB + mb) / (h mB)
//! ```

use super::{ParamError, Params};
use crate::lti::ContinuousSs;
use nalgebra::DMatrix;

/// Builds the study's continuous state space for two drones from any valid parameters.
pub fn paper_linear(p: &Params) -> Result<ContinuousSs, ParamError> {
    p.validate()?;
    if p.n_drones() != 2 {
        return Err(ParamError {
            field: "m_drones".into(),
            value: p.n_drones() as f64,
            allowed: "exactly two drones for the study's closed-form model".into(),
        });
    }
    let (mb, m_beam, l, h, g, mu) = (
        p.m_ball,
        p.m_beam,
        p.half_length,
        p.cable,
        p.gravity,
        p.damping,
    );
    let (md1, md2) = (p.m_drones[0], p.m_drones[1]);
    let den = l
        * (4.0 * m_beam * m_beam
            + 2.0 * m_beam * mb
            + (8.0 * m_beam + 3.0 * mb) * (md1 + md2)
            + 12.0 * md1 * md2);
    let a1 = 3.0 * g * mb * (2.0 * m_beam + mb + 2.0 * md2) / den;
    let a2 = 3.0 * g * mb * (2.0 * m_beam + mb + 2.0 * md1) / den;
    let c1 = g * (2.0 * m_beam + mb) / (4.0 * l * m_beam);
    let c2 = g * (m_beam + mb) / (4.0 * m_beam);
    let c3 = g * mb / (4.0 * l * h * m_beam);
    let c4 = g * (m_beam + mb) / (h * m_beam);
    #[rustfmt::skip]
    let a_pos = DMatrix::from_row_slice(5, 5, &[
        0.0, c1,  -c1,  c2,        -c2,
        a1,  0.0, 0.0,  0.0,       0.0,
        -a2, 0.0, 0.0,  0.0,       0.0,
        0.0, -c3, c3,   -c4,       -c4 / 2.0,
        0.0, c3,  -c3,  -c4 / 2.0, -c4,
    ]);
    let b11 = (8.0 * m_beam + 3.0 * mb + 12.0 * md2) * l / den;
    let b22 = (8.0 * m_beam + 3.0 * mb + 12.0 * md1) * l / den;
    let b12 = -(4.0 * m_beam + 3.0 * mb) * l / den;
    let mut a = DMatrix::zeros(10, 10);
    a.view_mut((0, 5), (5, 5)).copy_from(&a_pos);
    a[(3, 3)] = -mu;
    a[(4, 4)] = -mu;
    for i in 0..5 {
        a[(5 + i, i)] = 1.0;
    }
    let mut b = DMatrix::zeros(10, 2);
    b[(1, 0)] = b11;
    b[(1, 1)] = b12;
    b[(2, 0)] = b12;
    b[(2, 1)] = b22;
    // Within the validated ranges every entry is finite; this keeps that true by check, and
    // names the parameter whose size made a derived entry overflow.
    if let Some(v) = a.iter().chain(b.iter()).find(|v| !v.is_finite()) {
        let (field, value) = blame(p);
        return Err(ParamError {
            field: field.into(),
            value,
            allowed: format!("a value that keeps the linear model finite (an entry became {v})"),
        });
    }
    ContinuousSs::new(a, b).map_err(|e| ParamError {
        field: "m_drones".into(),
        value: p.n_drones() as f64,
        allowed: format!("parameters that give a valid state space ({e})"),
    })
}

/// The parameter farthest from 1 in magnitude (the likeliest cause of an overflow).
fn blame(p: &Params) -> (&'static str, f64) {
    [
        ("m_ball", p.m_ball),
        ("m_beam", p.m_beam),
        ("half_length", p.half_length),
        ("cable", p.cable),
        ("gravity", p.gravity),
        ("damping", p.damping),
        ("m_drones[0]", p.m_drones[0]),
        ("m_drones[1]", p.m_drones[1]),
    ]
    .into_iter()
    .max_by_key(|&(_, v)| {
        if v == 0.0 {
            0
        } else {
            v.abs().ln().abs() as i64
        }
    })
    .unwrap_or(("m_ball", p.m_ball))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_ball_mass_is_a_typed_error_naming_it() {
        for m in [1e160, 1e200, 1e300] {
            let p = Params {
                m_ball: m,
                ..Params::study()
            };
            let e = paper_linear(&p).unwrap_err();
            assert_eq!(e.field, "m_ball", "{e}");
        }
    }
}

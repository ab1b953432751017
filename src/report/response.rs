//! Step-response measures of a run: the 90 % rise time of an altitude and the settling
//! time of the ball and the altitudes.
//!
//! Rise: the first `t >= t0` with `|z(t) - z_ref| <= 0.1 |z(t0) - z_ref|`. Settling: the
//! time after which, until the window ends, `|x| < 0.1 m` and `|z_i - z_i,ref| < 0.1 m`.

use crate::model::{StateLayout, Quantity};
use crate::sim::Run;
use crate::Real;

/// Time from `from` until drone `drone`'s altitude first comes within 10 % of its step to
/// the reference in force at `from` (from the altitude at `from`).
pub fn rise_time(run: &Run, layout: StateLayout, drone: usize, from: Real) -> Option<Real> {
    let k = layout.position(Quantity::Altitude(drone));
    let start = run.samples.iter().find(|s| s.t >= from - 1e-9)?;
    let target = start.x_ref[k];
    let step = (start.x[k] - target).abs();
    if step == 0.0 {
        return Some(0.0);
    }
    run.samples
        .iter()
        .filter(|s| s.t >= from - 1e-9)
        .find(|s| (s.x[k] - target).abs() <= 0.1 * step)
        .map(|s| s.t - from)
}

/// Time from `from` after which, until `until`, the ball stays within 0.1 m of the centre
/// and every altitude within 0.1 m of its reference; `None` if it does not settle.
pub fn settling_time(run: &Run, layout: StateLayout, from: Real, until: Real) -> Option<Real> {
    let ball = layout.position(Quantity::BallPosition);
    let unsettled = |s: &crate::sim::Sample| {
        s.x[ball].abs() >= 0.1
            || (0..layout.n_drones).any(|i| {
                let k = layout.position(Quantity::Altitude(i));
                (s.x[k] - s.x_ref[k]).abs() >= 0.1
            })
    };
    let window: Vec<_> = run
        .samples
        .iter()
        .filter(|s| s.t >= from - 1e-9 && s.t < until - 1e-9)
        .collect();
    if window.last().is_none_or(|s| unsettled(s)) {
        return None;
    }
    let last_bad = window.iter().rposition(|s| unsettled(s));
    Some(last_bad.map_or(0.0, |i| window[i + 1].t - from))
}

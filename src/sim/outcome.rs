//! How a run ends and what it changed, as data: the stop reason, the consistency notes, and
//! the sample clock that names sample times as people write them.
//!
//! Sample `k` is at `t_k = k Ts`. In binary floating point `k * Ts` carries round-off
//! (`3 * 0.2 = 0.6000000000000001`); the clock instead computes the decimal product of `k`
//! and the shortest decimal form of `Ts` (`77 * 0.2 = 15.4`) and rounds that once to the
//! nearest `f64`, so the printed time is the grid value and `t == 15.4` selects it.

use super::PlantError;
use crate::Real;
use std::fmt;

/// Why a run ended before its duration. [`fmt::Display`] gives the text of tables and
/// reports (`t = 20 s: diverged: x = 1.2e6 (beyond 1e6)`); serialized, it is that text.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// A state component left `|x_i| <= bound` (or is not finite) at the end of a hold.
    Diverged {
        /// State index (state order).
        state: usize,
        /// Its name (`x`, `z1`, `phi2_dot`, or `state i` beyond the layout).
        name: String,
        /// Its value.
        value: Real,
        /// The divergence bound it passed.
        bound: Real,
        /// Sample time at the end of that hold, s.
        t: Real,
    },
    /// The plant could not advance over the hold that starts at `t`.
    PlantFailed {
        /// Sample time at the start of the hold, s.
        t: Real,
        /// The plant's error.
        error: PlantError,
    },
    /// A state given from outside (the start at `t = 0`, or an event's overwrite at `t`)
    /// could not be made consistent with the plant's mechanism.
    Inconsistent {
        /// Sample time of the start or of the event, s.
        t: Real,
        /// The plant's error.
        error: PlantError,
    },
}

impl StopReason {
    /// Sample time the reason refers to, s.
    pub fn t(&self) -> Real {
        match self {
            StopReason::Diverged { t, .. }
            | StopReason::PlantFailed { t, .. }
            | StopReason::Inconsistent { t, .. } => *t,
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::Diverged {
                name,
                value,
                bound,
                t,
                ..
            } => write!(
                f,
                "t = {t} s: diverged: {name} = {value:e} (beyond {bound:e})"
            ),
            StopReason::PlantFailed { t, error } => {
                write!(f, "t = {t} s: the plant failed: {error}")
            }
            StopReason::Inconsistent { t, error } => write!(f, "t = {t} s: {error}"),
        }
    }
}

impl serde::Serialize for StopReason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// What the plant changed to make a state given from outside consistent (the start, or an
/// event's overwrite), and when. Displayed `t = 20 s: <change>`; serialized, that text.
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    /// Sample time of the start (0) or of the event, s.
    pub t: Real,
    /// Whether it is the start (`false`: an event's overwrite).
    pub at_start: bool,
    /// What changed, in the plant's words.
    pub change: String,
}

impl fmt::Display for Note {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "t = {} s: {}", self.t, self.change)
    }
}

impl serde::Serialize for Note {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Sample times on the grid: `time(k)` is the `f64` nearest to the exact decimal product
/// `k * Ts_dec`, where `Ts_dec` is the shortest decimal that reads back as `Ts`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleClock {
    ts: Real,
    /// `Ts_dec = digits * 10^exponent`.
    digits: u64,
    exponent: i32,
}

impl SampleClock {
    /// The clock of period `ts` (finite and positive; otherwise `time(k)` is `k * ts`).
    pub fn new(ts: Real) -> Self {
        let fallback = SampleClock {
            ts,
            digits: 0,
            exponent: 0,
        };
        if !(ts.is_finite() && ts > 0.0) {
            return fallback;
        }
        // Shortest round-trip form, e.g. "1.5e-2": mantissa digits and a power of ten.
        let text = format!("{ts:e}");
        let Some((mantissa, exp)) = text.split_once('e') else {
            return fallback;
        };
        let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
        let (Ok(digits), Ok(exp)) = (format!("{int}{frac}").parse::<u64>(), exp.parse::<i32>())
        else {
            return fallback;
        };
        SampleClock {
            ts,
            digits,
            exponent: exp - frac.len() as i32,
        }
    }

    /// The sampling period, s.
    pub fn ts(&self) -> Real {
        self.ts
    }

    /// Time of sample `k`, s, on the grid (no heap allocation).
    pub fn time(&self, k: usize) -> Real {
        if self.digits == 0 {
            return k as Real * self.ts;
        }
        let product = k as u128 * self.digits as u128;
        let mut buf = StackText::default();
        if fmt::write(&mut buf, format_args!("{product}e{}", self.exponent)).is_err() {
            return k as Real * self.ts;
        }
        buf.as_str().parse::<Real>().unwrap_or(k as Real * self.ts)
    }
}

/// A short text on the stack (for parsing a decimal without allocating).
struct StackText {
    bytes: [u8; 64],
    len: usize,
}

impl Default for StackText {
    fn default() -> Self {
        StackText {
            bytes: [0; 64],
            len: 0,
        }
    }
}

impl StackText {
    fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or("")
    }
}

impl fmt::Write for StackText {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        if end > self.bytes.len() {
            return Err(fmt::Error);
        }
        self.bytes[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_times_are_the_decimal_products() {
        let c = SampleClock::new(0.2);
        let k = std::hint::black_box(3usize);
        assert_eq!(
            k as Real * 0.2,
            0.6000000000000001,
            "the round-off the clock removes"
        );
        assert_eq!(c.time(3), 0.6);
        assert_eq!(c.time(77), 15.4);
        assert_eq!(c.time(0), 0.0);
        assert_eq!(format!("{}", c.time(151)), "30.2");
        let fine = SampleClock::new(1e-5);
        assert_eq!(fine.time(123_456), 1.23456);
        let odd = SampleClock::new(0.015);
        assert_eq!(odd.time(3), 0.045);
        // Every grid time reads back as the decimal it names, and sits within an ulp or
        // two of k * Ts.
        for k in 0..100_000usize {
            let t = c.time(k);
            let want: Real = format!("{}.{}", k / 5, (k % 5) * 2).parse().unwrap();
            assert_eq!(t, want, "k = {k}");
            assert!((t - k as Real * 0.2).abs() <= 4.0 * Real::EPSILON * t.max(1.0));
        }
    }

    #[test]
    fn texts_are_the_report_texts() {
        let d = StopReason::Diverged {
            state: 5,
            name: "x".into(),
            value: 1.25e6,
            bound: 1e6,
            t: SampleClock::new(0.2).time(103),
        };
        assert_eq!(
            d.to_string(),
            "t = 20.6 s: diverged: x = 1.25e6 (beyond 1e6)"
        );
        let e = StopReason::PlantFailed {
            t: 0.0,
            error: PlantError::Integration("step size underflow".into()),
        };
        assert_eq!(
            e.to_string(),
            "t = 0 s: the plant failed: integration failed: step size underflow"
        );
        let n = Note {
            t: 20.0,
            at_start: false,
            change: "moved".into(),
        };
        assert_eq!(n.to_string(), "t = 20 s: moved");
        assert_eq!(serde_json::to_string(&n).unwrap(), "\"t = 20 s: moved\"");
    }
}

//! What every controller binding's step shares: the input buffers the object owns (the
//! float64 C-contiguous arguments are copied into them without allocation, anything else is
//! converted and checked by `arrays`), the output (`out=` written in place, else a new
//! array), and the benchmark loop `time_steps` (the Rust step over the rows of two tables
//! in one Rust loop, no binding in between: its difference to the Python loop is the
//! binding's cost).

use crate::arrays::{matrix, read_into, write_out};
use numpy::PyArray1;
use pyo3::prelude::*;

/// A step's buffers: the first argument (`x`, or `y` for a controller fed measurements),
/// the reference and the input.
pub struct Buffers {
    pub a: Vec<f64>,
    pub r: Vec<f64>,
    pub u: Vec<f64>,
}

impl Buffers {
    /// Buffers of `na` first-argument entries, `nr` reference entries, `nu` inputs.
    pub fn new(na: usize, nr: usize, nu: usize) -> Self {
        Buffers {
            a: vec![0.0; na],
            r: vec![0.0; nr],
            u: vec![0.0; nu],
        }
    }

    /// Reads the two arguments `(key_a, a)` and `(key_r, r)` (finite, of their lengths).
    pub fn read(
        &mut self,
        py: Python<'_>,
        (key_a, a, what_a): (&str, &Bound<'_, PyAny>, &str),
        (key_r, r, what_r): (&str, &Bound<'_, PyAny>, &str),
    ) -> PyResult<()> {
        read_into(py, a, key_a, &mut self.a, what_a)?;
        read_into(py, r, key_r, &mut self.r, what_r)
    }

    /// `u` written into `out` (returned) when given, else as a new array.
    pub fn output<'py>(
        &self,
        py: Python<'py>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        Ok(match out {
            Some(o) => {
                write_out(py, o, &self.u)?;
                o.clone()
            }
            None => PyArray1::from_slice(py, &self.u).into_any(),
        })
    }
}

/// The benchmark reference of every controller binding: the rows of `a` (K x `na`) and
/// `refs` (K x `nr`) through `step` in one Rust loop; the elapsed nanoseconds.
pub fn time_steps(
    py: Python<'_>,
    (a, na): (&Bound<'_, PyAny>, usize),
    (refs, nr): (&Bound<'_, PyAny>, usize),
    step: &mut dyn FnMut(&[f64], &[f64]),
) -> PyResult<u64> {
    let x = matrix(py, a, "xs", None, Some(na), &format!("K x {na}"))?;
    let r = matrix(
        py,
        refs,
        "refs",
        Some(x.nrows()),
        Some(nr),
        &format!("K x {nr} with K = {} (the rows of xs)", x.nrows()),
    )?;
    // Row-major copies, so each step reads a contiguous row as from Python.
    let xt: Vec<f64> = x.transpose().iter().copied().collect();
    let rt: Vec<f64> = r.transpose().iter().copied().collect();
    let start = std::time::Instant::now();
    rust_steps(step, na, nr, &xt, &rt);
    Ok(start.elapsed().as_nanos() as u64)
}

/// The Rust loop of `time_steps`, apart so an instruction counter can select it
/// (`valgrind --tool=callgrind --toggle-collect='*rust_steps*'`).
#[inline(never)]
fn rust_steps(step: &mut dyn FnMut(&[f64], &[f64]), na: usize, nr: usize, a: &[f64], r: &[f64]) {
    for (ak, rk) in a.chunks_exact(na.max(1)).zip(r.chunks_exact(nr.max(1))) {
        step(std::hint::black_box(ak), rk);
    }
}

//! numpy arrays at the boundary. Inputs: anything numpy turns into an array of real numbers
//! (float64 C-contiguous arrays are read in place; integer, float32 or strided ones are
//! converted, a copy); complex, object, string or boolean data, a wrong number of
//! dimensions, a wrong shape, NaN and infinity are a `ColiftValueError` naming the
//! argument. Outputs: new float64 arrays.

use crate::errors::value_error;
use nalgebra::{Complex, DMatrix};
use numpy::ndarray::{Array1, Array2};
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods, ToPyArray};
use pyo3::prelude::*;

/// `obj` as a float64 numpy array (no copy when it already is one).
pub fn as_f64<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    key: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.downcast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
        value_error(
            py,
            format!("`{key}`: not convertible to an array ({e})"),
            Some(key),
            Some(obj.clone().unbind()),
            Some("an array of real numbers"),
        )
    })?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f") {
        let name: String = dtype.str()?.extract()?;
        return Err(value_error(
            py,
            format!("`{key}`: dtype {name}: must be real numbers (float64; integers and float32 are converted)"),
            Some(key),
            Some(dtype.unbind()),
            Some("float64 (integers and float32 are converted)"),
        ));
    }
    let converted = np.call_method1("ascontiguousarray", (arr, "float64"))?;
    Ok(converted.downcast_into::<PyArrayDyn<f64>>()?)
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn check_finite(py: Python<'_>, key: &str, values: impl Iterator<Item = f64>) -> PyResult<()> {
    for (i, v) in values.enumerate() {
        if !v.is_finite() {
            return Err(value_error(
                py,
                format!("`{key}`: entry {i} (row-major) is {v}: must be finite (NaN and infinity are refused)"),
                Some(key),
                Some(v.into_pyobject(py)?.into_any().unbind()),
                Some("finite numbers"),
            ));
        }
    }
    Ok(())
}

/// A matrix argument: 2-D (a scalar is 1 x 1), of `rows` x `cols` where given, finite.
pub fn matrix(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    key: &str,
    rows: Option<usize>,
    cols: Option<usize>,
    what: &str,
) -> PyResult<DMatrix<f64>> {
    let arr = as_f64(py, obj, key)?;
    let ro = arr.readonly();
    let view = ro.as_array();
    let shape: Vec<usize> = match view.ndim() {
        0 => vec![1, 1],
        2 => view.shape().to_vec(),
        _ => {
            return Err(value_error(
                py,
                format!(
                    "`{key}`: {} dimensions (shape {}): must be a 2-D matrix, {what}",
                    view.ndim(),
                    shape_text(view.shape())
                ),
                Some(key),
                Some(view.shape().to_vec().into_pyobject(py)?.into_any().unbind()),
                Some(&format!("a 2-D matrix, {what}")),
            ))
        }
    };
    let (r, c) = (shape[0], shape[1]);
    if rows.is_some_and(|n| n != r) || cols.is_some_and(|n| n != c) {
        let want = format!(
            "({}, {})",
            rows.map_or("any".into(), |n| n.to_string()),
            cols.map_or("any".into(), |n| n.to_string())
        );
        return Err(value_error(
            py,
            format!("`{key}`: shape ({r}, {c}): must be {want}, {what}"),
            Some(key),
            Some((r, c).into_pyobject(py)?.into_any().unbind()),
            Some(&format!("shape {want}")),
        ));
    }
    // Row-major (logical order): the slice itself when C-contiguous (as converted inputs are).
    // (`as_slice` also accepts Fortran order, whose slice is column-major: check C order.)
    let flat: Vec<f64> = match ro.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => view.iter().copied().collect(),
    };
    check_finite(py, key, flat.iter().copied())?;
    Ok(DMatrix::from_row_slice(r, c, &flat))
}

/// A vector argument: 1-D of length `len` where given (a scalar is length 1), finite.
pub fn vector(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    key: &str,
    len: Option<usize>,
    what: &str,
) -> PyResult<Vec<f64>> {
    let v = vector_any(py, obj, key, len, what)?;
    check_finite(py, key, v.iter().copied())?;
    Ok(v)
}

/// [`vector`] that lets NaN and infinity through (a measurement that is missing).
pub fn vector_any(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    key: &str,
    len: Option<usize>,
    what: &str,
) -> PyResult<Vec<f64>> {
    let arr = as_f64(py, obj, key)?;
    let ro = arr.readonly();
    let view = ro.as_array();
    let n = match view.ndim() {
        0 => 1,
        1 => view.len(),
        _ => {
            return Err(value_error(
                py,
                format!(
                    "`{key}`: shape {}: must be a 1-D vector, {what}",
                    shape_text(view.shape())
                ),
                Some(key),
                Some(view.shape().to_vec().into_pyobject(py)?.into_any().unbind()),
                Some(&format!("a 1-D vector, {what}")),
            ))
        }
    };
    if let Some(want) = len.filter(|&w| w != n) {
        return Err(value_error(
            py,
            format!(
                "`{key}`: shape {}: must be ({want},), {what}",
                shape_text(view.shape())
            ),
            Some(key),
            Some(view.shape().to_vec().into_pyobject(py)?.into_any().unbind()),
            Some(&format!("shape ({want},)")),
        ));
    }
    Ok(view.iter().copied().collect())
}

/// A matrix as a new float64 array.
pub fn to_py2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).to_pyarray(py)
}

/// A row-major table of `rows` x `cols` as a new float64 array.
pub fn table<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    rows: usize,
    cols: usize,
) -> Bound<'py, PyArray2<f64>> {
    PyArray2::from_owned_array(
        py,
        Array2::from_shape_vec((rows, cols), data).expect("table shape"),
    )
}

/// A vector as a new float64 array.
pub fn to_py1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// Complex values (poles) as a new complex128 array.
pub fn complex<'py>(py: Python<'py>, v: &[Complex<f64>]) -> Bound<'py, PyArray1<Complex<f64>>> {
    PyArray1::from_owned_array(py, Array1::from_vec(v.to_vec()))
}

/// The fast path of the MPC step: a 1-D float64 array of length `len`, C-contiguous,
/// copied into `dst` (no allocation); anything else goes through [`vector`].
pub fn read_into(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    key: &str,
    dst: &mut [f64],
    what: &str,
) -> PyResult<()> {
    if let Ok(a) = obj.downcast::<PyArray1<f64>>() {
        if a.is_c_contiguous() && a.len() == dst.len() {
            // SAFETY: the GIL is held and no Rust reference into this array exists; the data
            // is copied out at once (so an alias of the output array cannot overlap a borrow).
            let src = unsafe { a.as_slice() }.expect("contiguous");
            dst.copy_from_slice(src);
            for (i, v) in dst.iter().enumerate() {
                if !v.is_finite() {
                    return Err(value_error(
                        py,
                        format!("`{key}`: entry {i} is {v}: must be finite (NaN and infinity are refused)"),
                        Some(key),
                        Some(v.into_pyobject(py)?.into_any().unbind()),
                        Some("finite numbers"),
                    ));
                }
            }
            return Ok(());
        }
    }
    let v = vector(py, obj, key, Some(dst.len()), what)?;
    dst.copy_from_slice(&v);
    Ok(())
}

/// Writes `src` into a preallocated output array: 1-D float64, C-contiguous, writeable, of
/// `src.len()`.
pub fn write_out(py: Python<'_>, out: &Bound<'_, PyAny>, src: &[f64]) -> PyResult<()> {
    let bad = |why: &str| {
        value_error(
            py,
            format!(
                "`out`: {why}: must be a writeable C-contiguous float64 array of shape ({},)",
                src.len()
            ),
            Some("out"),
            None,
            Some(&format!(
                "a writeable C-contiguous float64 array of shape ({},)",
                src.len()
            )),
        )
    };
    let a = out
        .downcast::<PyArray1<f64>>()
        .map_err(|_| bad("not a 1-D float64 numpy array"))?;
    if !a.is_c_contiguous() {
        return Err(bad("not C-contiguous"));
    }
    if a.len() != src.len() {
        return Err(bad(&format!("length {}", a.len())));
    }
    // SAFETY: the flags are read from the array object the GIL protects.
    let writeable = unsafe { (*a.as_array_ptr()).flags & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0 };
    if !writeable {
        return Err(bad("read-only"));
    }
    // SAFETY: as in `read_into`: GIL held, no other Rust reference, the inputs already copied.
    let dst = unsafe { a.as_slice_mut() }.expect("contiguous");
    dst.copy_from_slice(src);
    Ok(())
}

/// The rows a measurement update uses: `valid` (p booleans), every row when None.
pub fn mask(py: Python<'_>, valid: Option<&Bound<'_, PyAny>>, p: usize) -> PyResult<Vec<bool>> {
    let Some(v) = valid else {
        return Ok(vec![true; p]);
    };
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (v,))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    if kind != "b" || shape != [p] {
        return Err(value_error(
            py,
            format!("`valid`: dtype kind {kind:?}, shape {shape:?}: must be {p} booleans"),
            Some("valid"),
            None,
            Some(&format!(
                "a sequence of {p} booleans (one per measurement row)"
            )),
        ));
    }
    arr.call_method0("tolist")?.extract()
}

/// A measurement update's arguments: `y` (p entries; NaN allowed: a missing value) and the
/// rows it uses, `valid` (every row when None).
pub fn measurement(
    py: Python<'_>,
    y: &Bound<'_, PyAny>,
    valid: Option<&Bound<'_, PyAny>>,
    p: usize,
) -> PyResult<(Vec<f64>, Vec<bool>)> {
    let y = vector_any(py, y, "y", Some(p), "one entry per measurement row")?;
    Ok((y, mask(py, valid, p)?))
}

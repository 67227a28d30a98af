//! Conversions between numpy arrays and the library's slices, the package's exceptions, and
//! calls that release the GIL and stop on Ctrl-C.

use faer::Mat;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slung::Team;
use slung::control::LqrWeights;
use std::sync::Mutex;

create_exception!(
    _slung,
    SolverError,
    PyRuntimeError,
    "A solver stopped without an answer: `.status` names how, `.diagnostics` (a dict) says how far it got."
);

/// A `ValueError` carrying the library's message (which names the field and the fix).
pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A [`SolverError`] with `status` and `diagnostics` set.
pub(crate) fn solver_error(
    py: Python<'_>,
    message: String,
    status: String,
    diagnostics: Bound<'_, PyDict>,
) -> PyErr {
    let err = SolverError::new_err(message);
    let value = err.value(py);
    // Setting attributes on a fresh exception instance cannot fail.
    let _ = value.setattr("status", status);
    let _ = value.setattr("diagnostics", diagnostics);
    err
}

/// Runs `work` on a helper thread with the GIL released, looking for Ctrl-C every 10 ms
/// on this one. On a signal it asks the library to stop ([`slung::limits::interrupt`]:
/// solvers, sweeps and simulations return at their next check), waits for the helper
/// and raises the signal's exception (`KeyboardInterrupt`), whatever the helper returned.
pub(crate) fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    use std::sync::Condvar;
    use std::time::Duration;
    slung::limits::clear_interrupt();
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|scope| {
        let handle = scope.spawn(|| {
            let result = work();
            *done.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            done.1.notify_all();
            result
        });
        loop {
            let finished = py.allow_threads(|| {
                let guard = done.0.lock().unwrap_or_else(|p| p.into_inner());
                let (guard, _) = done
                    .1
                    .wait_timeout_while(guard, Duration::from_millis(10), |d| !*d)
                    .unwrap_or_else(|p| p.into_inner());
                *guard
            });
            if finished || handle.is_finished() {
                break;
            }
            if let Err(e) = py.check_signals() {
                slung::limits::interrupt();
                let _ = handle.join();
                slung::limits::clear_interrupt();
                return Err(e);
            }
        }
        handle
            .join()
            .map_err(|_| PyRuntimeError::new_err("slung panicked (a bug: please report it)"))
    })
}

/// A float vector from a numpy array (fast path) or any sequence, of length `len`.
pub(crate) fn vector(obj: &Bound<'_, PyAny>, name: &str, len: Option<usize>) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = if let Ok(a) = obj.downcast::<PyArray1<f64>>() {
        let r = a.readonly();
        match r.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => r.as_array().iter().copied().collect(),
        }
    } else {
        obj.extract::<Vec<f64>>().map_err(|_| {
            PyValueError::new_err(format!(
                "{name} must be a 1-D sequence of floats (a float64 numpy array is fastest)"
            ))
        })?
    };
    if let Some(n) = len
        && v.len() != n
    {
        return Err(PyValueError::new_err(format!(
            "{name} has {} entries; this team needs {n}",
            v.len()
        )));
    }
    Ok(v)
}

/// A matrix as a 2-D numpy array.
pub(crate) fn matrix<'py>(py: Python<'py>, m: &Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// Row-major samples as a 2-D numpy array of `width` columns.
pub(crate) fn rows<'py>(py: Python<'py>, data: &[f64], width: usize) -> Bound<'py, PyArray2<f64>> {
    let count = data.len().checked_div(width).unwrap_or(0);
    Array2::from_shape_vec((count, width), data.to_vec())
        .expect("whole rows")
        .into_pyarray(py)
}

/// A square matrix from a 2-D array-like of `size x size`.
pub(crate) fn square(obj: &Bound<'_, PyAny>, name: &str, size: usize) -> PyResult<Mat<f64>> {
    let rows: Vec<Vec<f64>> = obj
        .extract()
        .map_err(|_| PyValueError::new_err(format!("{name} must be a 2-D array of floats")))?;
    if rows.len() != size || rows.iter().any(|r| r.len() != size) {
        return Err(PyValueError::new_err(format!(
            "{name} must be {size} x {size} (the error state or input layout)"
        )));
    }
    Ok(Mat::from_fn(size, size, |i, j| rows[i][j]))
}

/// LQR weights: the paper's, or `Q`, `R` given.
pub(crate) fn weights(
    team: &Team,
    q: Option<&Bound<'_, PyAny>>,
    r: Option<&Bound<'_, PyAny>>,
) -> PyResult<LqrWeights> {
    let lay = team.layout();
    let mut w = LqrWeights::paper(lay);
    if let Some(q) = q {
        w.q = square(q, "Q", lay.error_len())?;
    }
    if let Some(r) = r {
        w.r = square(r, "R", lay.input_len())?;
    }
    Ok(w)
}

/// Two matrices.
pub(crate) type Pair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

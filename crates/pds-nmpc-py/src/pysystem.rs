//! A system written in Python: the model, sensor and value function of the workspace's traits,
//! each a Python callable over whole numpy arrays (one call per belief, not per state).
//!
//! The trait methods cannot fail, so a callback that raises, or returns the wrong shape, dtype
//! or a non-finite value, records its error in [`Callbacks`] (the first one wins) and returns
//! NaN; every later callback returns NaN without calling Python. The binding takes the recorded
//! error after each library call and raises it, so the user sees their own exception with its
//! traceback, or a `ValueError` naming the callback.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use estimators::nalgebra::{DMatrix, DVector, SMatrix};
use estimators::{
    LikelihoodWorkspace, Matrix, MeasurementModel, MeasurementNoise, TransitionModel, Vector,
    central_difference_batch, central_difference_points,
};
use nmpc_tree::ValueFunction;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// The callbacks of a system, by name (the order of [`Callbacks::stats`]).
pub const CALLBACKS: [&str; 11] = [
    "transition",
    "transition_jacobian",
    "measurement",
    "measurement_jacobian",
    "residual",
    "value",
    "terminal_value",
    "measurement_std",
    "is_terminal",
    "value_to_go_estimate",
    "belief_value_to_go_estimate",
];

/// How many callbacks a system has ([`CALLBACKS`]).
pub const CALLBACK_COUNT: usize = CALLBACKS.len();

const TRANSITION: usize = 0;
const TRANSITION_JACOBIAN: usize = 1;
const MEASUREMENT: usize = 2;
const MEASUREMENT_JACOBIAN: usize = 3;
const RESIDUAL: usize = 4;
const VALUE: usize = 5;
const TERMINAL: usize = 6;
const MEASUREMENT_STD: usize = 7;
const IS_TERMINAL: usize = 8;
const VALUE_TO_GO: usize = 9;
const BELIEF_VALUE_TO_GO: usize = 10;

/// The Python side of a system: its callables, its inputs, the first error of a callback, and
/// call counts.
pub struct Callbacks {
    /// State dimension.
    pub dim: usize,
    /// Measurement dimension.
    pub measurement_dim: usize,
    functions: [Option<Py<PyAny>>; CALLBACK_COUNT],
    /// The inputs as the read-only 1-D arrays passed to the callbacks.
    inputs: Vec<Py<PyAny>>,
    /// The inputs' coordinates.
    pub input_values: Vec<Vec<f64>>,
    failure: Mutex<Option<PyErr>>,
    failed: AtomicBool,
    calls: [AtomicU64; CALLBACK_COUNT],
    nanos: [AtomicU64; CALLBACK_COUNT],
}

/// What building [`Callbacks`] takes.
pub struct CallbackSpec {
    /// State dimension.
    pub dim: usize,
    /// Measurement dimension.
    pub measurement_dim: usize,
    /// In [`CALLBACKS`] order; the required ones are checked by the caller.
    pub functions: [Option<Py<PyAny>>; CALLBACK_COUNT],
    /// The inputs (read-only arrays) and their coordinates.
    pub inputs: Vec<(Py<PyAny>, Vec<f64>)>,
}

impl Callbacks {
    /// From its parts.
    pub fn new(spec: CallbackSpec) -> Callbacks {
        let (inputs, input_values) = spec.inputs.into_iter().unzip();
        Callbacks {
            dim: spec.dim,
            measurement_dim: spec.measurement_dim,
            functions: spec.functions,
            inputs,
            input_values,
            failure: Mutex::new(None),
            failed: AtomicBool::new(false),
            calls: Default::default(),
            nanos: Default::default(),
        }
    }

    fn has(&self, which: usize) -> bool {
        self.functions[which].is_some()
    }

    /// Whether a callback failed (or the computation was interrupted) since the last
    /// [`take_failure`](Self::take_failure).
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    /// Records `error` unless an error is recorded already.
    pub fn fail(&self, error: PyErr) {
        let mut slot = self.failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if slot.is_none() {
            *slot = Some(error);
        }
        self.failed.store(true, Ordering::Relaxed);
    }

    /// The recorded error, if any, clearing it.
    pub fn take_failure(&self) -> Option<PyErr> {
        let mut slot = self.failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        self.failed.store(false, Ordering::Relaxed);
        slot.take()
    }

    /// Calls and seconds spent in each callback so far, in [`CALLBACKS`] order.
    pub fn stats(&self) -> Vec<(&'static str, u64, f64)> {
        CALLBACKS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                (
                    *name,
                    self.calls[i].load(Ordering::Relaxed),
                    self.nanos[i].load(Ordering::Relaxed) as f64 * 1e-9,
                )
            })
            .collect()
    }

    /// Runs callback `which` with the arguments `args` makes and reads its result with `read`;
    /// `None` (with the error recorded) if it or an earlier callback failed.
    fn call<T>(
        &self,
        which: usize,
        args: impl for<'py> FnOnce(Python<'py>) -> PyResult<Bound<'py, PyTuple>>,
        read: impl for<'py> FnOnce(&Bound<'py, PyAny>) -> PyResult<T>,
    ) -> Option<T> {
        if self.failed() {
            return None;
        }
        let f = self.functions[which].as_ref()?;
        let started = Instant::now();
        let result = Python::attach(|py| {
            let args = args(py)?;
            let out = f.bind(py).call1(args)?;
            read(&out)
        });
        self.calls[which].fetch_add(1, Ordering::Relaxed);
        self.nanos[which].fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
        match result {
            Ok(v) => Some(v),
            Err(e) => {
                self.fail(e);
                None
            }
        }
    }

    fn input<'py>(&self, py: Python<'py>, u: usize) -> PyResult<Bound<'py, PyAny>> {
        self.inputs
            .get(u)
            .map(|i| i.bind(py).clone())
            .ok_or_else(|| PyValueError::new_err(format!("input index {u} is out of range")))
    }
}

/// `xs` as a `(n, N)` float64 array.
fn states<'py, const N: usize>(py: Python<'py>, xs: &[Vector<N>]) -> PyResult<Bound<'py, PyAny>> {
    let mut flat = Vec::with_capacity(xs.len() * N);
    for x in xs {
        flat.extend_from_slice(x.as_slice());
    }
    Ok(PyArray1::from_vec(py, flat).reshape([xs.len(), N])?.into_any())
}

fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let shape: Vec<String> = a.shape().iter().map(ToString::to_string).collect();
        let shape =
            if shape.len() == 1 { format!("({},)", shape[0]) } else { format!("({})", shape.join(", ")) };
        return format!("an array of dtype {} and shape {shape}", a.dtype());
    }
    let type_name = obj.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string());
    format!("a {type_name}")
}

/// The float64 entries (row-major) of `obj`, which must be an array of shape `shape`, all
/// finite; a `ValueError` naming `callback` otherwise.
pub fn read_array(obj: &Bound<'_, PyAny>, callback: &str, shape: &[usize]) -> PyResult<Vec<f64>> {
    let expected = match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")),
    };
    let wrong = || {
        PyValueError::new_err(format!(
            "{callback} returned {}; expected a float64 array of shape {expected}",
            describe(obj)
        ))
    };
    let array = obj.cast::<numpy::PyArrayDyn<f64>>().map_err(|_| wrong())?;
    if array.shape() != shape {
        return Err(wrong());
    }
    let ro = array.try_readonly().map_err(|_| wrong())?;
    let values: Vec<f64> = match ro.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => ro.as_array().iter().copied().collect(),
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let at = if shape.len() == 2 && shape[1] > 0 {
            format!("row {}, column {}", i / shape[1], i % shape[1])
        } else {
            format!("index {i}")
        };
        return Err(PyValueError::new_err(format!(
            "{callback} returned a non-finite value ({}) at {at}; values must be finite",
            values[i]
        )));
    }
    Ok(values)
}

/// `obj` as a finite float (a Python or numpy float); a `ValueError` naming `callback`
/// otherwise.
pub fn read_float(obj: &Bound<'_, PyAny>, callback: &str) -> PyResult<f64> {
    let value: f64 = obj.extract().map_err(|_| {
        PyValueError::new_err(format!("{callback} returned {}; expected a float", describe(obj)))
    })?;
    if !value.is_finite() {
        return Err(PyValueError::new_err(format!(
            "{callback} returned a non-finite value ({value}); it must be finite"
        )));
    }
    Ok(value)
}

/// The entries of `obj`, which must be a bool array of shape `(n,)`; a `ValueError` naming
/// `callback` otherwise.
pub fn read_bools(obj: &Bound<'_, PyAny>, callback: &str, n: usize) -> PyResult<Vec<bool>> {
    let wrong = || {
        PyValueError::new_err(format!(
            "{callback} returned {}; expected a bool array of shape ({n},)",
            describe(obj)
        ))
    };
    let array = obj.cast::<numpy::PyArrayDyn<bool>>().map_err(|_| wrong())?;
    if array.shape() != [n] {
        return Err(wrong());
    }
    let ro = array.try_readonly().map_err(|_| wrong())?;
    Ok(ro.as_array().iter().copied().collect())
}

fn nan_states<const N: usize>(n: usize, out: &mut Vec<Vector<N>>) {
    out.clear();
    out.resize(n, Vector::<N>::from_element(f64::NAN));
}

/// The planners' model: `x' = f(x, u) + w`, `w ~ N(0, Q)`, `f` a Python callable
/// `f(points (n, N), u) -> (n, N)`.
#[derive(Clone)]
pub struct PyModel<const N: usize> {
    /// The callbacks.
    pub callbacks: std::sync::Arc<Callbacks>,
    /// `Q`.
    pub noise_covariance: Matrix<N>,
}

impl<const N: usize> PyModel<N> {
    /// `f` at every state of `xs`, into `out` (NaN states after a failure).
    fn apply_batch(&self, xs: &[Vector<N>], u: usize, out: &mut Vec<Vector<N>>) {
        let values = self.callbacks.call(
            TRANSITION,
            |py| PyTuple::new(py, [states(py, xs)?, self.callbacks.input(py, u)?]),
            |r| read_array(r, "transition", &[xs.len(), N]),
        );
        match values {
            Some(v) => {
                out.clear();
                out.extend(v.chunks_exact(N).map(Vector::<N>::from_column_slice));
            }
            None => nan_states(xs.len(), out),
        }
    }
}

impl<const N: usize> TransitionModel<N, N> for PyModel<N> {
    type Input = usize;

    fn transition(&self, x: &Vector<N>, u: &usize, w: &Vector<N>) -> Vector<N> {
        let mut out = Vec::with_capacity(1);
        self.apply_batch(std::slice::from_ref(x), *u, &mut out);
        out.first().map_or_else(|| Vector::<N>::from_element(f64::NAN), |y| y + w)
    }

    fn transition_batch(&self, xs: &[Vector<N>], u: &usize, ws: &[Vector<N>], out: &mut Vec<Vector<N>>) {
        self.apply_batch(xs, *u, out);
        for (y, w) in out.iter_mut().zip(ws) {
            *y += w;
        }
    }

    fn prefers_batches(&self) -> bool {
        true
    }

    fn noise_covariance(&self) -> Matrix<N> {
        self.noise_covariance
    }

    /// The user's `transition_jacobian(x (N,), u) -> (N, N)`, or central differences of `f`
    /// (the step of the Rust models' default) in one call of `f` with `2 N` states.
    fn jacobian_state(&self, x: &Vector<N>, u: &usize, _w: &Vector<N>) -> Matrix<N> {
        if self.callbacks.has(TRANSITION_JACOBIAN) {
            let values = self.callbacks.call(
                TRANSITION_JACOBIAN,
                |py| {
                    let x = PyArray1::from_slice(py, x.as_slice()).into_any();
                    PyTuple::new(py, [x, self.callbacks.input(py, *u)?])
                },
                |r| read_array(r, "transition_jacobian", &[N, N]),
            );
            return values
                .map_or_else(|| Matrix::<N>::from_element(f64::NAN), |v| Matrix::<N>::from_row_slice(&v));
        }
        central_difference_batch(x, |points| {
            let mut values = Vec::with_capacity(points.len());
            self.apply_batch(points, *u, &mut values);
            values
        })
    }

    fn jacobian_noise(&self, _x: &Vector<N>, _u: &usize, _w: &Vector<N>) -> SMatrix<f64, N, N> {
        Matrix::<N>::identity()
    }
}

/// The sensor: `z = h(x) + v`, `v ~ N(0, R)`, `h` a Python callable `h(points (n, N)) -> (n, m)`,
/// with an optional `residual(z (m,), predicted (n, m)) -> (n, m)` (e.g. wrapping angles).
#[derive(Clone)]
pub struct PySensor<const N: usize> {
    /// The callbacks.
    pub callbacks: std::sync::Arc<Callbacks>,
    /// `R`.
    pub noise: MeasurementNoise,
}

impl<const N: usize> PySensor<N> {
    /// `h` at every state (row-major `(n, m)`), `None` after a failure.
    fn measure_batch(&self, xs: &[Vector<N>]) -> Option<Vec<f64>> {
        let m = self.callbacks.measurement_dim;
        self.callbacks.call(
            MEASUREMENT,
            |py| PyTuple::new(py, [states(py, xs)?]),
            |r| read_array(r, "measurement", &[xs.len(), m]),
        )
    }

    /// The user's `measurement_std` at every state (row-major `(n, m)`), `None` after a
    /// failure; every entry must be positive.
    fn std_batch(&self, xs: &[Vector<N>]) -> Option<Vec<f64>> {
        let m = self.callbacks.measurement_dim;
        self.callbacks.call(
            MEASUREMENT_STD,
            |py| PyTuple::new(py, [states(py, xs)?]),
            |r| {
                let v = read_array(r, "measurement_std", &[xs.len(), m])?;
                match v.iter().position(|&s| s <= 0.0) {
                    Some(i) => Err(PyValueError::new_err(format!(
                        "measurement_std returned {} at row {}, column {}; standard deviations must be positive",
                        v[i],
                        i / m.max(1),
                        i % m.max(1)
                    ))),
                    None => Ok(v),
                }
            },
        )
    }

    /// The residuals `z - predicted` (or the user's `residual`), row-major `(n, m)`.
    fn residuals(&self, z: &DVector<f64>, predicted: Vec<f64>) -> Option<Vec<f64>> {
        let m = self.callbacks.measurement_dim;
        if !self.callbacks.has(RESIDUAL) {
            let mut r = predicted;
            for row in r.chunks_exact_mut(m.max(1)) {
                for (ri, zi) in row.iter_mut().zip(z.iter()) {
                    *ri = zi - *ri;
                }
            }
            return Some(r);
        }
        let n = predicted.len() / m.max(1);
        self.callbacks.call(
            RESIDUAL,
            |py| {
                let zs = PyArray1::from_slice(py, z.as_slice()).into_any();
                let p = PyArray1::from_vec(py, predicted).reshape([n, m])?.into_any();
                PyTuple::new(py, [zs, p])
            },
            |r| read_array(r, "residual", &[n, m]),
        )
    }
}

impl<const N: usize> MeasurementModel<N> for PySensor<N> {
    fn measurement_dim(&self) -> usize {
        self.callbacks.measurement_dim
    }

    fn measure_into(&self, x: &Vector<N>, out: &mut DVector<f64>) {
        match self.measure_batch(std::slice::from_ref(x)) {
            Some(v) => out.as_mut_slice().copy_from_slice(&v),
            None => out.fill(f64::NAN),
        }
    }

    fn noise(&self) -> MeasurementNoise {
        self.noise.clone()
    }

    /// With `measurement_std`: the noise depends on the state.
    fn noise_depends_on_state(&self) -> bool {
        self.callbacks.has(MEASUREMENT_STD)
    }

    /// `measurement_std(x)` as independent normals (the representative noise without it; NaN
    /// after a failure).
    fn noise_at(&self, x: &Vector<N>) -> MeasurementNoise {
        if !self.callbacks.has(MEASUREMENT_STD) {
            return self.noise.clone();
        }
        let m = self.callbacks.measurement_dim;
        let stds = self.std_batch(std::slice::from_ref(x)).unwrap_or_else(|| vec![f64::NAN; m]);
        MeasurementNoise::from_std_devs(DVector::from_vec(stds))
    }

    fn residual_into(&self, z: &DVector<f64>, predicted: &DVector<f64>, out: &mut DVector<f64>) {
        match self.residuals(z, predicted.as_slice().to_vec()) {
            Some(r) => out.as_mut_slice().copy_from_slice(&r),
            None => out.fill(f64::NAN),
        }
    }

    /// The user's `measurement_jacobian(x (N,)) -> (m, N)`, or central differences of `h` in
    /// one call with `2 N` states.
    fn jacobian(&self, x: &Vector<N>) -> DMatrix<f64> {
        let m = self.callbacks.measurement_dim;
        if self.callbacks.has(MEASUREMENT_JACOBIAN) {
            let values = self.callbacks.call(
                MEASUREMENT_JACOBIAN,
                |py| PyTuple::new(py, [PyArray1::from_slice(py, x.as_slice()).into_any()]),
                |r| read_array(r, "measurement_jacobian", &[m, N]),
            );
            return values.map_or_else(
                || DMatrix::from_element(m, N, f64::NAN),
                |v| DMatrix::from_row_slice(m, N, &v),
            );
        }
        let (points, widths) = central_difference_points(x);
        let Some(values) = self.measure_batch(&points) else {
            return DMatrix::from_element(m, N, f64::NAN);
        };
        let mut jac = DMatrix::zeros(m, N);
        for (j, width) in widths.iter().enumerate() {
            for i in 0..m {
                jac[(i, j)] = (values[2 * j * m + i] - values[(2 * j + 1) * m + i]) / width;
            }
        }
        jac
    }

    fn log_likelihoods(
        &self,
        xs: &[Vector<N>],
        z: &DVector<f64>,
        workspace: &mut LikelihoodWorkspace,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        let m = self.callbacks.measurement_dim;
        let residuals = self.measure_batch(xs).and_then(|p| self.residuals(z, p));
        if self.callbacks.has(MEASUREMENT_STD) {
            // log N(r; 0, diag(s^2)) of each state's own standard deviations.
            match residuals.zip(self.std_batch(xs)) {
                Some((r, s)) => {
                    out.extend(r.chunks_exact(m.max(1)).zip(s.chunks_exact(m.max(1))).map(|(row, stds)| {
                        row.iter()
                            .zip(stds)
                            .map(|(ri, si)| {
                                -0.5 * (ri / si).powi(2) - si.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
                            })
                            .sum::<f64>()
                    }))
                }
                None => out.resize(xs.len(), f64::NAN),
            }
            return;
        }
        match residuals {
            Some(r) => out.extend(r.chunks_exact(m.max(1)).map(|row| workspace.residual_log_likelihood(row))),
            None => out.resize(xs.len(), f64::NAN),
        }
    }
}

/// Upper bounds of the stage value: one for every depth, or one per depth.
#[derive(Debug, Clone, PartialEq)]
pub enum StageBound {
    /// The same at every depth.
    Constant(f64),
    /// By depth (the last repeats beyond the list).
    ByDepth(Vec<f64>),
}

impl StageBound {
    /// The bound at `depth` (the last one given beyond the list).
    pub fn at(&self, depth: usize) -> f64 {
        match self {
            StageBound::Constant(b) => *b,
            StageBound::ByDepth(bounds) => {
                bounds.get(depth).or(bounds.last()).copied().unwrap_or(f64::INFINITY)
            }
        }
    }
}

/// The value function: `value(points (n, N), u, depth) -> (n,)` and
/// `terminal_value(points) -> (n,)`, with their upper bounds.
#[derive(Clone)]
pub struct PyValue<const N: usize> {
    /// The callbacks.
    pub callbacks: std::sync::Arc<Callbacks>,
    /// Upper bound of the stage value.
    pub stage_bound: StageBound,
    /// Upper bound of the terminal value.
    pub terminal_bound: f64,
    /// Upper bound of the value-to-go estimate per depth, if given.
    pub estimate_bound: Option<StageBound>,
    /// Whether the stage value ignores its input.
    pub state_only: bool,
}

impl<const N: usize> PyValue<N> {
    fn stage_batch(&self, step: usize, xs: &[Vector<N>], u: usize, out: &mut [f64]) {
        let values = self.callbacks.call(
            VALUE,
            |py| {
                let depth = step.into_pyobject(py)?.into_any();
                PyTuple::new(py, [states(py, xs)?, self.callbacks.input(py, u)?, depth])
            },
            |r| read_array(r, "value", &[xs.len()]),
        );
        match values {
            Some(v) => out.copy_from_slice(&v),
            None => out.fill(f64::NAN),
        }
    }

    fn terminal_batch(&self, xs: &[Vector<N>], out: &mut [f64]) {
        let values = self.callbacks.call(
            TERMINAL,
            |py| PyTuple::new(py, [states(py, xs)?]),
            |r| read_array(r, "terminal_value", &[xs.len()]),
        );
        match values {
            Some(v) => out.copy_from_slice(&v),
            None => out.fill(f64::NAN),
        }
    }
}

impl<const N: usize> ValueFunction<N> for PyValue<N> {
    type Input = usize;

    fn stage_value(&self, step: usize, x: &Vector<N>, u: &usize) -> f64 {
        let mut out = [0.0];
        self.stage_batch(step, std::slice::from_ref(x), *u, &mut out);
        out[0]
    }

    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.stage_bound.at(step)
    }

    /// The estimate's bound at the horizon (`estimate_bound`); above it, the per-stage sum.
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.estimate_bound.as_ref().filter(|_| depth == horizon).map(|b| b.at(depth))
    }

    fn terminal_value(&self, x: &Vector<N>) -> f64 {
        let mut out = [0.0];
        self.terminal_batch(std::slice::from_ref(x), &mut out);
        out[0]
    }

    fn terminal_upper_bound(&self) -> f64 {
        self.terminal_bound
    }

    fn stage_value_is_state_only(&self) -> bool {
        self.state_only
    }

    fn prefers_batches(&self) -> bool {
        true
    }

    fn stage_values_batch(&self, step: usize, xs: &[Vector<N>], u: &usize, out: &mut [f64]) {
        self.stage_batch(step, xs, *u, out);
    }

    fn terminal_values(&self, xs: &[Vector<N>], out: &mut [f64]) {
        self.terminal_batch(xs, out);
    }

    fn may_terminate(&self) -> bool {
        self.callbacks.has(IS_TERMINAL)
    }

    /// The user's `is_terminal(points (1, N)) -> bool (1,)` (`false` after a failure, which the
    /// decision then raises).
    fn is_terminal(&self, x: &Vector<N>) -> bool {
        self.callbacks
            .call(
                IS_TERMINAL,
                |py| PyTuple::new(py, [states(py, std::slice::from_ref(x))?]),
                |r| read_bools(r, "is_terminal", 1),
            )
            .is_some_and(|v| v[0])
    }

    /// The user's `value_to_go_estimate(points (1, N), depth) -> (1,)` (NaN after a failure).
    fn value_to_go_estimate(&self, depth: usize, x: &Vector<N>) -> Option<f64> {
        if !self.callbacks.has(VALUE_TO_GO) {
            return None;
        }
        let value = self.callbacks.call(
            VALUE_TO_GO,
            |py| {
                let depth = depth.into_pyobject(py)?.into_any();
                PyTuple::new(py, [states(py, std::slice::from_ref(x))?, depth])
            },
            |r| read_array(r, "value_to_go_estimate", &[1]),
        );
        Some(value.map_or(f64::NAN, |v| v[0]))
    }

    /// The user's `belief_value_to_go_estimate(points (n, N), weights (n,), depth) -> float`
    /// (NaN after a failure).
    fn belief_value_to_go_estimate(&self, depth: usize, xs: &[Vector<N>], weights: &[f64]) -> Option<f64> {
        if !self.callbacks.has(BELIEF_VALUE_TO_GO) {
            return None;
        }
        let value = self.callbacks.call(
            BELIEF_VALUE_TO_GO,
            |py| {
                let depth = depth.into_pyobject(py)?.into_any();
                let weights = PyArray1::from_slice(py, weights).into_any();
                PyTuple::new(py, [states(py, xs)?, weights, depth])
            },
            |r| read_float(r, "belief_value_to_go_estimate"),
        );
        Some(value.unwrap_or(f64::NAN))
    }
}

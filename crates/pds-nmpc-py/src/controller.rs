//! `pds_nmpc.Controller` and `pds_nmpc.experiment` for a system written in Python: the native
//! halves (`_System`, `_Controller`, `_experiment`); `python/pds_nmpc/_controller.py` checks the
//! arguments and wraps them.
//!
//! The state dimension is a const generic in the workspace's crates; the binding instantiates
//! dimensions 1 to 6 and dispatches at run time.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bench_harness::compare::{Comparison, run_comparison};
use bench_harness::experiment::{CancelHook, ExperimentOptions, PaperSettings, ScenarioId, WorkerWrapper};
use bench_harness::planners::{Method, MethodSettings, check_limits};
use bench_harness::progress::ProgressMode;
use bench_harness::system::{
    InitialBelief, InputOf, Measure, Problem, RecordSchema, StepOutcome, System, Trajectory,
};
use bench_harness::view::MapView;
use estimators::nalgebra::DVector;
use estimators::{
    DiracMixture, Estimator, GaussianSampler, Matrix, MeasurementModel, MeasurementNoise,
    MeasurementNoiseSampler, Vector,
};
use nmpc_tree::{Controller, Decision, Explanation, Leaf, WithLeaf};
use numpy::PyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::core::pythonic;
use crate::pysystem::{
    CALLBACK_COUNT, CallbackSpec, Callbacks, PyModel, PySensor, PyValue, StageBound, read_array,
};

/// Largest state dimension.
pub const MAX_STATE_DIM: usize = 6;

/// A system written in Python, as the native layer holds it (built by
/// `pds_nmpc.System`, which has checked every argument).
#[pyclass(module = "pds_nmpc._native", name = "_System", frozen)]
pub struct NativeSystem {
    callbacks: Arc<Callbacks>,
    process_noise: Vec<f64>,
    measurement_noise: MeasurementNoise,
    initial_mean: Vec<f64>,
    initial_cov: Vec<f64>,
    /// A weighted set of states (row-major `(n, dim)`, weights) instead of the Gaussian.
    initial_particles: Option<(Vec<f64>, Vec<f64>)>,
    stage_bound: StageBound,
    terminal_bound: f64,
    /// Upper bound of `value_to_go_estimate` per depth (the leaf `estimate` needs it).
    estimate_bound: Option<StageBound>,
    state_only: bool,
    measures_start: bool,
    definition: String,
}

#[pymethods]
impl NativeSystem {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (dim, measurement_dim, functions, inputs, process_noise, measurement_noise,
        measurement_noise_full, initial_mean, initial_cov, initial_particles, stage_bound, terminal_bound,
        estimate_bound, state_only, measures_start, definition))]
    fn new(
        dim: usize,
        measurement_dim: usize,
        functions: Vec<Option<Py<PyAny>>>,
        inputs: Vec<(Py<PyAny>, Vec<f64>)>,
        process_noise: Vec<f64>,
        measurement_noise: Vec<f64>,
        measurement_noise_full: bool,
        initial_mean: Vec<f64>,
        initial_cov: Vec<f64>,
        initial_particles: Option<(Vec<f64>, Vec<f64>)>,
        stage_bound: Vec<f64>,
        terminal_bound: f64,
        estimate_bound: Option<Vec<f64>>,
        state_only: bool,
        measures_start: bool,
        definition: String,
    ) -> PyResult<Self> {
        let internal = |what: &str| PyRuntimeError::new_err(format!("internal error in pds_nmpc: {what}"));
        if !(1..=MAX_STATE_DIM).contains(&dim) {
            return Err(PyValueError::new_err(format!(
                "the state dimension is {dim}; supported dimensions are 1..={MAX_STATE_DIM}"
            )));
        }
        let functions: [Option<Py<PyAny>>; CALLBACK_COUNT] =
            functions.try_into().map_err(|_| internal("callback count"))?;
        if let Some((points, weights)) = &initial_particles
            && (weights.is_empty() || points.len() != weights.len() * dim)
        {
            return Err(internal("initial particle sizes"));
        }
        if process_noise.len() != dim * dim || initial_cov.len() != dim * dim || initial_mean.len() != dim {
            return Err(internal("covariance sizes"));
        }
        let m = measurement_dim;
        let measurement_noise = if measurement_noise_full {
            if measurement_noise.len() != m * m {
                return Err(internal("measurement covariance size"));
            }
            MeasurementNoise::Full(estimators::nalgebra::DMatrix::from_row_slice(m, m, &measurement_noise))
        } else {
            if measurement_noise.len() != m {
                return Err(internal("measurement noise size"));
            }
            MeasurementNoise::Diagonal(DVector::from_vec(measurement_noise))
        };
        let by_depth = |bounds: Vec<f64>| match bounds.as_slice() {
            [b] => StageBound::Constant(*b),
            _ => StageBound::ByDepth(bounds),
        };
        let stage_bound = by_depth(stage_bound);
        let estimate_bound = estimate_bound.map(by_depth);
        Ok(NativeSystem {
            callbacks: Arc::new(Callbacks::new(CallbackSpec { dim, measurement_dim, functions, inputs })),
            process_noise,
            measurement_noise,
            initial_mean,
            initial_cov,
            initial_particles,
            stage_bound,
            terminal_bound,
            estimate_bound,
            state_only,
            measures_start,
            definition,
        })
    }

    /// Calls and seconds spent in each callback since the system was built: a list of
    /// `(name, calls, seconds)`.
    fn callback_stats(&self) -> Vec<(&'static str, u64, f64)> {
        self.callbacks.stats()
    }
}

/// The typed parts of a system of dimension `N`.
struct Parts<const N: usize> {
    model: PyModel<N>,
    sensor: PySensor<N>,
    value: PyValue<N>,
    belief: InitialBelief<N>,
}

impl NativeSystem {
    fn parts<const N: usize>(&self) -> Parts<N> {
        Parts {
            model: PyModel {
                callbacks: self.callbacks.clone(),
                noise_covariance: Matrix::<N>::from_row_slice(&self.process_noise),
            },
            sensor: PySensor { callbacks: self.callbacks.clone(), noise: self.measurement_noise.clone() },
            value: PyValue {
                callbacks: self.callbacks.clone(),
                stage_bound: self.stage_bound.clone(),
                terminal_bound: self.terminal_bound,
                estimate_bound: self.estimate_bound.clone(),
                state_only: self.state_only,
            },
            belief: self.initial_belief::<N>(),
        }
    }

    /// The initial belief: the weighted set if one was given, else the Gaussian. (`pds_nmpc.System`
    /// has checked the set: finite states, weights >= 0 with a positive sum.)
    fn initial_belief<const N: usize>(&self) -> InitialBelief<N> {
        let gaussian = || {
            InitialBelief::gaussian(
                Vector::<N>::from_column_slice(&self.initial_mean),
                Matrix::<N>::from_row_slice(&self.initial_cov),
            )
        };
        let Some((points, weights)) = &self.initial_particles else { return gaussian() };
        let points = points.chunks_exact(N).map(Vector::<N>::from_column_slice).collect();
        DiracMixture::new(points, weights.clone()).map_or_else(|_| gaussian(), InitialBelief::particles)
    }
}

/// Runs `$body` with `const $n: usize` bound to the run-time dimension `$dim` (1..=6).
macro_rules! with_dim {
    ($dim:expr, $n:ident => $body:expr) => {
        match $dim {
            1 => {
                const $n: usize = 1;
                $body
            }
            2 => {
                const $n: usize = 2;
                $body
            }
            3 => {
                const $n: usize = 3;
                $body
            }
            4 => {
                const $n: usize = 4;
                $body
            }
            5 => {
                const $n: usize = 5;
                $body
            }
            6 => {
                const $n: usize = 6;
                $body
            }
            other => Err(PyValueError::new_err(format!(
                "the state dimension is {other}; supported dimensions are 1..={MAX_STATE_DIM}"
            ))),
        }
    };
}

/// The planner settings of `settings_json` (the scenario file's `[controllers]` table as JSON),
/// checked, and the method `planner`.
fn planner_settings(planner: &str, settings_json: &str, inputs: usize) -> PyResult<(Method, MethodSettings)> {
    let method: Method = planner.parse().map_err(|_| {
        PyValueError::new_err(format!(
            "planner must be one of \"pds\", \"det\", \"ekf\", \"dm\", \"pomcpow\", \"pomcpow_2x\", \"pomcpow_4x\", got {planner:?}"
        ))
    })?;
    let settings = method_settings(settings_json, inputs)?;
    Ok((method, settings))
}

/// A `ValueError` with a library message as a Python user reads it ([`pythonic`]).
fn value_error(message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(pythonic(&message.to_string()))
}

/// A planner's refusal of its settings, naming the key (`settings["pds.schedule"]: must not
/// increase ...`) when the library names it.
fn settings_error(e: nmpc_tree::Error) -> PyErr {
    match e {
        nmpc_tree::Error::InvalidParameter { name, reason } if name.contains('.') => {
            value_error(format!("settings[{name:?}]: {reason}"))
        }
        other => value_error(format!("settings: {other}")),
    }
}

fn method_settings(settings_json: &str, inputs: usize) -> PyResult<MethodSettings> {
    let settings: MethodSettings = serde_json::from_str(settings_json).map_err(|e| {
        let at = serde_json::from_str(settings_json).ok().and_then(|v| failing_key(&v)).unwrap_or_default();
        value_error(format!("settings{at}: {}", strip_position(&e.to_string())))
    })?;
    settings.validate().map_err(settings_error)?;
    check_limits(&settings, inputs)
        .map_err(|(field, problem)| value_error(format!("settings[{field:?}]: {problem}")))?;
    Ok(settings)
}

/// Where in `value` (a `[controllers]` table as JSON) deserialisation fails, as
/// `["pds.schedule"]`: the first key (or key of a nested table) that fails on its own. serde's
/// errors from a field's own validation carry no path.
fn failing_key(value: &serde_json::Value) -> Option<String> {
    let fails = |v: serde_json::Value| serde_json::from_value::<MethodSettings>(v).is_err();
    let table = value.as_object()?;
    for (key, inner) in table {
        if !fails(serde_json::json!({ key: inner })) {
            continue;
        }
        if let Some(fields) = inner.as_object() {
            for (field, v) in fields {
                if fails(serde_json::json!({ key: { field: v } })) {
                    return Some(format!("[{:?}]", format!("{key}.{field}")));
                }
            }
        }
        return Some(format!("[{key:?}]"));
    }
    None
}

/// serde_json's " at line 1 column 42" says nothing to a user who passed a dict.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

/// The raised error: the callbacks' own (the user's exception, or a ValueError naming the
/// callback) if one failed, else the library's as a ValueError.
fn library_error(callbacks: &Callbacks, error: impl std::fmt::Display) -> PyErr {
    callbacks.take_failure().unwrap_or_else(|| value_error(error))
}

/// `message` with the search's bound violation (`expected value V at step S exceeds the
/// declared upper bound B`, nmpc-tree's text) told in the Python arguments: a stage value
/// above `stage_bound`, or, at step `horizon`, a terminal value above `terminal_bound` (with
/// the leaf `estimate`: a value-to-go estimate above `estimate_bound`).
pub fn name_bounds(message: &str, horizon: Option<(usize, Leaf)>) -> String {
    const HEAD: &str = "expected value ";
    const AT: &str = " at step ";
    const ABOVE: &str = " exceeds the declared upper bound ";
    let Some(start) = message.find(HEAD) else { return message.to_string() };
    let rest = &message[start + HEAD.len()..];
    let parse = || -> Option<(f64, usize, f64, usize)> {
        let (value, rest) = rest.split_once(AT)?;
        let (step, rest) = rest.split_once(ABOVE)?;
        let bound_len =
            rest.find(|c: char| !(c.is_ascii_alphanumeric() || "+-.".contains(c))).unwrap_or(rest.len());
        // A sentence's full stop is not part of the number.
        let bound_len = if rest[..bound_len].ends_with('.') { bound_len - 1 } else { bound_len };
        let consumed = value.len() + AT.len() + step.len() + ABOVE.len() + bound_len;
        Some((value.parse().ok()?, step.parse().ok()?, rest[..bound_len].parse().ok()?, consumed))
    };
    let Some((value, step, bound, consumed)) = parse() else { return message.to_string() };
    let (value, bound) = (crate::core::py_float(value), crate::core::py_float(bound));
    let told = if horizon == Some((step, Leaf::Belief)) {
        format!(
            "the leaf value at the horizon ({step}) is {value}, above the bound {bound} (estimate_bound, or \
             terminal_bound where it is larger): estimate_bound must be an upper bound of \
             belief_value_to_go_estimate over all beliefs (and of value_to_go_estimate over all states)"
        )
    } else if horizon == Some((step, Leaf::Estimate)) {
        format!(
            "the expected value_to_go_estimate at the horizon ({step}) is {value}, above the bound {bound} \
             (estimate_bound, or terminal_bound where it is larger): estimate_bound must be an upper bound of \
             value_to_go_estimate over all states"
        )
    } else if horizon == Some((step, Leaf::Terminal)) {
        format!(
            "the expected terminal_value is {value}, above terminal_bound = {bound}: terminal_bound must be \
             an upper bound of terminal_value over all states"
        )
    } else {
        format!(
            "the expected stage value (of value) at depth {step} is {value}, above stage_bound ({bound} at \
             that depth): stage_bound must be an upper bound of value over all states and inputs"
        )
    };
    format!("{}{told}{}", &message[..start], &message[start + HEAD.len() + consumed..])
}

/// The Python argument of `experiment` for an option the experiment layer names as the
/// command line does (`--record` is `record_runs`, `--methods` is `planners`).
fn experiment_argument(flag: &str) -> String {
    match flag {
        "--methods" | "planner" => "planners".into(),
        "--record" => "record_runs".into(),
        "controllers" => "settings".into(),
        "controllers.pomcpow.cpu_budget" => "settings[\"pomcpow.cpu_budget\"]".into(),
        other => crate::core::python_argument(other),
    }
}

/// An error of the experiment layer as the Python exception `experiment` raises: a callback's
/// own error first; options named by their Python arguments; a run's failure (e.g. a bound
/// violation, named by [`name_bounds`] with the planner's `horizon`) as `ValueError`; I/O
/// errors as the `OSError` subclass of their error number, with the path.
fn experiment_error(
    py: Python<'_>,
    callbacks: &Callbacks,
    e: bench_harness::HarnessError,
    horizon: impl Fn(&str) -> Option<(usize, Leaf)>,
) -> PyErr {
    use bench_harness::HarnessError as H;
    if let Some(failure) = callbacks.take_failure() {
        return failure;
    }
    let experiment_words = |reason: &str| {
        reason
            .replace("controllers.pomcpow.cpu_budget", "settings[\"pomcpow.cpu_budget\"]")
            .replace("among the methods", "among the planners")
            .replace(
                "gives no value-to-go estimate with a bound (ValueFunction::estimated_value_to_go_upper_bound)",
                "has no value_to_go_estimate with an estimate_bound",
            )
    };
    match e {
        H::Usage { flag, reason } => value_error(format!(
            "invalid value for {}: {}",
            experiment_argument(flag),
            experiment_words(&reason)
        )),
        H::RunFailed { method, run, reason } => value_error(format!(
            "run {run} of planner {method} failed: {}",
            name_bounds(&reason, horizon(&method))
        )),
        other => crate::to_py_err(py, crate::core::Error::from(other)),
    }
}

/// A controller of any dimension and estimator, as the Python class drives it.
trait DynController {
    fn observe(&mut self, z: &[f64]) -> Result<(), String>;
    fn decide(&mut self) -> Result<Decision<usize>, String>;
    fn apply(&mut self, input: usize) -> Result<(), String>;
    fn explain(&mut self, decision: &Decision<usize>) -> Result<ExplanationOut, String>;
    fn mean(&self) -> Vec<f64>;
    fn covariance(&self) -> Vec<f64>;
    fn horizon(&self) -> usize;
    fn reset(&mut self);
    fn reseed(&mut self, seed: u64);
}

/// An explanation with the dimension erased.
struct ExplanationOut {
    root: (Vec<Vec<f64>>, Vec<f64>),
    root_value: f64,
    plan: Vec<PlannedOut>,
    input_values: Vec<f64>,
    branches: Vec<BranchingOut>,
}

/// The measurement branches at one branching depth of an explained plan.
struct BranchingOut {
    depth: usize,
    followed: usize,
    branches: Vec<BranchOut>,
}

/// One measurement branch of an explained plan.
struct BranchOut {
    probability: f64,
    measurement: Vec<f64>,
    points: Vec<Vec<f64>>,
    weights: Vec<f64>,
    value: f64,
    input: usize,
}

/// One depth of an explained plan.
struct PlannedOut {
    depth: usize,
    input: usize,
    expected_value: f64,
    points: Vec<Vec<f64>>,
    weights: Vec<f64>,
}

impl<const N: usize> From<Explanation<N>> for ExplanationOut {
    fn from(e: Explanation<N>) -> Self {
        let rows = |p: &[[f64; N]]| p.iter().map(|x| x.to_vec()).collect::<Vec<_>>();
        ExplanationOut {
            root: (rows(&e.root.points), e.root.weights.clone()),
            root_value: e.root_value,
            plan: e
                .plan
                .iter()
                .map(|d| PlannedOut {
                    depth: d.depth,
                    input: d.input,
                    expected_value: d.expected_value,
                    points: rows(&d.predicted.points),
                    weights: d.predicted.weights.clone(),
                })
                .collect(),
            input_values: e.input_values,
            branches: e
                .branches
                .iter()
                .map(|b| BranchingOut {
                    depth: b.depth,
                    followed: b.followed,
                    branches: b
                        .branches
                        .iter()
                        .map(|x| BranchOut {
                            probability: x.probability,
                            measurement: x.measurement.clone(),
                            points: rows(&x.posterior.points),
                            weights: x.posterior.weights.clone(),
                            value: x.value,
                            input: x.input,
                        })
                        .collect(),
                })
                .collect(),
        }
    }
}

type PyController<E, const N: usize> = Controller<PyModel<N>, PySensor<N>, PyValue<N>, E, N, N>;

impl<E: Estimator<N>, const N: usize> DynController for PyController<E, N> {
    fn observe(&mut self, z: &[f64]) -> Result<(), String> {
        Controller::observe(self, &DVector::from_column_slice(z)).map(|_| ()).map_err(|e| e.to_string())
    }
    fn decide(&mut self) -> Result<Decision<usize>, String> {
        Controller::decide(self).map_err(|e| e.to_string())
    }
    fn apply(&mut self, input: usize) -> Result<(), String> {
        Controller::apply(self, &input).map_err(|e| e.to_string())
    }
    fn explain(&mut self, decision: &Decision<usize>) -> Result<ExplanationOut, String> {
        Controller::explain(self, decision).map(Into::into).map_err(|e| e.to_string())
    }
    fn mean(&self) -> Vec<f64> {
        self.estimator().mean().as_slice().to_vec()
    }
    fn covariance(&self) -> Vec<f64> {
        self.estimator().covariance().transpose().as_slice().to_vec()
    }
    fn horizon(&self) -> usize {
        Controller::horizon(self)
    }
    fn reset(&mut self) {
        Controller::reset(self);
    }
    fn reseed(&mut self, seed: u64) {
        Controller::reseed(self, seed);
    }
}

/// The native controller (`pds_nmpc.Controller` wraps it).
#[pyclass(module = "pds_nmpc._native", name = "_Controller", unsendable)]
pub struct NativeController {
    inner: Box<dyn DynController>,
    callbacks: Arc<Callbacks>,
    last: Option<Decision<usize>>,
    dim: usize,
    measurement_dim: usize,
    /// The planner's leaf (how a bound violation at the horizon is named).
    leaf: Leaf,
}

/// A controller builder over a Python system with its planner chosen.
type PyBuilder<const N: usize, P> = nmpc_tree::ControllerBuilder<
    PyModel<N>,
    PySensor<N>,
    PyValue<N>,
    nmpc_tree::controller::NoEstimator,
    N,
    N,
    P,
>;

/// What a controller is built with, apart from its planner.
struct ControllerSetup<const N: usize> {
    seed: u64,
    budget: (Option<u64>, Option<f64>),
    ekf: bool,
    particles: usize,
    belief: InitialBelief<N>,
}

impl<const N: usize> ControllerSetup<N> {
    /// The controller of `builder` (its planner chosen) with this seed, budget and estimator.
    fn build<P: nmpc_tree::PlannerSettings<PyModel<N>, PyValue<N>, N, N>>(
        self,
        builder: PyBuilder<N, P>,
    ) -> Result<Box<dyn DynController>, nmpc_tree::Error> {
        let builder = builder
            .seed(self.seed)
            .max_expansions(self.budget.0)
            .deadline(self.budget.1.map(|ms| Duration::from_secs_f64(ms / 1e3)));
        let (belief, particles) = (self.belief, self.particles);
        if self.ekf {
            builder
                .estimator_with(move |_| belief.extended_kalman_filter())
                .build()
                .map(|c| Box::new(c) as Box<dyn DynController>)
        } else {
            builder
                .estimator_with(move |rng| belief.particle_filter(particles, Default::default(), rng))
                .build()
                .map(|c| Box::new(c) as Box<dyn DynController>)
        }
    }
}

fn build_controller<const N: usize>(
    system: &NativeSystem,
    method: Method,
    settings: &MethodSettings,
    particles: usize,
    estimator: &str,
    seed: u64,
    budget: (Option<u64>, Option<f64>),
) -> PyResult<Box<dyn DynController>> {
    let parts = system.parts::<N>();
    let ekf = match estimator {
        "auto" => method == Method::Ekf,
        "ekf" => true,
        "particles" => false,
        other => {
            return Err(PyValueError::new_err(format!(
                "estimator must be \"auto\", \"particles\" or \"ekf\", got {other:?}"
            )));
        }
    };
    let setup = ControllerSetup { seed, budget, ekf, particles, belief: parts.belief.clone() };
    let inputs: Vec<usize> = (0..system.callbacks.input_values.len()).collect();
    let has_estimate_bound = parts.value.estimate_bound.is_some();
    let builder = Controller::builder(parts.model, parts.sensor.clone(), parts.value).inputs(inputs);
    let built = match method.budget_multiple() {
        Some(multiple) => {
            if settings.pomcpow.cpu_budget.is_some() {
                return Err(PyValueError::new_err(
                    "settings[\"pomcpow.cpu_budget\"]: a CPU budget is calibrated into iterations by \
                     pds_nmpc.experiment; a Controller takes \"pomcpow.iterations\" (or deadline_ms)",
                ));
            }
            let planner = settings.pomcpow.planner(parts.sensor, multiple).map_err(settings_error)?;
            setup.build(builder.planner(planner))
        }
        None => {
            // The settings' leaf and measurement branching, as the experiment builds them.
            let leaf = settings.leaf(method);
            if leaf != Leaf::Terminal && !has_estimate_bound {
                return Err(PyValueError::new_err(format!(
                    "settings[\"{method}.leaf\"] = \"{}\" needs the System's value_to_go_estimate and its \
                     estimate_bound (an upper bound of the estimate, for the search's pruning)",
                    leaf.name()
                )));
            }
            match settings.branching_planner(method, parts.sensor.clone()).map_err(settings_error)? {
                Some(looking) => setup.build(builder.planner(WithLeaf { planner: looking, leaf })),
                None => {
                    let planner = settings.planner(method).map_err(settings_error)?;
                    setup.build(builder.planner(WithLeaf { planner, leaf }))
                }
            }
        }
    };
    built.map_err(|e| library_error(&system.callbacks, e))
}

fn stats_dict<'py>(py: Python<'py>, d: &Decision<usize>) -> PyResult<Bound<'py, PyDict>> {
    let stats = PyDict::new(py);
    stats.set_item("nodes_expanded", d.stats.nodes_expanded)?;
    stats.set_item("nodes_pruned", d.stats.nodes_pruned)?;
    stats.set_item("leaves_evaluated", d.stats.leaves_evaluated)?;
    stats.set_item("propagations", d.stats.propagations)?;
    stats.set_item("reductions", d.stats.reductions)?;
    Ok(stats)
}

impl NativeController {
    /// Runs `f` on the controller; the callbacks' error (the user's exception) wins over the
    /// library's message.
    fn run<T>(&mut self, f: impl FnOnce(&mut dyn DynController) -> Result<T, String>) -> PyResult<T> {
        let _ = self.callbacks.take_failure();
        let result = f(self.inner.as_mut());
        if let Some(e) = self.callbacks.take_failure() {
            return Err(e);
        }
        let horizon = self.inner.horizon();
        result.map_err(|m| value_error(name_bounds(&m, Some((horizon, self.leaf)))))
    }

    fn decision_dict<'py>(&self, py: Python<'py>, d: &Decision<usize>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        out.set_item("index", d.index)?;
        out.set_item("plan", d.plan.clone())?;
        out.set_item("value", d.value)?;
        out.set_item("complete", d.complete)?;
        out.set_item("time", d.elapsed.as_secs_f64())?;
        out.set_item("stats", stats_dict(py, d)?)?;
        Ok(out)
    }
}

#[pymethods]
impl NativeController {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (system, planner, settings_json, particles, estimator, seed, max_expansions, deadline_ms))]
    fn new(
        system: &NativeSystem,
        planner: &str,
        settings_json: &str,
        particles: usize,
        estimator: &str,
        seed: u64,
        max_expansions: Option<u64>,
        deadline_ms: Option<f64>,
    ) -> PyResult<Self> {
        let inputs = system.callbacks.input_values.len();
        let (method, settings) = planner_settings(planner, settings_json, inputs)?;
        let budget = (max_expansions, deadline_ms);
        let _ = system.callbacks.take_failure();
        let dim = system.callbacks.dim;
        let inner = with_dim!(dim, D => build_controller::<D>(system, method, &settings, particles, estimator, seed, budget))?;
        Ok(NativeController {
            inner,
            callbacks: system.callbacks.clone(),
            last: None,
            dim,
            measurement_dim: system.callbacks.measurement_dim,
            leaf: settings.leaf(method),
        })
    }

    fn observe(&mut self, z: Vec<f64>) -> PyResult<()> {
        if z.len() != self.measurement_dim {
            return Err(PyValueError::new_err(format!(
                "z must have shape ({},) (the measurement's dimension), got ({},)",
                self.measurement_dim,
                z.len()
            )));
        }
        self.run(|c| c.observe(&z))
    }

    fn decide<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.run(|c| c.decide())?;
        let out = self.decision_dict(py, &d)?;
        self.last = Some(d);
        Ok(out)
    }

    fn apply(&mut self, index: usize) -> PyResult<()> {
        self.run(|c| c.apply(index))
    }

    fn explain<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Some(decision) = self.last.clone() else {
            return Err(PyValueError::new_err("nothing to explain: call decide() first"));
        };
        let e = self.run(|c| c.explain(&decision))?;
        let out = PyDict::new(py);
        out.set_item("root_points", e.root.0)?;
        out.set_item("root_weights", e.root.1)?;
        out.set_item("root_value", e.root_value)?;
        out.set_item("input_values", e.input_values)?;
        let plan = PyList::empty(py);
        for p in e.plan {
            let d = PyDict::new(py);
            d.set_item("depth", p.depth)?;
            d.set_item("input", p.input)?;
            d.set_item("expected_value", p.expected_value)?;
            d.set_item("points", p.points)?;
            d.set_item("weights", p.weights)?;
            plan.append(d)?;
        }
        out.set_item("plan", plan)?;
        let branches = PyList::empty(py);
        for b in e.branches {
            let d = PyDict::new(py);
            d.set_item("depth", b.depth)?;
            d.set_item("followed", b.followed)?;
            let list = PyList::empty(py);
            for branch in b.branches {
                let x = PyDict::new(py);
                x.set_item("probability", branch.probability)?;
                x.set_item("measurement", branch.measurement)?;
                x.set_item("points", branch.points)?;
                x.set_item("weights", branch.weights)?;
                x.set_item("value", branch.value)?;
                x.set_item("input", branch.input)?;
                list.append(x)?;
            }
            d.set_item("branches", list)?;
            branches.append(d)?;
        }
        out.set_item("branches", branches)?;
        Ok(out)
    }

    fn mean(&self) -> Vec<f64> {
        self.inner.mean()
    }

    fn covariance(&self) -> Vec<f64> {
        self.inner.covariance()
    }

    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    #[getter]
    fn dim(&self) -> usize {
        self.dim
    }

    fn reset(&mut self) {
        self.last = None;
        self.inner.reset();
    }

    fn reseed(&mut self, seed: u64) {
        self.inner.reseed(seed);
    }
}

/// The experiment hooks of a run (`begin`, `step`, `record`), normalised by the Python layer:
/// `begin(x0) -> state`, `step(state, x, u_index, next) -> None | (reason, failed, state|None)`,
/// `record(state) -> JSON text`.
struct Hooks {
    begin: Py<PyAny>,
    step: Py<PyAny>,
    record: Py<PyAny>,
    schema: RecordSchema,
    max_steps: usize,
    view: Option<MapView>,
}

/// Interned stop reasons (a record's `stop` is a `&'static str`): at most this many distinct.
const MAX_REASONS: usize = 1000;
static REASONS: Mutex<BTreeSet<&'static str>> = Mutex::new(BTreeSet::new());

fn intern(reason: String) -> Result<&'static str, String> {
    let mut set = REASONS.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(r) = set.get(reason.as_str()) {
        return Ok(r);
    }
    if set.len() >= MAX_REASONS {
        return Err(format!("more than {MAX_REASONS} distinct stop reasons; use a few fixed names"));
    }
    let leaked: &'static str = Box::leak(reason.into_boxed_str());
    set.insert(leaked);
    Ok(leaked)
}

/// A Python system as the experiment layer sees it.
struct PySystem<const N: usize> {
    parts: Parts<N>,
    measures_start: bool,
    callbacks: Arc<Callbacks>,
    hooks: Hooks,
    inputs: Vec<usize>,
}

impl<const N: usize> PySystem<N> {
    fn new(system: &NativeSystem, hooks: Hooks) -> PyResult<Self> {
        let parts = system.parts::<N>();
        let noise = |what: &str, e: estimators::Error| value_error(format!("{what}: {e}"));
        // The truth draws the problem's own noise (the defaults of `System`): checked here, so a
        // bad one is named before any run.
        if let InitialBelief::Gaussian { covariance, .. } = &parts.belief {
            GaussianSampler::new(Vector::<N>::zeros(), *covariance).map_err(|e| noise("initial_cov", e))?;
        }
        GaussianSampler::process_noise(&parts.model).map_err(|e| noise("process_noise", e))?;
        MeasurementNoiseSampler::new(&parts.sensor.noise()).map_err(|e| noise("measurement_noise", e))?;
        Ok(PySystem {
            measures_start: system.measures_start,
            inputs: (0..system.callbacks.input_values.len()).collect(),
            callbacks: system.callbacks.clone(),
            parts,
            hooks,
        })
    }

    /// Calls a hook unless something failed; records its error.
    fn hook<T>(&self, f: impl for<'py> FnOnce(Python<'py>) -> PyResult<T>) -> Option<T> {
        if self.callbacks.failed() {
            return None;
        }
        match Python::attach(f) {
            Ok(v) => Some(v),
            Err(e) => {
                self.callbacks.fail(e);
                None
            }
        }
    }
}

fn vector_array<'py, const N: usize>(py: Python<'py>, x: &Vector<N>) -> Bound<'py, PyAny> {
    PyArray1::from_slice(py, x.as_slice()).into_any()
}

impl<const N: usize> Problem<N, N> for PySystem<N> {
    type Model = PyModel<N>;
    type Sensor = PySensor<N>;
    type Value<'a> = PyValue<N>;

    fn model(&self) -> &PyModel<N> {
        &self.parts.model
    }
    fn sensor(&self) -> &PySensor<N> {
        &self.parts.sensor
    }
    fn inputs(&self) -> &[usize] {
        &self.inputs
    }
    fn value(&self) -> PyValue<N> {
        self.parts.value.clone()
    }
    fn initial_belief(&self) -> InitialBelief<N> {
        self.parts.belief.clone()
    }
}

/// The truth's start and noise are the defaults: a draw of the initial belief, the
/// measurement callable plus the measurement noise, the process noise.
impl<const N: usize> System<N, N> for PySystem<N> {
    type Run = Option<Py<PyAny>>;

    fn max_steps(&self) -> usize {
        self.hooks.max_steps
    }
    fn measures_start(&self) -> bool {
        self.measures_start
    }
    fn begin(&self, x0: &Vector<N>) -> Option<Py<PyAny>> {
        self.hook(|py| self.hooks.begin.bind(py).call1((vector_array(py, x0),)).map(Bound::unbind))
    }
    fn step(
        &self,
        run: &mut Option<Py<PyAny>>,
        x: &Vector<N>,
        input: &usize,
        next: &Vector<N>,
    ) -> StepOutcome<N> {
        let error = StepOutcome::End { reason: "error", failed: true, state: *next };
        let Some(state) = run.as_ref() else { return error };
        let outcome = self.hook(|py| {
            let args = (state.bind(py), vector_array(py, x), *input, vector_array(py, next));
            let out = self.hooks.step.bind(py).call1(args)?;
            if out.is_none() {
                return Ok(None);
            }
            let (reason, failed, last): (String, bool, Option<Bound<'_, PyAny>>) = out.extract()?;
            let reason = intern(reason).map_err(PyValueError::new_err)?;
            let last = match last {
                None => *next,
                Some(a) => Vector::<N>::from_column_slice(&read_array(&a, "step's end state", &[N])?),
            };
            Ok(Some((reason, failed, last)))
        });
        match outcome {
            Some(None) => StepOutcome::Continue,
            Some(Some((reason, failed, state))) => StepOutcome::End { reason, failed, state },
            None => error,
        }
    }
    fn schema(&self) -> RecordSchema {
        self.hooks.schema.clone()
    }
    /// Empty after a failure, so the experiment refuses the run (its schema's fields are
    /// missing) instead of recording it.
    fn record_fields(
        &self,
        run: &Option<Py<PyAny>>,
        _: &Trajectory<N>,
    ) -> serde_json::Map<String, serde_json::Value> {
        let Some(state) = run.as_ref() else { return serde_json::Map::new() };
        let text = self.hook(|py| self.hooks.record.bind(py).call1((state.bind(py),))?.extract::<String>());
        let parsed = text.map(|t| serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&t));
        match parsed {
            Some(Ok(map)) => map,
            Some(Err(e)) => {
                self.callbacks.fail(PyValueError::new_err(format!("record returned no JSON object: {e}")));
                serde_json::Map::new()
            }
            None => serde_json::Map::new(),
        }
    }
    fn input_coordinates(&self, input: &InputOf<Self, N, N>) -> Vec<f64> {
        self.callbacks.input_values.get(*input).cloned().unwrap_or_default()
    }
    fn view(&self) -> Option<MapView> {
        self.hooks.view.clone()
    }
}

/// The key of the callables' code digests in the fingerprints and in `meta.json`'s settings.
const PYTHON_CODE: &str = "python_code";

/// What `_experiment` runs.
struct ExperimentSpec {
    planners: Vec<Method>,
    settings: MethodSettings,
    particles: usize,
    name: String,
    options: ExperimentOptions,
    /// The digests of the callables' code, by name (a JSON object).
    code: serde_json::Value,
}

fn run_experiment<const N: usize>(
    py: Python<'_>,
    system: &NativeSystem,
    hooks: Hooks,
    spec: ExperimentSpec,
) -> PyResult<String> {
    let py_system = PySystem::<N>::new(system, hooks)?;
    let scenario = ScenarioId::of(&spec.name, &system.definition);
    let callbacks = system.callbacks.clone();
    let _ = callbacks.take_failure();
    let paper = PaperSettings { particles: spec.particles, controllers: spec.settings.clone() };
    let mut settings_json =
        serde_json::to_value(&paper).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    // The callables' code digests: in every run's fingerprint (so a resume refuses runs of
    // other code), and in `meta.json` (so the refusal can name what changed).
    settings_json[PYTHON_CODE] = spec.code.clone();
    let comparison = Comparison::new(
        scenario,
        spec.settings.clone(),
        spec.planners.clone(),
        spec.particles,
        settings_json,
    )
    .fingerprint_extra(PYTHON_CODE, spec.code.clone());
    let work = || run_comparison(&py_system, &comparison, spec.options);
    // The experiment runs on its own threads (the callbacks take the GIL); this thread polls
    // for signals every 50 ms, so Ctrl-C stops it: every later callback then fails.
    let outcome = std::thread::scope(|s| {
        let handle = s.spawn(work);
        loop {
            if handle.is_finished() {
                break handle.join();
            }
            py.detach(|| std::thread::sleep(Duration::from_millis(50)));
            if let Err(e) = py.check_signals() {
                callbacks.fail(e);
            }
        }
    });
    let outcome = match outcome {
        Ok(result) => result,
        Err(_) => return Err(PyRuntimeError::new_err("internal error in pds_nmpc: the experiment panicked")),
    };
    let horizon = |method: &str| {
        method.parse::<Method>().ok().map(|m| (spec.settings.horizon(m), spec.settings.leaf(m)))
    };
    let outcome = outcome.map_err(|e| experiment_error(py, &callbacks, e, horizon))?;
    if let Some(e) = callbacks.take_failure() {
        return Err(e);
    }
    let json = serde_json::json!({
        "table": outcome.table,
        "markdown": outcome.table.to_markdown(),
        "meta": outcome.meta,
        "records": outcome.records,
    });
    Ok(json.to_string())
}

/// Runs the closed-loop Monte-Carlo experiment on a Python system; returns the outcome as JSON
/// (`table`, `markdown`, `meta`, `records`).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (system, begin, step, record, schema, max_steps, name, planners, settings_json,
    particles, runs, seed, threads, out, resume, progress, record_runs, max_expansions, deadline_ms, view_json, plots,
    overwrite, code_json))]
pub fn _experiment(
    py: Python<'_>,
    system: &NativeSystem,
    begin: Py<PyAny>,
    step: Py<PyAny>,
    record: Py<PyAny>,
    schema: (String, String, String, String, String, String, usize, usize, Option<usize>),
    max_steps: usize,
    name: String,
    planners: Vec<String>,
    settings_json: &str,
    particles: usize,
    runs: u64,
    seed: u64,
    threads: usize,
    out: Option<PathBuf>,
    resume: bool,
    progress: bool,
    record_runs: Option<String>,
    max_expansions: Option<u64>,
    deadline_ms: Option<f64>,
    view_json: Option<String>,
    plots: bool,
    overwrite: bool,
    code_json: &str,
) -> PyResult<String> {
    let inputs = system.callbacks.input_values.len();
    let code: serde_json::Value = serde_json::from_str(code_json)
        .map_err(|e| PyRuntimeError::new_err(format!("internal error in pds_nmpc: code digests: {e}")))?;
    let view = view_json
        .map(|v| serde_json::from_str::<MapView>(&v).map_err(|e| value_error(format!("view: {e}"))))
        .transpose()?;
    let mut methods = Vec::new();
    for p in &planners {
        let (m, _) = planner_settings(p, "{}", inputs)?;
        methods.push(m);
    }
    let settings = method_settings(settings_json, inputs)?;
    let (
        system_name,
        progress_key,
        progress_label,
        progress_unit,
        failure_key,
        failure_label,
        px,
        py_index,
        heading,
    ) = schema;
    let schema = RecordSchema {
        system: system_name,
        progress: Measure::new(&progress_key, &progress_label, &progress_unit),
        failure: Measure::new(&failure_key, &failure_label, ""),
        position: [px, py_index],
        heading,
    };
    let recorded = record_runs
        .map(|r| r.parse().map_err(|e: String| value_error(format!("record_runs: {e}"))))
        .transpose()?;
    let options = ExperimentOptions {
        runs,
        seed,
        threads,
        shard: None,
        out,
        resume,
        overwrite,
        record: recorded,
        plots,
        progress: if progress { ProgressMode::Lines } else { ProgressMode::Quiet },
        max_expansions,
        deadline_ms,
        // A failed callback or Ctrl-C (recorded as a failure) stops the experiment at the next
        // run or decision.
        cancel: {
            let callbacks = system.callbacks.clone();
            CancelHook::new(move || callbacks.failed())
        },
        // Each worker attaches to the interpreter once for its life and detaches around its
        // work, so a callback re-attaches its existing thread state (about 2 us) instead of
        // creating one (about 50 us measured).
        worker: WorkerWrapper::new(|work| Python::attach(|py| py.detach(work))),
        // The comparison adds the standard outputs (plots, replay pages).
        outputs: Default::default(),
    };
    let hooks = Hooks { begin, step, record, schema, max_steps, view };
    let spec = ExperimentSpec { planners: methods, settings, particles, name, options, code };
    with_dim!(system.callbacks.dim, D => run_experiment::<D>(py, system, hooks, spec))
}

/// Registers the classes and functions of this module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeSystem>()?;
    m.add_class::<NativeController>()?;
    m.add_function(wrap_pyfunction!(_experiment, m)?)?;
    m.add("MAX_STATE_DIM", MAX_STATE_DIM)?;
    m.add("CALLBACKS", crate::pysystem::CALLBACKS.to_vec())?;
    Ok(())
}

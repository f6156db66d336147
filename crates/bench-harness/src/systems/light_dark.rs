//! Light Dark (Sunberg & Kochenderfer, ICAPS 2018), the POMDP benchmark of the POMCPOW paper,
//! as a [`System`]: an integer position on a line, unknown at the start, measured with noise
//! that is small only near a light; the episode ends when the agent stops, with a reward if it
//! stops at 0 and a penalty elsewhere. Its scenario file ([`LightDarkScenario`]), model
//! ([`Walk`]), sensor ([`Light`]), value ([`Reward`]) and the system itself ([`LightDark`]).
//!
//! The state is `(position, done)`: `done` is 1 once the agent has stopped (an absorbing state
//! whose every later value is 0), else 0. An input is a move; the input 0 stops. There is no
//! process noise. The order is the POMDP's: act first, then measure the new position
//! ([`System::measures_start`] is `false`), so the first decision is made from the uniform
//! initial belief alone.
//!
//! ```text
//! s' = clamp(s + u, -radius, radius)           u != 0
//! done' = 1                                    u == 0 (s' = s)
//! z = s + sigma(s) v,  v ~ N(0, 1),  sigma(s) = noise_slope |s - light| + noise_floor
//! r_k = discount^k * (correct if s = 0 else incorrect)     u == 0
//!     = discount^k * step                                  u != 0
//! ```
//!
//! # Scenario files
//! Every key is optional: a missing key takes the published problem's value
//! ([`LightDarkScenario::default`]). Unknown keys are errors.
//!
//! ```toml
//! system = "light-dark"              # read by pds-bench, not by this module
//! name = "light-dark"
//! description = "free text"
//! inputs = [-10, -1, 0, 1, 10]       # integer moves; 0 (required) stops the episode
//!
//! [light]                            # sigma(s) = noise_slope |s - position| + noise_floor
//! position = 10.0
//! noise_slope = 1.0
//! noise_floor = 0.0001
//!
//! [world]
//! radius = 60                        # positions -radius..=radius, moves clamped there
//!
//! [reward]
//! correct = 100.0                    # stopping at 0
//! incorrect = -100.0                 # stopping anywhere else
//! step = -1.0                        # every move (<= 0)
//! discount = 0.95                    # per step, in (0, 1]
//!
//! [start]                            # uniform over the integers low..=high: the truth's
//! low = -30                          # start and the estimators' initial belief
//! high = 30
//!
//! [run]
//! max_steps = 100
//! particles = 10000                  # particle-filter size (the published runs)
//! ```
//!
//! A run's record: the discounted return (`discounted_return`, the progress measure), whether
//! it stopped away from 0 (`stopped_wrong`, the failure measure), how it ended (`stopped`:
//! `"zero"`, `"elsewhere"` or `"never"`) and where it stopped (`stopped_at`); its stop reason
//! is `stopped` or `max_steps`.

use std::path::{Path, PathBuf};

use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, DiracMixture, InitialBelief, MeasurementModel, MeasurementNoise,
};
use nmpc_tree::{Matrix, Problem, ValueFunction, Vector};
use serde::{Deserialize, Serialize};

use crate::error::{HarnessError, Result};
use crate::system::{Measure, RecordSchema, StepOutcome, System, Trajectory};
use crate::systems::unicycle::{KeyProblem, at_most, count, finite, problem, sign};

/// Light Dark's limits on the values and sizes of a scenario, checked before anything of that
/// size is allocated.
pub mod limits {
    /// Largest `world.radius` (the start set has at most `2 radius + 1` states).
    pub const MAX_RADIUS: i64 = 100_000;
    /// Largest absolute light position, noise slope or noise floor.
    pub const MAX_NOISE_PARAMETER: f64 = 1e6;
    /// Largest absolute reward.
    pub const MAX_REWARD: f64 = 1e9;
    /// Most inputs.
    pub const MAX_INPUTS: usize = 64;
    /// Most steps of a run.
    pub const MAX_STEPS: usize = 100_000;
    /// Most particles of the particle filter.
    pub const MAX_PARTICLES: usize = 1_000_000;
}

/// A state with `done` at least this is terminal (`done` is 0 or 1).
const DONE: f64 = 0.5;
/// An input within this of 0 stops; a position within it of 0 is the goal (the inputs and
/// positions are integers, a mixture reduction's Diracs need not be).
const ZERO: f64 = 0.5;

fn is_done(x: &Vector<2>) -> bool {
    x[1] >= DONE
}

fn is_stop(u: f64) -> bool {
    u.abs() < ZERO
}

/// The walk: `(s, done) -> (clamp(s + u, -radius, radius), 0)` for a move `u != 0`,
/// `(s, 1)` for the stop `u = 0`; a stopped state stays where it is.
///
/// ```
/// use bench_harness::systems::light_dark::Walk;
/// use estimators::{DeterministicTransition, Vector};
/// let walk = Walk { radius: 60.0 };
/// assert_eq!(walk.apply(&Vector::<2>::new(55.0, 0.0), &10.0), Vector::<2>::new(60.0, 0.0));
/// assert_eq!(walk.apply(&Vector::<2>::new(3.0, 0.0), &0.0), Vector::<2>::new(3.0, 1.0));
/// assert_eq!(walk.apply(&Vector::<2>::new(3.0, 1.0), &-1.0), Vector::<2>::new(3.0, 1.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walk {
    /// Positions stay in `-radius..=radius`.
    pub radius: f64,
}

impl DeterministicTransition<2> for Walk {
    type Input = f64;
    fn apply(&self, x: &Vector<2>, u: &f64) -> Vector<2> {
        if is_done(x) {
            *x
        } else if is_stop(*u) {
            Vector::<2>::new(x[0], 1.0)
        } else {
            Vector::<2>::new((x[0] + u).clamp(-self.radius, self.radius), 0.0)
        }
    }
}

/// The position, with noise `sigma(s) = slope |s - position| + floor` that depends on the
/// state ([`MeasurementModel::noise_at`]); its state-free [`noise`](MeasurementModel::noise)
/// is the floor.
///
/// ```
/// use bench_harness::systems::light_dark::Light;
/// let light = Light { position: 10.0, slope: 1.0, floor: 1e-4 };
/// assert_eq!(light.sigma(10.0), 1e-4);
/// assert!((light.sigma(-20.0) - 30.0001).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Where the light is (the noise is smallest there).
    pub position: f64,
    /// Growth of the standard deviation per unit of distance from the light.
    pub slope: f64,
    /// Standard deviation at the light (> 0).
    pub floor: f64,
}

impl Light {
    /// The measurement's standard deviation at position `s`.
    pub fn sigma(&self, s: f64) -> f64 {
        self.slope * (s - self.position).abs() + self.floor
    }
}

impl MeasurementModel<2> for Light {
    fn measurement_dim(&self) -> usize {
        1
    }
    fn measure_into(&self, x: &Vector<2>, out: &mut DVector<f64>) {
        out[0] = x[0];
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_element(1, self.floor))
    }
    fn noise_depends_on_state(&self) -> bool {
        true
    }
    fn noise_at(&self, x: &Vector<2>) -> MeasurementNoise {
        MeasurementNoise::from_std_devs(DVector::from_element(1, self.sigma(x[0])))
    }
}

/// The file's `[reward]` table, and the value function: the discounted reward of a step, 0 in
/// a stopped state.
///
/// ```
/// use bench_harness::systems::light_dark::Reward;
/// use nmpc_tree::{ValueFunction, Vector};
/// let r = Reward::default();
/// let at = |s: f64| Vector::<2>::new(s, 0.0);
/// let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
/// assert!(close(r.stage_value(0, &at(0.0), &0.0), 100.0)); // stop at 0
/// assert!(close(r.stage_value(1, &at(3.0), &0.0), -95.0)); // stop elsewhere, one step later
/// assert!(close(r.stage_value(2, &at(3.0), &10.0), -0.9025)); // a move
/// assert_eq!(r.stage_value(0, &Vector::<2>::new(0.0, 1.0), &0.0), 0.0); // stopped already
/// assert!(r.value_to_go_upper_bound(1, 4).is_some_and(|b| close(b, 95.0)));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Reward {
    /// Reward of stopping at 0.
    pub correct: f64,
    /// Reward of stopping anywhere else.
    pub incorrect: f64,
    /// Reward of every move (<= 0: a cost).
    pub step: f64,
    /// Discount per step, in (0, 1].
    pub discount: f64,
}

impl Default for Reward {
    fn default() -> Self {
        Reward { correct: 100.0, incorrect: -100.0, step: -1.0, discount: 0.95 }
    }
}

impl Reward {
    /// `discount^k`.
    pub fn discount_at(&self, k: usize) -> f64 {
        self.discount.powi(i32::try_from(k).unwrap_or(i32::MAX))
    }

    /// The undiscounted reward of input `u` in state `x`.
    pub fn reward(&self, x: &Vector<2>, u: f64) -> f64 {
        if is_done(x) {
            0.0
        } else if is_stop(u) {
            if x[0].abs() < ZERO { self.correct } else { self.incorrect }
        } else {
            self.step
        }
    }

    /// The better stop, or 0 (never stopping costs, `step <= 0`).
    fn best_stop(&self) -> f64 {
        self.correct.max(self.incorrect).max(0.0)
    }

    /// The largest reward of a step (0 included: a stopped state's).
    fn best(&self) -> f64 {
        self.correct.max(self.incorrect).max(self.step).max(0.0)
    }
}

impl ValueFunction<2> for Reward {
    type Input = f64;
    fn stage_value(&self, step: usize, x: &Vector<2>, u: &f64) -> f64 {
        self.discount_at(step) * self.reward(x, *u)
    }
    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.discount_at(step) * self.best()
    }
    fn terminal_value(&self, _: &Vector<2>) -> f64 {
        0.0
    }
    fn terminal_upper_bound(&self) -> f64 {
        0.0
    }
    /// The stop's reward is collected once: from depth `d` at most the better stop,
    /// discounted by `d` (the moves before it cost, `step <= 0`).
    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        (depth < horizon && self.step <= 0.0).then(|| self.discount_at(depth) * self.best_stop())
    }
    fn may_terminate(&self) -> bool {
        true
    }
    fn is_terminal(&self, x: &Vector<2>) -> bool {
        is_done(x)
    }
}

/// The value of the *fully observed* problem (the position known): for every position, the
/// best discounted return from there, `max` over plans of `step S(n) + discount^n R`, `n` moves
/// then a stop worth `R` (`correct` at 0, `incorrect` elsewhere), or moving forever
/// (`step / (1 - discount)`), with `S(n) = sum_{k<n} discount^k`. Since the moves are
/// deterministic and cost the same, the best plan stops at 0 after the fewest moves there
/// (a breadth-first search over the clamped moves), stops at once elsewhere (or after one move
/// from 0), or never stops: each return is monotone in `n`, so the best is at its fewest moves
/// or in the limit. It is POMCPOW.jl's `FOValue` of value iteration, the leaf estimate of the
/// POMCPOW paper's Light Dark runs (`rollout = "value"`), and an upper bound on the value of
/// any belief at that position.
///
/// ```
/// use bench_harness::systems::light_dark::{FullyObserved, Reward};
/// let v = FullyObserved::new(&[-10, -1, 0, 1, 10], 60, &Reward::default());
/// let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
/// assert!(close(v.value(0.0), 100.0));
/// assert!(close(v.value(10.0), -1.0 + 0.95 * 100.0)); // one move, then stop
/// assert!(close(v.value(-9.0), -1.0 - 0.95 + 0.95f64.powi(2) * 100.0)); // +10, -1, then stop
/// assert_eq!(v.moves_to_zero(25.0), Some(7)); // -10, -10, then five -1
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FullyObserved {
    radius: i64,
    /// Fewest moves from position `s` to 0, at `s + radius`.
    moves: Vec<Option<u32>>,
    /// The value at position `s`, at `s + radius`.
    values: Vec<f64>,
}

impl FullyObserved {
    /// The values of positions `-radius..=radius` (`radius >= 1`) with the moves among `inputs`
    /// (0, the stop, is left out) and the rewards of `reward` (`step <= 0`, discount in
    /// `(0, 1]`, as a validated scenario has them).
    pub fn new(inputs: &[i64], radius: i64, reward: &Reward) -> FullyObserved {
        let radius = radius.max(1);
        let size = usize::try_from(2 * radius + 1).unwrap_or(1);
        let index = |s: i64| usize::try_from(s + radius).ok();
        let moves_set: Vec<i64> = inputs.iter().copied().filter(|&u| u != 0).collect();
        // Breadth-first from 0 along the moves reversed: `s` reaches `t` with `u` when
        // `clamp(s + u) == t`, i.e. `s = t - u`, or any `s >= radius - u` for `t = radius`
        // (and the mirror for `-radius`).
        let mut moves = vec![None; size];
        let mut queue = std::collections::VecDeque::new();
        if let Some(i) = index(0) {
            moves[i] = Some(0u32);
            queue.push_back(0i64);
        }
        while let Some(t) = queue.pop_front() {
            let n = index(t).and_then(|i| moves[i]).unwrap_or(0) + 1;
            let reach =
                |s: i64, moves: &mut Vec<Option<u32>>, queue: &mut std::collections::VecDeque<i64>| {
                    if let Some(i) = index(s).filter(|_| s.abs() <= radius)
                        && moves[i].is_none()
                    {
                        moves[i] = Some(n);
                        queue.push_back(s);
                    }
                };
            for &u in &moves_set {
                let s = t - u;
                if s.abs() <= radius && (s + u).clamp(-radius, radius) == t {
                    reach(s, &mut moves, &mut queue);
                }
                if t == radius && u > 0 {
                    for s in (radius - u).max(-radius)..=radius {
                        reach(s, &mut moves, &mut queue);
                    }
                }
                if t == -radius && u < 0 {
                    for s in -radius..=(-radius - u).min(radius) {
                        reach(s, &mut moves, &mut queue);
                    }
                }
            }
        }
        let g = reward.discount;
        let sum = |n: u32| if g >= 1.0 { f64::from(n) } else { (1.0 - g.powf(f64::from(n))) / (1.0 - g) };
        let plan = |n: u32, stop: f64| reward.step * sum(n) + g.powf(f64::from(n)) * stop;
        let never = never_stopping(reward, !moves_set.is_empty());
        let values = (-radius..=radius)
            .zip(&moves)
            .map(|(s, n0)| {
                let at_zero = n0.map_or(f64::NEG_INFINITY, |n| plan(n, reward.correct));
                let elsewhere = if s != 0 {
                    plan(0, reward.incorrect)
                } else if moves_set.is_empty() {
                    f64::NEG_INFINITY
                } else {
                    plan(1, reward.incorrect)
                };
                never.max(at_zero).max(elsewhere)
            })
            .collect();
        FullyObserved { radius, moves, values }
    }

    fn index(&self, s: f64) -> usize {
        let s = (s.round() as i64).clamp(-self.radius, self.radius);
        usize::try_from(s + self.radius).unwrap_or(0)
    }

    /// The value at position `s` (rounded to the nearest position, clamped into the world),
    /// not yet stopped.
    pub fn value(&self, s: f64) -> f64 {
        self.values.get(self.index(s)).copied().unwrap_or(f64::NEG_INFINITY)
    }

    /// The fewest moves from position `s` (rounded, clamped) to 0, `None` if 0 cannot be
    /// reached.
    pub fn moves_to_zero(&self, s: f64) -> Option<u32> {
        self.moves.get(self.index(s)).copied().flatten()
    }
}

/// The value of moving forever: `step / (1 - discount)`; 0 without discount and cost (`step
/// <= 0`), minus infinity without discount or without moves.
fn never_stopping(reward: &Reward, moves: bool) -> f64 {
    if !moves {
        f64::NEG_INFINITY
    } else if reward.discount < 1.0 {
        reward.step / (1.0 - reward.discount)
    } else if reward.step >= 0.0 {
        0.0
    } else {
        f64::NEG_INFINITY
    }
}

/// Light Dark's belief estimate ([`ValueFunction::belief_value_to_go_estimate`], the leaf of
/// `leaf = "belief"`): the value of the best of three simple policies that act on the belief
/// as it is, each evaluated on its Diracs `(x_i, w_i)`:
///
/// - *never stop*: `step / (1 - discount)`;
/// - *commit*: walk the displacement that takes one of the Diracs to 0 with the fewest moves
///   (counted as if there were no walls; every Dirac walked alike, with the walls), then stop:
///   `step S(n) + discount^n sum_i w_i R(y_i)`, `R` being `correct` at 0 and `incorrect`
///   elsewhere, the best over the Diracs (and stopping at once);
/// - *look, then act*: walk the belief's mean to the light (`n` moves, counted alike), measure
///   there, and go on with the position known where the measurement tells it:
///   `step S(n) + discount^n sum_i w_i (p_i V(y_i) + (1 - p_i) step / (1 - discount))`, with
///   `V` the fully observed value and `p_i = erf(1 / (2 sqrt 2 sigma(y_i)))` the chance that
///   the measurement at `y_i` is within half a position of it (the rest is charged as never
///   stopping).
///
/// `S(n) = sum_{k<n} discount^k`. The first two are values of policies (so at most the
/// belief's best value), the third a pessimistic stand-in for one. All three are at most the
/// mean of the Diracs' fully observed values (the `estimate` leaf), and a known position two long
/// moves or more from the walls is worth its fully observed value; unlike that leaf,
/// this one charges for what the belief does not know: an uncertain belief near 0 is worth
/// little until it has been to the light, however far away the light is.
///
/// The commit does not plan to localise against a wall (a push into it collapses the Diracs
/// near it), which the fully observed value does near the walls: with that plan among the
/// commits and the look charged as above, the planner prefers the sure walk to the wall over
/// the light in the 60-radius world and scores 8 points less (docs/benchmarks.md).
///
/// ```
/// use bench_harness::systems::light_dark::{FullyObserved, Light, Reward, SimplePolicies};
/// let reward = Reward::default();
/// let light = Light { position: 10.0, slope: 1.0, floor: 1e-4 };
/// let v = FullyObserved::new(&[-10, -1, 0, 1, 10], 60, &reward);
/// let p = SimplePolicies::new(&[-10, -1, 0, 1, 10], 60, light, reward);
/// // Known to be at 3: walk -1 three times and stop, what the fully observed value says.
/// assert!((p.value(&[3.0], &[1.0], &v) - v.value(3.0)).abs() < 1e-12);
/// // Equally likely at -20 or 20: worth much less than the mean of the two known values.
/// let spread = p.value(&[-20.0, 20.0], &[0.5, 0.5], &v);
/// assert!(spread < 0.5 * (v.value(-20.0) + v.value(20.0)) - 10.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SimplePolicies {
    radius: f64,
    /// The fewest moves for each displacement `d` in `-2 radius..=2 radius` (walls ignored),
    /// at `d + 2 radius`; `None` where no sequence of moves reaches it.
    sequences: Vec<Option<Vec<f64>>>,
    light: Light,
    reward: Reward,
    never: f64,
}

impl SimplePolicies {
    /// The policies for the moves among `inputs` (0 stops) in a world of `radius`.
    pub fn new(inputs: &[i64], radius: i64, light: Light, reward: Reward) -> SimplePolicies {
        let radius = radius.max(1);
        let span = 2 * radius;
        let size = usize::try_from(2 * span + 1).unwrap_or(1);
        let index = |d: i64| usize::try_from(d + span).ok().filter(|&i| i < size);
        let moves: Vec<i64> = inputs.iter().copied().filter(|&u| u != 0).collect();
        // Breadth-first over displacements from 0; `parent[i]`: the displacement before the
        // last move, and that move.
        let mut parent: Vec<Option<(i64, i64)>> = vec![None; size];
        let mut seen = vec![false; size];
        let mut queue = std::collections::VecDeque::new();
        if let Some(i) = index(0) {
            seen[i] = true;
            queue.push_back(0i64);
        }
        while let Some(d) = queue.pop_front() {
            for &u in &moves {
                if let Some(i) = index(d + u)
                    && !seen[i]
                {
                    seen[i] = true;
                    parent[i] = Some((d, u));
                    queue.push_back(d + u);
                }
            }
        }
        let sequences = (-span..=span)
            .map(|d| {
                if !index(d).is_some_and(|i| seen[i]) {
                    return None;
                }
                let mut at = d;
                let mut sequence = Vec::new();
                while let Some((before, u)) = index(at).and_then(|i| parent[i]) {
                    sequence.push(u as f64);
                    at = before;
                }
                sequence.reverse();
                Some(sequence)
            })
            .collect();
        let never = never_stopping(&reward, !moves.is_empty());
        SimplePolicies { radius: radius as f64, sequences, light, reward, never }
    }

    fn sequence(&self, d: f64) -> Option<&[f64]> {
        let span = 2.0 * self.radius;
        let i = usize::try_from((d.round().clamp(-span, span) + span) as i64).ok()?;
        self.sequences.get(i)?.as_deref()
    }

    /// `step S(n)` and `discount^n` of `n` moves.
    fn moves_cost(&self, n: usize) -> (f64, f64) {
        let g = self.reward.discount;
        let gn = self.reward.discount_at(n);
        let sum = if g >= 1.0 { n as f64 } else { (1.0 - gn) / (1.0 - g) };
        (self.reward.step * sum, gn)
    }

    fn walk(&self, x: f64, sequence: &[f64]) -> f64 {
        sequence.iter().fold(x, |s, u| (s + u).clamp(-self.radius, self.radius))
    }

    /// The estimate (undiscounted, from the belief's own time) of the belief `xs` (positions)
    /// with weights `weights` (summing to 1); `v` is the fully observed problem's value.
    pub fn value(&self, xs: &[f64], weights: &[f64], v: &FullyObserved) -> f64 {
        let r = &self.reward;
        let stop = |y: f64| if y.abs() < ZERO { r.correct } else { r.incorrect };
        let commit = |sequence: &[f64]| {
            let (cost, gn) = self.moves_cost(sequence.len());
            cost + gn * xs.iter().zip(weights).map(|(x, w)| w * stop(self.walk(*x, sequence))).sum::<f64>()
        };
        let mut best = self.never.max(commit(&[]));
        let mut tried: Vec<f64> = Vec::with_capacity(xs.len());
        for x in xs {
            let s = x.round();
            if tried.contains(&s) {
                continue;
            }
            tried.push(s);
            if let Some(sequence) = self.sequence(-s) {
                best = best.max(commit(sequence));
            }
        }
        let mean: f64 = xs.iter().zip(weights).map(|(x, w)| w * x).sum();
        if let Some(walk) = self.sequence(self.light.position - mean) {
            let (cost, gn) = self.moves_cost(walk.len());
            let after: f64 = xs
                .iter()
                .zip(weights)
                .map(|(x, w)| {
                    let y = self.walk(*x, walk);
                    let p = libm::erf(0.5 / (std::f64::consts::SQRT_2 * self.light.sigma(y)));
                    let unknown = if p < 1.0 { (1.0 - p) * self.never } else { 0.0 };
                    w * (p * v.value(y) + unknown)
                })
                .sum();
            best = best.max(cost + gn * after);
        }
        best
    }
}

/// Light Dark's value function as its planners see it: the [`Reward`], and as the
/// value-to-go estimate ([`ValueFunction::value_to_go_estimate`]) the fully observed problem's
/// value discounted to the depth, `discount^d V(s)` (0 once stopped).
#[derive(Debug, Clone, Copy)]
pub struct LightDarkValue<'a> {
    /// The rewards.
    pub reward: Reward,
    /// The fully observed problem's values.
    pub fully_observed: &'a FullyObserved,
    /// The belief estimate (`leaf = "belief"`).
    pub simple_policies: &'a SimplePolicies,
}

impl ValueFunction<2> for LightDarkValue<'_> {
    type Input = f64;
    fn stage_value(&self, step: usize, x: &Vector<2>, u: &f64) -> f64 {
        self.reward.stage_value(step, x, u)
    }
    fn stage_upper_bound(&self, step: usize) -> f64 {
        self.reward.stage_upper_bound(step)
    }
    fn terminal_value(&self, x: &Vector<2>) -> f64 {
        self.reward.terminal_value(x)
    }
    fn terminal_upper_bound(&self) -> f64 {
        self.reward.terminal_upper_bound()
    }
    fn value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        self.reward.value_to_go_upper_bound(depth, horizon)
    }
    /// As [`value_to_go_upper_bound`](Self::value_to_go_upper_bound): the fully observed
    /// value is at most the better stop, and at the horizon it is discounted further.
    fn estimated_value_to_go_upper_bound(&self, depth: usize, horizon: usize) -> Option<f64> {
        (depth <= horizon && self.reward.step <= 0.0)
            .then(|| self.reward.discount_at(depth) * self.reward.best_stop())
    }
    fn value_to_go_estimate(&self, depth: usize, x: &Vector<2>) -> Option<f64> {
        Some(if is_done(x) { 0.0 } else { self.reward.discount_at(depth) * self.fully_observed.value(x[0]) })
    }
    /// [`SimplePolicies::value`] of the positions, discounted to the depth.
    fn belief_value_to_go_estimate(&self, depth: usize, xs: &[Vector<2>], weights: &[f64]) -> Option<f64> {
        let positions: Vec<f64> = xs.iter().map(|x| x[0]).collect();
        Some(
            self.reward.discount_at(depth)
                * self.simple_policies.value(&positions, weights, self.fully_observed),
        )
    }
    fn may_terminate(&self) -> bool {
        true
    }
    fn is_terminal(&self, x: &Vector<2>) -> bool {
        is_done(x)
    }
}

/// The file's `[light]` table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightConfig {
    /// Where the light is.
    pub position: f64,
    /// Growth of the noise's standard deviation per unit of distance from the light (>= 0).
    pub noise_slope: f64,
    /// The noise's standard deviation at the light (> 0).
    pub noise_floor: f64,
}

impl Default for LightConfig {
    fn default() -> Self {
        LightConfig { position: 10.0, noise_slope: 1.0, noise_floor: 1e-4 }
    }
}

/// The file's `[world]` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// Positions are the integers `-radius..=radius` (>= 1).
    pub radius: i64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig { radius: 60 }
    }
}

/// The file's `[start]` table: the initial belief, uniform over the integers `low..=high`, from
/// which the true start is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartConfig {
    /// The smallest start.
    pub low: i64,
    /// The largest start.
    pub high: i64,
}

impl Default for StartConfig {
    fn default() -> Self {
        StartConfig { low: -30, high: 30 }
    }
}

/// The file's `[run]` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Steps of a run (it ends earlier when the agent stops).
    pub max_steps: usize,
    /// Particles of the particle filter.
    pub particles: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig { max_steps: 100, particles: 10_000 }
    }
}

/// A Light Dark scenario file (see the module documentation for the format); the defaults
/// are the published problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightDarkScenario {
    /// Name, used in titles.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The moves; 0 stops.
    pub inputs: Vec<i64>,
    /// The sensor.
    pub light: LightConfig,
    /// The positions.
    pub world: WorldConfig,
    /// The rewards and the discount.
    pub reward: Reward,
    /// The initial belief.
    pub start: StartConfig,
    /// Run length and filter size.
    pub run: RunConfig,
    /// Where the scenario came from (names it in errors).
    #[serde(skip, default = "in_memory")]
    pub source: PathBuf,
}

fn in_memory() -> PathBuf {
    PathBuf::from("<light-dark scenario>")
}

impl Default for LightDarkScenario {
    /// The published problem (Sunberg & Kochenderfer 2018).
    fn default() -> Self {
        LightDarkScenario {
            name: "light-dark".to_string(),
            description: DESCRIPTION.to_string(),
            inputs: vec![-10, -1, 0, 1, 10],
            light: LightConfig::default(),
            world: WorldConfig::default(),
            reward: Reward::default(),
            start: StartConfig::default(),
            run: RunConfig::default(),
            source: in_memory(),
        }
    }
}

/// The published problem's description.
const DESCRIPTION: &str = "Light Dark (Sunberg & Kochenderfer 2018): an unknown integer position, uniform over \
                           -30..=30, measured precisely only near the light at 10; stop at 0 for +100.";

impl LightDarkScenario {
    /// Checks every value: finite numbers within [`limits`], a radius of at least 1, a
    /// positive noise floor and a slope >= 0, distinct integer inputs containing 0 and moving at
    /// most `2 radius`, rewards with a step cost <= 0 and a discount in (0, 1], a start range
    /// `low <= high` inside the world, and at least one step and one particle.
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] naming [`source`](Self::source) and the key
    /// (`light.noise_floor`, `inputs[2]`, ...).
    pub fn validate(&self) -> Result<()> {
        self.check()
            .map_err(|(key, problem)| HarnessError::input(&self.source, format!("field `{key}`: {problem}")))
    }

    fn check(&self) -> std::result::Result<(), KeyProblem> {
        use limits::{MAX_NOISE_PARAMETER, MAX_RADIUS, MAX_REWARD};
        let l = &self.light;
        finite("light.position", l.position, MAX_NOISE_PARAMETER)?;
        finite("light.noise_slope", l.noise_slope, MAX_NOISE_PARAMETER)?;
        sign("light.noise_slope", l.noise_slope >= 0.0, l.noise_slope, ">= 0")?;
        finite("light.noise_floor", l.noise_floor, MAX_NOISE_PARAMETER)?;
        sign("light.noise_floor", l.noise_floor > 0.0, l.noise_floor, "positive")?;

        let r = self.world.radius;
        if r < 1 {
            return Err(problem("world.radius", format!("must be at least 1, got {r}")));
        }
        if r > MAX_RADIUS {
            return Err(problem(
                "world.radius",
                format!("{r} is too large: at most {MAX_RADIUS} (positions)"),
            ));
        }

        if self.inputs.is_empty() {
            return Err(problem("inputs", "the input set is empty".to_string()));
        }
        at_most("inputs", self.inputs.len(), limits::MAX_INPUTS, "inputs")?;
        for (i, &u) in self.inputs.iter().enumerate() {
            if u.unsigned_abs() > 2 * r.unsigned_abs() {
                return Err(problem(
                    &format!("inputs[{i}]"),
                    format!("a move of {u} is longer than the world (at most 2 radius = {})", 2 * r),
                ));
            }
            if self.inputs[..i].contains(&u) {
                return Err(problem(&format!("inputs[{i}]"), format!("{u} is listed twice")));
            }
        }
        if !self.inputs.contains(&0) {
            return Err(problem("inputs", "must contain 0 (the input that stops the episode)".to_string()));
        }

        let w = &self.reward;
        for (key, v) in [
            ("reward.correct", w.correct),
            ("reward.incorrect", w.incorrect),
            ("reward.step", w.step),
            ("reward.discount", w.discount),
        ] {
            finite(key, v, MAX_REWARD)?;
        }
        sign("reward.step", w.step <= 0.0, w.step, "<= 0 (a move costs)")?;
        sign("reward.discount", w.discount > 0.0 && w.discount <= 1.0, w.discount, "in (0, 1]")?;

        let s = &self.start;
        for (key, v) in [("start.low", s.low), ("start.high", s.high)] {
            if v.abs() > r {
                return Err(problem(key, format!("{v} is outside the world -{r}..={r}")));
            }
        }
        if s.low > s.high {
            return Err(problem("start.high", format!("{} is below start.low = {}", s.high, s.low)));
        }

        count("run.max_steps", self.run.max_steps, limits::MAX_STEPS, "steps per run")?;
        count(
            "run.particles",
            self.run.particles,
            limits::MAX_PARTICLES,
            "particles of the particle filter",
        )?;
        Ok(())
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the scenario came from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// What `scenario check` prints below its first line (each line indented by two spaces and
    /// ending in a newline).
    ///
    /// ```
    /// let summary = bench_harness::systems::light_dark::LightDarkScenario::default().summary();
    /// assert!(summary.contains("  inputs [-10, -1, 0, 1, 10]; positions -60..=60; start uniform over -30..=30\n"), "{summary}");
    /// ```
    pub fn summary(&self) -> String {
        let mut out = String::new();
        if !self.description.is_empty() {
            out += &format!("  {}\n", self.description);
        }
        let r = self.world.radius;
        out += &format!(
            "  inputs {:?}; positions -{r}..={r}; start uniform over {}..={}\n",
            self.inputs, self.start.low, self.start.high
        );
        let (l, w) = (&self.light, &self.reward);
        out += &format!(
            "  light at {}: sigma = {} |s - {}| + {}; rewards {} / {} / {} per move, discount {}\n",
            l.position, l.noise_slope, l.position, l.noise_floor, w.correct, w.incorrect, w.step, w.discount
        );
        out += &format!("  max steps {}, particles {}\n", self.run.max_steps, self.run.particles);
        out
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stop {
    /// It did not stop within the steps of a run.
    #[default]
    Never,
    /// It stopped at 0.
    Zero,
    /// It stopped elsewhere.
    Elsewhere,
}

impl Stop {
    /// Its name in the records (`never`, `zero`, `elsewhere`).
    pub fn name(self) -> &'static str {
        match self {
            Stop::Never => "never",
            Stop::Zero => "zero",
            Stop::Elsewhere => "elsewhere",
        }
    }
}

/// A Light Dark run's figures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LightDarkRun {
    /// Steps taken (the stop included).
    pub steps: usize,
    /// The discounted return so far.
    pub discounted_return: f64,
    /// How it ended.
    pub stop: Stop,
    /// Where it stopped.
    pub stopped_at: Option<f64>,
}

/// Light Dark as a closed-loop experiment sees it: the truth (a uniform start, the light's
/// state-dependent noise, no process noise), what the planners plan with, and when a run ends
/// (the stop, or the scenario's `max_steps`).
#[derive(Debug, Clone)]
pub struct LightDark {
    scenario: LightDarkScenario,
    model: AdditiveNoise<Walk, 2>,
    sensor: Light,
    inputs: Vec<f64>,
    start: DiracMixture<2>,
    fully_observed: FullyObserved,
    simple_policies: SimplePolicies,
}

impl LightDark {
    /// The system of a scenario (validated again here, so a scenario built in code is checked
    /// too).
    ///
    /// # Errors
    /// [`HarnessError::InvalidInput`] naming the key, as [`LightDarkScenario::validate`].
    ///
    /// ```
    /// use bench_harness::system::{Problem, System};
    /// use bench_harness::systems::light_dark::{LightDark, LightDarkScenario};
    /// let ld = LightDark::new(&LightDarkScenario::default())?;
    /// assert_eq!((ld.inputs().len(), ld.max_steps(), ld.measures_start()), (5, 100, false));
    /// assert_eq!(ld.schema().progress.key, "discounted_return");
    ///
    /// let mut bad = LightDarkScenario::default();
    /// bad.inputs.retain(|&u| u != 0);
    /// assert!(LightDark::new(&bad).unwrap_err().to_string().contains("field `inputs`"));
    /// # Ok::<(), bench_harness::HarnessError>(())
    /// ```
    pub fn new(scenario: &LightDarkScenario) -> Result<LightDark> {
        scenario.validate()?;
        let invalid = |key: &str, e: &dyn std::fmt::Display| {
            HarnessError::input(&scenario.source, format!("field `{key}`: {e}"))
        };
        // Validated above, so the constructors accept these; should one refuse, its own reason
        // is reported.
        let model = AdditiveNoise::new(Walk { radius: scenario.world.radius as f64 }, Matrix::<2>::zeros())
            .map_err(|e| invalid("world", &e))?;
        let points =
            (scenario.start.low..=scenario.start.high).map(|s| Vector::<2>::new(s as f64, 0.0)).collect();
        let start = DiracMixture::uniform(points).map_err(|e| invalid("start", &e))?;
        let l = &scenario.light;
        let sensor = Light { position: l.position, slope: l.noise_slope, floor: l.noise_floor };
        Ok(LightDark {
            model,
            sensor,
            simple_policies: SimplePolicies::new(
                &scenario.inputs,
                scenario.world.radius,
                sensor,
                scenario.reward,
            ),
            inputs: scenario.inputs.iter().map(|&u| u as f64).collect(),
            start,
            fully_observed: FullyObserved::new(&scenario.inputs, scenario.world.radius, &scenario.reward),
            scenario: scenario.clone(),
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &LightDarkScenario {
        &self.scenario
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        &self.scenario.name
    }

    /// The particle-filter size.
    pub fn particles(&self) -> usize {
        self.scenario.run.particles
    }
}

impl Problem<2, 2> for LightDark {
    type Model = AdditiveNoise<Walk, 2>;
    type Sensor = Light;
    type Value<'a> = LightDarkValue<'a>;

    fn model(&self) -> &Self::Model {
        &self.model
    }
    fn sensor(&self) -> &Light {
        &self.sensor
    }
    fn inputs(&self) -> &[f64] {
        &self.inputs
    }
    fn value(&self) -> LightDarkValue<'_> {
        LightDarkValue {
            reward: self.scenario.reward,
            fully_observed: &self.fully_observed,
            simple_policies: &self.simple_policies,
        }
    }
    /// Uniform over the start's integers (not stopped).
    fn initial_belief(&self) -> InitialBelief<2> {
        InitialBelief::particles(self.start.clone())
    }
}

/// The truth's start and noise are the defaults: a draw of the uniform initial belief, the
/// model's (zero) process noise, one normal per step scaled by the light's `sigma` at the true
/// position.
impl System<2, 2> for LightDark {
    type Run = LightDarkRun;

    fn max_steps(&self) -> usize {
        self.scenario.run.max_steps
    }
    /// The POMDP order: act, then measure the new position.
    fn measures_start(&self) -> bool {
        false
    }
    fn begin(&self, _: &Vector<2>) -> LightDarkRun {
        LightDarkRun::default()
    }
    /// The discounted reward accumulates; the stop ends the run (a failure away from 0).
    fn step(&self, run: &mut LightDarkRun, x: &Vector<2>, input: &f64, next: &Vector<2>) -> StepOutcome<2> {
        run.discounted_return += self.scenario.reward.stage_value(run.steps, x, input);
        run.steps += 1;
        if is_done(next) {
            let zero = x[0].abs() < ZERO;
            run.stop = if zero { Stop::Zero } else { Stop::Elsewhere };
            run.stopped_at = Some(x[0]);
            return StepOutcome::End { reason: "stopped", failed: !zero, state: *next };
        }
        StepOutcome::Continue
    }

    /// Progress `discounted_return`, failure `stopped_wrong`; the "pose" is `(position, done)`.
    fn schema(&self) -> RecordSchema {
        RecordSchema {
            system: "light-dark".to_string(),
            progress: Measure::new("discounted_return", "discounted return", ""),
            failure: Measure::new("stopped_wrong", "wrong stops", ""),
            position: [0, 1],
            heading: None,
        }
    }

    /// `discounted_return`, `stopped_wrong`, `stopped` (`zero`, `elsewhere`, `never`) and
    /// `stopped_at` (the position, or null).
    fn record_fields(
        &self,
        run: &LightDarkRun,
        _: &Trajectory<2>,
    ) -> serde_json::Map<String, serde_json::Value> {
        use serde_json::json;
        [
            ("discounted_return", json!(run.discounted_return)),
            ("stopped_wrong", json!(run.stop == Stop::Elsewhere)),
            ("stopped", json!(run.stop.name())),
            ("stopped_at", json!(run.stopped_at)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// The move.
    fn input_coordinates(&self, input: &f64) -> Vec<f64> {
        vec![*input]
    }

    fn input_axes(&self) -> Vec<Measure> {
        vec![Measure::new("move", "move", "")]
    }
}

#[cfg(test)]
mod tests {
    // Positions are integers and rewards sums of exact constants: exact comparisons.
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::float_cmp)]
    use super::*;
    use estimators::TransitionModel as _;
    use rand::SeedableRng;

    const HARNESS_KEYS: &[&str] = &["system", "controllers", "expect"];

    fn parse(text: &str) -> Result<LightDarkScenario> {
        LightDarkScenario::from_toml_str(text, Path::new("ld.toml"), HARNESS_KEYS)
    }

    fn at(s: f64) -> Vector<2> {
        Vector::<2>::new(s, 0.0)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + b.abs())
    }

    #[test]
    fn the_shipped_file_is_the_default_scenario() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/light-dark.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let parsed = LightDarkScenario::from_toml_str(&text, &path, HARNESS_KEYS).unwrap();
        assert_eq!(parsed, LightDarkScenario { source: path.clone(), ..LightDarkScenario::default() });
        assert_eq!(parsed.source(), path.as_path());
        // The published problem.
        let d = LightDarkScenario::default();
        assert_eq!(d.inputs, [-10, -1, 0, 1, 10]);
        assert_eq!((d.world.radius, d.start.low, d.start.high, d.run.max_steps), (60, -30, 30, 100));
        assert_eq!(d.reward, Reward { correct: 100.0, incorrect: -100.0, step: -1.0, discount: 0.95 });
        assert_eq!(d.light, LightConfig { position: 10.0, noise_slope: 1.0, noise_floor: 1e-4 });
    }

    /// Value iteration on the fully observed problem: `V(s) = max(R(s), max_u step + discount
    /// V(clamp(s + u)))`, from the value of never stopping (or of stopping at once).
    fn value_iteration(inputs: &[i64], radius: i64, r: &Reward) -> Vec<f64> {
        let stop = |s: i64| if s == 0 { r.correct } else { r.incorrect };
        let moves: Vec<i64> = inputs.iter().copied().filter(|&u| u != 0).collect();
        let never = if r.discount < 1.0 { r.step / (1.0 - r.discount) } else { f64::NEG_INFINITY };
        let never = if r.discount == 1.0 && r.step == 0.0 { 0.0 } else { never };
        let mut v: Vec<f64> = (-radius..=radius).map(|s| stop(s).max(never)).collect();
        for _ in 0..20_000 {
            let next: Vec<f64> = (-radius..=radius)
                .map(|s| {
                    moves.iter().fold(stop(s), |best, &u| {
                        let t = (s + u).clamp(-radius, radius);
                        best.max(r.step + r.discount * v[(t + radius) as usize])
                    })
                })
                .collect();
            if next == v {
                break;
            }
            v = next;
        }
        v
    }

    /// The belief estimate: a known position is worth its fully observed value; any belief at
    /// most the mean of its Diracs' fully observed values (what knowing the position gives) and
    /// at least never stopping; two beliefs summed by hand.
    #[test]
    fn the_simple_policies_are_bounded_by_knowing_and_summed_by_hand() {
        use rand::RngExt as _;
        let r = Reward::default();
        let moves = [-10, -1, 0, 1, 10];
        for (radius, light) in [(60, 10.0), (30, -15.0), (60, 25.0)] {
            let light = Light { position: light, slope: 1.0, floor: 1e-4 };
            let v = FullyObserved::new(&moves, radius, &r);
            let p = SimplePolicies::new(&moves, radius, light, r);
            for s in -radius..=radius {
                let known = p.value(&[s as f64], &[1.0], &v);
                let fo = v.value(s as f64);
                assert!(known <= fo + 1e-9, "radius {radius}, at {s}: {known} vs {fo}");
                if s.abs() <= radius - 20 {
                    assert!(close(known, fo), "radius {radius}, at {s}: {known} vs {fo}");
                }
            }
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(radius as u64);
            for _ in 0..500 {
                let n = rng.random_range(1..8usize);
                let xs: Vec<f64> = (0..n).map(|_| rng.random_range(-radius..=radius) as f64).collect();
                let raw: Vec<f64> = (0..n).map(|_| rng.random_range(0.01..1.0)).collect();
                let total: f64 = raw.iter().sum();
                let ws: Vec<f64> = raw.iter().map(|w| w / total).collect();
                let e = p.value(&xs, &ws, &v);
                let knowing: f64 = xs.iter().zip(&ws).map(|(x, w)| w * v.value(*x)).sum();
                assert!(e <= knowing + 1e-9 && e >= -20.0 - 1e-9, "{xs:?} {ws:?}: {e} vs {knowing}");
            }
        }
        let light = Light { position: 10.0, slope: 1.0, floor: 1e-4 };
        let v = FullyObserved::new(&moves, 60, &r);
        let p = SimplePolicies::new(&moves, 60, light, r);
        // Half at -20, half at 20, light at 10: never stopping is -20; committing to either Dirac
        // (two moves, then stop) is -1.95 + 0.95^2 (0.5 * 100 - 0.5 * 100) = -1.95; looking
        // walks the mean 0 to the light (+10, one move) to -10 and 30, where the noise is 20
        // wide: p = erf(0.5 / (20 sqrt 2)) each, then the fully observed values of -10 and 30.
        let q = libm::erf(0.5 / (std::f64::consts::SQRT_2 * 20.0001));
        let look = -1.0
            + 0.95
                * (0.5 * (q * v.value(-10.0) + (1.0 - q) * -20.0)
                    + 0.5 * (q * v.value(30.0) + (1.0 - q) * -20.0));
        let commit = -1.0 - 0.95;
        assert!(close(p.value(&[-20.0, 20.0], &[0.5, 0.5], &v), look.max(commit).max(-20.0)));
        // At the light with the belief spread over 9, 10, 11: looking pins 10 exactly and 9, 11
        // with p = erf(0.5 / sqrt 2) (noise 1), better than committing to any of them.
        let q = libm::erf(0.5 / (std::f64::consts::SQRT_2 * 1.0001));
        let look = 0.25 * (q * v.value(9.0) + (1.0 - q) * -20.0)
            + 0.5 * v.value(10.0)
            + 0.25 * (q * v.value(11.0) + (1.0 - q) * -20.0);
        let commit = -1.0 + 0.95 * (0.5 * 100.0 - 0.5 * 100.0);
        assert!(look > commit);
        let e = p.value(&[9.0, 10.0, 11.0], &[0.25, 0.5, 0.25], &v);
        assert!(close(e, look), "{e} vs {look}");
        // Near the wall the fully observed value pushes into it (-55: -10 to the wall at -60,
        // then six +10, 7 moves); the commit counts the displacement without walls (five +10,
        // five +1: 10 moves).
        let e = p.value(&[-55.0], &[1.0], &v);
        let (cost, gn) = p.moves_cost(10);
        assert!(close(e, cost + gn * 100.0) && e < v.value(-55.0), "{e} vs {}", v.value(-55.0));
    }

    /// The system's belief estimate is the simple policies' value discounted to the depth, and
    /// within the bound the search checks.
    #[test]
    fn the_belief_estimate_is_discounted_and_bounded() {
        let ld = LightDark::new(&LightDarkScenario::default()).unwrap();
        let value = ld.value();
        let xs = [Vector::<2>::new(-3.0, 0.0), Vector::<2>::new(4.0, 0.0)];
        let ws = [0.3, 0.7];
        let undiscounted = ld.simple_policies.value(&[-3.0, 4.0], &ws, &ld.fully_observed);
        for depth in 0..5 {
            let e = value.belief_value_to_go_estimate(depth, &xs, &ws).unwrap();
            assert!(close(e, 0.95f64.powi(depth as i32) * undiscounted));
            assert!(e <= value.estimated_value_to_go_upper_bound(depth, depth).unwrap());
        }
    }

    #[test]
    fn the_fully_observed_value_is_value_iterations() {
        use rand::RngExt as _;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        for case in 0..300 {
            let radius = rng.random_range(1..=9i64);
            let mut inputs = vec![0i64];
            for _ in 0..rng.random_range(0..=4) {
                let u = rng.random_range(-2 * radius..=2 * radius);
                if !inputs.contains(&u) {
                    inputs.push(u);
                }
            }
            let discount = [0.5, 0.9, 0.95, 0.99, 1.0][case % 5];
            let step = if discount == 1.0 { [-1.0, -0.25][case % 2] } else { [-1.0, -0.25, 0.0][case % 3] };
            let reward = Reward {
                correct: rng.random_range(-50.0..150.0),
                incorrect: rng.random_range(-150.0..50.0),
                step,
                discount,
            };
            let fo = FullyObserved::new(&inputs, radius, &reward);
            let vi = value_iteration(&inputs, radius, &reward);
            for (s, want) in (-radius..=radius).zip(&vi) {
                let got = fo.value(s as f64);
                assert!(
                    (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                    "case {case}: inputs {inputs:?}, radius {radius}, {reward:?}: V({s}) = {got}, value iteration {want}"
                );
            }
        }
        // The published problem, by hand: from 25, -10, -10 and five -1 (7 moves); from -60,
        // six +10; the clamp helps nothing here. Rounding and clamping of off-grid positions.
        let fo = FullyObserved::new(&[-10, -1, 0, 1, 10], 60, &Reward::default());
        assert_eq!(fo.moves_to_zero(25.0), Some(7));
        assert_eq!(fo.moves_to_zero(-60.0), Some(6));
        assert_eq!(fo.moves_to_zero(-9.0), Some(2));
        let plan = |n: i32| -(1.0 - 0.95f64.powi(n)) / 0.05 + 0.95f64.powi(n) * 100.0;
        assert!(close(fo.value(25.0), plan(7)));
        assert_eq!(fo.value(24.6), fo.value(25.0));
        assert_eq!(fo.value(80.0), fo.value(60.0));
        // A world where only the clamp reaches 0: moves of +3 from -5 hit the wall at 5,
        // and -5 from there lands on 0.
        let fo = FullyObserved::new(&[0, 3, -5], 5, &Reward::default());
        assert_eq!(fo.moves_to_zero(4.0), Some(2)); // +3 (clamped to 5), -5
        assert_eq!(fo.moves_to_zero(1.0), Some(3)); // +3 to 4, +3 to 5, -5
        // The planners' value gives it as the estimate, discounted to the depth; 0 once stopped.
        let ld = LightDark::new(&LightDarkScenario::default()).unwrap();
        let v = ld.value();
        assert!(close(v.value_to_go_estimate(3, &at(10.0)).unwrap(), 0.95f64.powi(3) * 94.0));
        assert_eq!(v.value_to_go_estimate(3, &Vector::<2>::new(10.0, 1.0)), Some(0.0));
        assert_eq!(v.stage_value(2, &at(0.0), &0.0), Reward::default().stage_value(2, &at(0.0), &0.0));
    }

    #[test]
    fn the_walk_moves_clamps_and_its_stop_is_absorbing() {
        let walk = Walk { radius: 60.0 };
        assert_eq!(walk.apply(&at(3.0), &-10.0), at(-7.0));
        assert_eq!(walk.apply(&at(3.0), &1.0), at(4.0));
        assert_eq!(walk.apply(&at(55.0), &10.0), at(60.0));
        assert_eq!(walk.apply(&at(-59.0), &-10.0), at(-60.0));
        assert_eq!(walk.apply(&at(-60.0), &-1.0), at(-60.0));
        let stopped = walk.apply(&at(-4.0), &0.0);
        assert_eq!(stopped, Vector::<2>::new(-4.0, 1.0));
        for u in [-10.0, -1.0, 0.0, 1.0, 10.0] {
            assert_eq!(walk.apply(&stopped, &u), stopped, "input {u}");
        }
        // The system's model is this walk without process noise.
        let ld = LightDark::new(&LightDarkScenario::default()).unwrap();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let w = ld.process_noise(&mut rng).unwrap();
        assert_eq!(w, Vector::<2>::zeros());
        assert_eq!(ld.model().transition(&at(5.0), &10.0, &w), at(15.0));
        assert_eq!(ld.inputs(), [-10.0, -1.0, 0.0, 1.0, 10.0]);
    }

    #[test]
    fn the_reward_is_discounted_and_the_stop_scored_by_where_it_happens() {
        let r = Reward::default();
        for k in 0..30 {
            let d = 0.95f64.powi(k as i32);
            assert!(close(r.stage_value(k, &at(0.0), &0.0), 100.0 * d), "{k}");
            assert!(close(r.stage_value(k, &at(1.0), &0.0), -100.0 * d), "{k}");
            assert!(close(r.stage_value(k, &at(-30.0), &0.0), -100.0 * d), "{k}");
            assert!(close(r.stage_value(k, &at(0.0), &1.0), -d), "{k}");
            assert!(close(r.stage_value(k, &at(7.0), &-10.0), -d), "{k}");
            // A stopped state is worth nothing, whatever the input.
            assert_eq!(r.stage_value(k, &Vector::<2>::new(0.0, 1.0), &0.0), 0.0);
            assert_eq!(r.stage_value(k, &Vector::<2>::new(5.0, 1.0), &1.0), 0.0);
        }
        assert_eq!(r.terminal_value(&at(0.0)), 0.0);
        assert!(r.may_terminate());
        assert!(r.is_terminal(&Vector::<2>::new(3.0, 1.0)) && !r.is_terminal(&at(3.0)));
        assert!(!r.stage_value_is_state_only());
    }

    /// Every value of every state, input and depth against the per-stage bound, and every
    /// input sequence's value to go from every state against the value-to-go bound, for the
    /// published rewards and others (negative rewards, no discount, no step cost).
    #[test]
    fn the_bounds_hold_over_every_state_and_input_sequence() {
        let rewards = [
            Reward::default(),
            Reward { correct: -5.0, incorrect: -10.0, step: -1.0, discount: 1.0 },
            Reward { correct: 3.0, incorrect: 7.0, step: 0.0, discount: 0.5 },
            Reward { correct: 0.0, incorrect: 0.0, step: -2.0, discount: 0.9 },
        ];
        let walk = Walk { radius: 12.0 };
        let inputs = [-10.0, -1.0, 0.0, 1.0, 10.0];
        let horizon = 4;
        let mut states = Vec::new();
        for s in -12..=12 {
            for done in [0.0, 1.0] {
                states.push(Vector::<2>::new(f64::from(s), done));
            }
        }
        for r in rewards {
            for step in 0..horizon {
                for x in &states {
                    for u in &inputs {
                        assert!(
                            r.stage_value(step, x, u) <= r.stage_upper_bound(step),
                            "{r:?} {step} {x} {u}"
                        );
                    }
                }
            }
            // Every sequence from every state at `depth`: its stage values, then `leaf` at the
            // state reached.
            let every_value = |depth: usize, leaf: &dyn Fn(&Vector<2>) -> f64| {
                let sequences = inputs.len().pow((horizon - depth) as u32);
                let mut values = Vec::new();
                for x0 in &states {
                    for code in 0..sequences {
                        let (mut x, mut c, mut value) = (*x0, code, 0.0);
                        for i in depth..horizon {
                            let u = inputs[c % inputs.len()];
                            c /= inputs.len();
                            value += r.stage_value(i, &x, &u);
                            x = walk.apply(&x, &u);
                        }
                        values.push((*x0, value + leaf(&x)));
                    }
                }
                values
            };
            for depth in 0..horizon {
                let stage_sum: f64 = (depth..horizon).map(|i| r.stage_upper_bound(i)).sum();
                let bound = r.value_to_go_upper_bound(depth, horizon).unwrap_or(stage_sum).min(stage_sum);
                let mut best = f64::NEG_INFINITY;
                for (x0, value) in every_value(depth, &|x| r.terminal_value(x)) {
                    assert!(value <= bound + 1e-12, "{r:?} depth {depth} from {x0}: {value} > {bound}");
                    best = best.max(value);
                }
                // Tight: the best sequence from the best state reaches it.
                assert!(close(best, bound), "{r:?} depth {depth}: best {best}, bound {bound}");
            }
            // With the fully observed value as the leaf: the estimated bound, at every depth
            // up to the horizon (there: the estimate alone).
            let fully_observed = FullyObserved::new(&[-10, -1, 0, 1, 10], 12, &r);
            let light = Light { position: 10.0, slope: 1.0, floor: 1e-4 };
            let simple_policies = SimplePolicies::new(&[-10, -1, 0, 1, 10], 12, light, r);
            let v = LightDarkValue {
                reward: r,
                fully_observed: &fully_observed,
                simple_policies: &simple_policies,
            };
            for depth in 0..=horizon {
                let bound = v.estimated_value_to_go_upper_bound(depth, horizon).unwrap();
                for (x0, value) in every_value(depth, &|x| v.value_to_go_estimate(horizon, x).unwrap()) {
                    assert!(value <= bound + 1e-12, "{r:?} depth {depth} from {x0}: {value} > {bound}");
                }
            }
        }
    }

    #[test]
    fn the_start_is_uniform_over_the_integers_for_the_truth_and_the_belief() {
        let s = LightDarkScenario { start: StartConfig { low: -3, high: 4 }, ..LightDarkScenario::default() };
        let ld = LightDark::new(&s).unwrap();
        let InitialBelief::Particles(set) = ld.initial_belief() else { panic!("not a set") };
        let positions: Vec<f64> = set.points().iter().map(|p| p[0]).collect();
        assert_eq!(positions, [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0]);
        assert!(set.points().iter().all(|p| p[1] == 0.0));
        assert!(set.weights().iter().all(|&w| close(w, 1.0 / 8.0)));
        // The truth draws from it: every start an integer of the range, each about as often.
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let mut hits = [0usize; 8];
        for _ in 0..8000 {
            let x0 = ld.sample_start(&mut rng).unwrap();
            assert_eq!(x0[1], 0.0);
            assert_eq!(x0[0].fract(), 0.0);
            hits[(x0[0] + 3.0) as usize] += 1;
        }
        assert!(hits.iter().all(|&h| (850..1150).contains(&h)), "{hits:?}");
        // The particle filter starts on the same integers.
        let pf = ld
            .initial_belief()
            .particle_filter(500, estimators::ParticleFilterOptions::default(), &mut rng)
            .unwrap();
        let particles = pf.mixture().points();
        assert_eq!(particles.len(), 500);
        assert!(particles.iter().all(|p| p[0].fract() == 0.0 && (-3.0..=4.0).contains(&p[0]) && p[1] == 0.0));
        assert!((pf.mean()[0] - 0.5).abs() < 0.3, "{}", pf.mean());
    }

    #[test]
    fn the_light_measures_precisely_only_near_it() {
        let ld = LightDark::new(&LightDarkScenario::default()).unwrap();
        let spread = |s: f64| {
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
            let z: Vec<f64> = (0..2000).map(|_| ld.measure(&at(s), &mut rng).unwrap()[0] - s).collect();
            (z.iter().map(|e| e * e).sum::<f64>() / z.len() as f64).sqrt()
        };
        assert!(spread(10.0) < 2e-4, "{}", spread(10.0));
        assert!((spread(-20.0) / 30.0001 - 1.0).abs() < 0.1, "{}", spread(-20.0));
        assert!((spread(0.0) / 10.0001 - 1.0).abs() < 0.1, "{}", spread(0.0));
        // One draw per measurement, wherever the state: common random numbers.
        use rand::Rng as _;
        let mut a = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut b = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        ld.measure(&at(10.0), &mut a).unwrap();
        ld.measure(&at(-40.0), &mut b).unwrap();
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn a_run_accumulates_the_discounted_return_and_records_how_it_ended() {
        let ld = LightDark::new(&LightDarkScenario::default()).unwrap();
        let walk = |run: &mut LightDarkRun, x: f64, u: f64| {
            let (x, next) = (at(x), ld.model().transition(&at(x), &u, &Vector::<2>::zeros()));
            ld.step(run, &x, &u, &next)
        };
        // -20 -> -10 -> 0, stop: -1 - 0.95 + 100 * 0.95^2.
        let mut run = ld.begin(&at(-20.0));
        assert_eq!(walk(&mut run, -20.0, 10.0), StepOutcome::Continue);
        assert_eq!(walk(&mut run, -10.0, 10.0), StepOutcome::Continue);
        let end = walk(&mut run, 0.0, 0.0);
        assert_eq!(
            end,
            StepOutcome::End { reason: "stopped", failed: false, state: Vector::<2>::new(0.0, 1.0) }
        );
        assert!(close(run.discounted_return, -1.0 - 0.95 + 100.0 * 0.9025), "{}", run.discounted_return);
        assert_eq!((run.steps, run.stop, run.stopped_at), (3, Stop::Zero, Some(0.0)));
        let fields = ld.record_fields(&run, &Trajectory::start([-20.0, 0.0]));
        let schema = ld.schema();
        assert!(close(fields[&schema.progress.key].as_f64().unwrap(), run.discounted_return));
        assert_eq!(fields[&schema.failure.key].as_bool(), Some(false));
        assert_eq!(fields["stopped"], "zero");
        assert_eq!(fields["stopped_at"].as_f64(), Some(0.0));
        // A stop elsewhere is the failure.
        let mut run = ld.begin(&at(4.0));
        let StepOutcome::End { failed, .. } = walk(&mut run, 4.0, 0.0) else { panic!("no stop") };
        assert!(failed);
        assert!(close(run.discounted_return, -100.0));
        let fields = ld.record_fields(&run, &Trajectory::start([4.0, 0.0]));
        assert_eq!(
            (fields["stopped_wrong"].as_bool(), fields["stopped"].as_str()),
            (Some(true), Some("elsewhere"))
        );
        // A run that never stops is no failure.
        let mut run = ld.begin(&at(4.0));
        for _ in 0..5 {
            assert_eq!(walk(&mut run, 4.0, 1.0), StepOutcome::Continue);
        }
        let fields = ld.record_fields(&run, &Trajectory::start([4.0, 0.0]));
        assert_eq!(
            (fields["stopped_wrong"].as_bool(), fields["stopped"].as_str()),
            (Some(false), Some("never"))
        );
        assert!(fields["stopped_at"].is_null());
        assert!(close(run.discounted_return, -(1.0 - 0.95f64.powi(5)) / 0.05));
        assert_eq!(schema.system, "light-dark");
        assert!(!ld.measures_start());
        assert_eq!(ld.input_coordinates(&-10.0), vec![-10.0]);
    }

    #[test]
    fn unknown_keys_and_wrong_types_name_the_key() {
        let e = parse("light_position = 3.0\n").unwrap_err();
        assert_eq!(e.exit_code(), 3);
        assert_eq!(
            e.to_string(),
            "ld.toml:1:1: unknown key `light_position`; expected `name`, `description`, `inputs`, \
             `light`, `world`, `reward`, `start` or `run`"
        );
        let e = parse("[reward]\ngamma = 0.9\n").unwrap_err().to_string();
        assert!(e.contains("unknown key `reward.gamma`") && e.contains("`discount`"), "{e}");
        let e = parse("inputs = [-1.5, 0, 1]\n").unwrap_err().to_string();
        assert!(e.starts_with("ld.toml:1:") && e.contains("inputs"), "{e}");
        let e = parse("[world]\nradius = 60.5\n").unwrap_err().to_string();
        assert!(e.contains("world.radius"), "{e}");
        let e = parse("[run]\nparticles = -1\n").unwrap_err().to_string();
        assert!(e.contains("run.particles"), "{e}");
        let e = parse("[start]\nlow = \"left\"\n").unwrap_err().to_string();
        assert!(e.contains("start.low"), "{e}");
        // The harness's own keys are left to the harness.
        let s = parse("system = \"light-dark\"\n[controllers.pds]\nschedule = [3, 1]\n").unwrap();
        assert_eq!(s.run.particles, 10_000);
    }

    /// Every validation error names its key and the file.
    #[test]
    fn every_invalid_value_is_an_error_naming_its_key() {
        type Edit = fn(&mut LightDarkScenario);
        let cases: &[(&str, Edit)] = &[
            ("light.position", |s| s.light.position = f64::NAN),
            ("light.position", |s| s.light.position = 1e7),
            ("light.noise_slope", |s| s.light.noise_slope = -1.0),
            ("light.noise_slope", |s| s.light.noise_slope = f64::INFINITY),
            ("light.noise_floor", |s| s.light.noise_floor = 0.0),
            ("light.noise_floor", |s| s.light.noise_floor = -1e-4),
            ("world.radius", |s| s.world.radius = 0),
            ("world.radius", |s| s.world.radius = -5),
            ("world.radius", |s| s.world.radius = limits::MAX_RADIUS + 1),
            ("inputs", |s| s.inputs.clear()),
            ("inputs", |s| s.inputs = vec![-1, 1]),
            ("inputs", |s| s.inputs = (0..=limits::MAX_INPUTS as i64).collect()),
            ("inputs[3]", |s| s.inputs[3] = 121),
            ("inputs[4]", |s| s.inputs[4] = -1),
            ("reward.correct", |s| s.reward.correct = f64::NAN),
            ("reward.incorrect", |s| s.reward.incorrect = -1e10),
            ("reward.step", |s| s.reward.step = 1.0),
            ("reward.discount", |s| s.reward.discount = 0.0),
            ("reward.discount", |s| s.reward.discount = 1.5),
            ("start.low", |s| s.start.low = -61),
            ("start.high", |s| s.start.high = 61),
            ("start.high", |s| s.start = StartConfig { low: 5, high: 4 }),
            ("run.max_steps", |s| s.run.max_steps = 0),
            ("run.max_steps", |s| s.run.max_steps = limits::MAX_STEPS + 1),
            ("run.particles", |s| s.run.particles = 0),
            ("run.particles", |s| s.run.particles = limits::MAX_PARTICLES + 1),
        ];
        for (key, edit) in cases {
            let mut s = LightDarkScenario { source: "bad.toml".into(), ..LightDarkScenario::default() };
            edit(&mut s);
            let e = LightDark::new(&s).unwrap_err();
            assert_eq!(e.exit_code(), 3, "{key}");
            let message = e.to_string();
            assert!(message.starts_with(&format!("bad.toml: field `{key}`: ")), "{key}: {message}");
        }
        // The same through a file's text.
        let e = parse("inputs = [-10, -1, 1, 10]\n").unwrap_err().to_string();
        assert_eq!(e, "ld.toml: field `inputs`: must contain 0 (the input that stops the episode)");
        let e = parse("[reward]\ndiscount = 1.01\n").unwrap_err().to_string();
        assert_eq!(e, "ld.toml: field `reward.discount`: must be in (0, 1], got 1.01");
        let e = parse("[start]\nlow = 10\nhigh = -10\n").unwrap_err().to_string();
        assert_eq!(e, "ld.toml: field `start.high`: -10 is below start.low = 10");
    }

    #[test]
    fn the_summary_names_the_problem() {
        let s = LightDarkScenario::default().summary();
        assert!(s.contains("light at 10: sigma = 1 |s - 10| + 0.0001"), "{s}");
        assert!(s.contains("max steps 100, particles 10000"), "{s}");
    }
}

//! Resampling schemes for particle filters.
//!
//! Every scheme draws `N` ancestor indices from normalised weights `w` such that the expected
//! number of offspring of particle `i` is `N w_i` (unbiased). They differ in variance:
//! multinomial (i.i.d. draws) > residual > stratified > systematic (one shared uniform), and
//! in the number of random numbers drawn (systematic: one).

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};

use crate::{Error, Result};

/// A resampling scheme. The default is [`Resampling::Systematic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Resampling {
    /// One uniform `u ~ U[0, 1/N)`, points `u + j/N`: lowest variance, `floor(N w_i)` or
    /// `ceil(N w_i)` offspring for every particle.
    #[default]
    Systematic,
    /// One uniform per stratum: points `(j + u_j)/N`.
    Stratified,
    /// `N` i.i.d. draws from the categorical distribution `w` (offspring are multinomial).
    Multinomial,
    /// `floor(N w_i)` deterministic copies, the remaining `R` drawn multinomially from the
    /// residual weights `N w_i - floor(N w_i)`.
    Residual,
}

impl Resampling {
    /// Draws `weights.len()` ancestor indices into `out` (cleared first), in ascending order.
    ///
    /// `weights` need not be normalised, but must be finite, non-negative and not all zero.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the offending weight, or an all-zero / empty weight
    /// vector.
    ///
    /// # Example
    /// ```
    /// use estimators::Resampling;
    /// use rand::SeedableRng;
    ///
    /// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    /// let mut idx = Vec::new();
    /// Resampling::Systematic.indices(&[0.0, 0.75, 0.25, 0.0], &mut rng, &mut idx)?;
    /// // Systematic resampling gives floor or ceil of N w_i copies: exactly 3 and 1 here.
    /// assert_eq!(idx, vec![1, 1, 1, 2]);
    /// # Ok::<(), estimators::Error>(())
    /// ```
    pub fn indices<R: Rng + ?Sized>(&self, weights: &[f64], rng: &mut R, out: &mut Vec<usize>) -> Result<()> {
        if weights.is_empty() {
            return Err(Error::InvalidParameter { name: "weights", reason: "no weights given".into() });
        }
        if let Some((i, w)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::InvalidParameter {
                name: "weights",
                reason: format!("weight {i} is {w}; weights must be finite and non-negative"),
            });
        }
        let total: f64 = weights.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "weights",
                reason: format!("weights sum to {total}, which cannot be normalised"),
            });
        }
        let mut cumulative = Vec::with_capacity(weights.len());
        self.indices_unchecked(weights, total, &mut cumulative, rng, out);
        Ok(())
    }

    /// As [`indices`](Self::indices) on weights already validated, with `cumulative` as a
    /// reusable buffer; `total` is the weights' sum.
    pub(crate) fn indices_unchecked<R: Rng + ?Sized>(
        &self,
        weights: &[f64],
        total: f64,
        cumulative: &mut Vec<f64>,
        rng: &mut R,
        out: &mut Vec<usize>,
    ) {
        let n = weights.len();
        out.clear();
        match self {
            Self::Systematic => {
                cumulative_weights(weights, total, cumulative);
                let spacing = 1.0 / n as f64;
                let offset = rng.random::<f64>() * spacing;
                select_sorted(cumulative, (0..n).map(|j| offset + j as f64 * spacing), out);
            }
            Self::Stratified => {
                cumulative_weights(weights, total, cumulative);
                let spacing = 1.0 / n as f64;
                select_sorted(cumulative, (0..n).map(|j| (j as f64 + rng.random::<f64>()) * spacing), out);
            }
            Self::Multinomial => {
                cumulative_weights(weights, total, cumulative);
                multinomial_sorted(cumulative, n, rng, out);
            }
            Self::Residual => residual(weights, total, cumulative, rng, out),
        }
    }
}

/// Normalised cumulative weights with the round-off guard: the entry of the last particle
/// with positive weight (and every entry after it) is set to exactly 1, so a uniform in
/// `[0, 1)` always selects a particle, and never one of weight zero.
pub(crate) fn cumulative_weights(weights: &[f64], total: f64, cumulative: &mut Vec<f64>) {
    cumulative.clear();
    let mut acc = 0.0;
    for w in weights {
        acc += w / total;
        cumulative.push(acc);
    }
    if let Some(last_positive) = weights.iter().rposition(|w| *w > 0.0) {
        cumulative[last_positive..].iter_mut().for_each(|c| *c = 1.0);
    }
}

/// The largest `f64` below 1.
const LARGEST_BELOW_ONE: f64 = 1.0 - f64::EPSILON / 2.0;

/// For each point of an ascending sequence in `[0, 1)`, pushes the first index `i` with
/// `cumulative[i] > point` (a zero-weight particle never satisfies this before its
/// predecessor does).
pub(crate) fn select_sorted(cumulative: &[f64], points: impl Iterator<Item = f64>, out: &mut Vec<usize>) {
    let last = cumulative.len() - 1;
    let mut i = 0;
    for p in points {
        // A point computed as (j + u) / N can round up to 1; clamping below 1 keeps the
        // guarded cumulative weight (exactly 1) strictly above every point.
        let p = p.min(LARGEST_BELOW_ONE);
        while i < last && cumulative[i] <= p {
            i += 1;
        }
        out.push(i);
    }
}

/// `n` ordered i.i.d. uniforms via normalised exponential spacings (O(n), no sort), then
/// selection.
fn multinomial_sorted<R: Rng + ?Sized>(cumulative: &[f64], n: usize, rng: &mut R, out: &mut Vec<usize>) {
    // U_(j) = S_j / S_{n+1} with S_j the partial sums of n+1 standard exponentials.
    let spacings: Vec<f64> = (0..=n).map(|_| Exp1.sample(rng)).collect();
    let total: f64 = spacings.iter().sum();
    let mut acc = 0.0;
    let points = spacings[..n].iter().map(move |e| {
        acc += e;
        acc / total
    });
    select_sorted(cumulative, points, out);
}

fn residual<R: Rng + ?Sized>(
    weights: &[f64],
    total: f64,
    cumulative: &mut Vec<f64>,
    rng: &mut R,
    out: &mut Vec<usize>,
) {
    let n = weights.len();
    let scaled = |w: f64| n as f64 * w / total;
    let mut copies = Vec::with_capacity(n);
    let mut deterministic = 0usize;
    for w in weights {
        // Clamp so round-off in N w / total can never produce more than N copies in total.
        let c = (scaled(*w).floor() as usize).min(n - deterministic);
        deterministic += c;
        copies.push(c);
    }
    let remaining = n - deterministic;
    if remaining > 0 {
        let residual_weights: Vec<f64> =
            weights.iter().map(|w| (scaled(*w) - scaled(*w).floor()).max(0.0)).collect();
        let residual_total: f64 = residual_weights.iter().sum();
        if residual_total > 0.0 {
            cumulative_weights(&residual_weights, residual_total, cumulative);
        } else {
            // Only reachable through round-off (all residuals ~ 0 but copies fell short):
            // fall back to the original weights.
            cumulative_weights(weights, total, cumulative);
        }
        multinomial_sorted(cumulative, remaining, rng, out);
        for &i in out.iter() {
            copies[i] += 1;
        }
    }
    // Expanding the counts yields ascending indices without a sort.
    out.clear();
    for (i, c) in copies.into_iter().enumerate() {
        out.extend(std::iter::repeat_n(i, c));
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    const ALL: [Resampling; 4] =
        [Resampling::Systematic, Resampling::Stratified, Resampling::Multinomial, Resampling::Residual];

    /// Expected offspring counts equal N w_i. Over D independent draws the mean count of
    /// particle i has standard deviation at most sqrt(N w_i (1 - w_i) / D) (the multinomial
    /// value; the other schemes have smaller variance), so we allow 5 such deviations
    /// (a false failure has probability < 1e-5 per particle).
    #[test]
    fn expected_offspring_equals_n_times_weight() {
        let weights = [0.31, 0.0, 0.02, 0.17, 0.005, 0.095, 0.25, 0.0, 0.1, 0.05];
        let n = weights.len();
        let draws = 20_000;
        for scheme in ALL {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
            let mut counts = vec![0usize; n];
            let mut idx = Vec::new();
            for _ in 0..draws {
                scheme.indices(&weights, &mut rng, &mut idx).unwrap();
                assert_eq!(idx.len(), n);
                assert!(idx.windows(2).all(|p| p[0] <= p[1]), "{scheme:?} indices not sorted");
                idx.iter().for_each(|&i| counts[i] += 1);
            }
            for (i, w) in weights.iter().enumerate() {
                let mean = counts[i] as f64 / draws as f64;
                let expected = n as f64 * w;
                let tolerance = 5.0 * (n as f64 * w * (1.0 - w) / draws as f64).sqrt();
                assert!(
                    (mean - expected).abs() <= tolerance,
                    "{scheme:?}: particle {i} mean offspring {mean}, expected {expected} +- {tolerance}"
                );
                if *w == 0.0 {
                    assert_eq!(counts[i], 0, "{scheme:?} selected a zero-weight particle");
                }
            }
        }
    }

    #[test]
    fn systematic_and_residual_offspring_are_floor_or_ceil() {
        let weights = [0.31, 0.0, 0.02, 0.17, 0.005, 0.095, 0.25, 0.0, 0.1, 0.05];
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut idx = Vec::new();
        for _ in 0..500 {
            Resampling::Systematic.indices(&weights, &mut rng, &mut idx).unwrap();
            for (i, w) in weights.iter().enumerate() {
                let c = idx.iter().filter(|&&j| j == i).count() as f64;
                let nw = weights.len() as f64 * w;
                assert!(c >= nw.floor() - 1e-9 && c <= nw.ceil() + 1e-9, "particle {i}: {c} vs {nw}");
            }
            Resampling::Residual.indices(&weights, &mut rng, &mut idx).unwrap();
            for (i, w) in weights.iter().enumerate() {
                let c = idx.iter().filter(|&&j| j == i).count() as f64;
                assert!(c >= (weights.len() as f64 * w).floor() - 1e-9);
            }
        }
    }

    #[test]
    fn unnormalised_weights_are_accepted() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let mut idx = Vec::new();
        Resampling::Systematic.indices(&[0.0, 30.0, 10.0, 0.0], &mut rng, &mut idx).unwrap();
        assert_eq!(idx, vec![1, 1, 1, 2]);
    }

    /// Ten weights of 0.1 sum to 0.9999999999999999 in floating point. A systematic point just
    /// below 1 would then run past the last cumulative weight without the guard.
    #[test]
    fn round_off_guard_on_last_cumulative_weight() {
        let weights = [0.1; 10];
        let raw_sum = weights.iter().fold(0.0, |a, w| a + w);
        assert!(raw_sum < 1.0, "premise: the float sum falls short of 1");
        let mut cumulative = Vec::new();
        cumulative_weights(&weights, 1.0, &mut cumulative);
        assert_eq!(cumulative.last().copied(), Some(1.0));
        let mut out = Vec::new();
        select_sorted(&cumulative, [0.95, LARGEST_BELOW_ONE, 1.0].into_iter(), &mut out);
        assert_eq!(out, vec![9, 9, 9]);

        // With trailing zero weights the guard lands on the last *positive* weight, so a
        // zero-weight particle is never selected by the round-off slack.
        let weights = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0];
        cumulative_weights(&weights, 1.0, &mut cumulative);
        out.clear();
        // A point that rounded up to exactly 1 must not reach the zero-weight tail either.
        select_sorted(&cumulative, [LARGEST_BELOW_ONE, 1.0].into_iter(), &mut out);
        assert_eq!(out, vec![9, 9]);
    }

    #[test]
    fn invalid_weights_are_rejected() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let mut idx = Vec::new();
        for bad in [&[][..], &[0.0, 0.0][..], &[1.0, -0.1][..], &[1.0, f64::NAN][..], &[f64::INFINITY][..]] {
            for scheme in ALL {
                assert!(
                    matches!(
                        scheme.indices(bad, &mut rng, &mut idx),
                        Err(Error::InvalidParameter { name: "weights", .. })
                    ),
                    "{scheme:?} accepted {bad:?}"
                );
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// For any weights: N indices, ascending, in range, never a zero-weight particle, and
        /// every particle with N w_i >= 1 survives under systematic and residual resampling.
        #[test]
        fn indices_are_valid_for_any_weights(
            raw in proptest::collection::vec(proptest::prop_oneof![proptest::prelude::Just(0.0), 0.0f64..1.0, 1e-300f64..1e-290], 1..60),
            seed in 0u64..1000,
        ) {
            let mut weights = raw;
            if weights.iter().all(|w| *w == 0.0) {
                weights[0] = 1.0;
            }
            let total: f64 = weights.iter().sum();
            let n = weights.len();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut idx = Vec::new();
            for scheme in ALL {
                scheme.indices(&weights, &mut rng, &mut idx).unwrap();
                proptest::prop_assert_eq!(idx.len(), n);
                proptest::prop_assert!(idx.windows(2).all(|p| p[0] <= p[1]));
                proptest::prop_assert!(idx.iter().all(|&i| i < n && weights[i] > 0.0), "{:?} picked a zero weight", scheme);
                if matches!(scheme, Resampling::Systematic | Resampling::Residual) {
                    for (i, w) in weights.iter().enumerate() {
                        if n as f64 * w / total >= 1.0 + 1e-9 {
                            proptest::prop_assert!(idx.contains(&i), "{:?} dropped particle {}", scheme, i);
                        }
                    }
                }
            }
        }
    }
}

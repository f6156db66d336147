//! Exact tests for comparing failure counts of two planners: Fisher's exact test on two
//! independent samples and the exact (binomial) McNemar test on paired runs.

/// `ln C(n, k)` as a sum of logarithms (exact enough for the run counts of a sweep: relative
/// error about `k` ulps).
fn ln_choose(n: u64, k: u64) -> f64 {
    let k = k.min(n - k);
    (1..=k).map(|i| ((n - k + i) as f64 / i as f64).ln()).sum()
}

/// One-sided Fisher exact test: the probability, with both samples' failures pooled and the
/// margins fixed, that sample A shows `a_failures` or fewer of its `a_runs` (alternative: A
/// fails less often than B). `1.0` when there are no failures at all; failure counts above
/// their run totals are clamped to them.
pub fn fisher_less(a_failures: u64, a_runs: u64, b_failures: u64, b_runs: u64) -> f64 {
    let (a, b) = (a_failures.min(a_runs), b_failures.min(b_runs));
    let (total, failures) = (a_runs + b_runs, a + b);
    let denominator = ln_choose(total, failures);
    // X = A's failures is hypergeometric on max(0, failures - b_runs) ..= min(failures, a_runs).
    let lowest = failures.saturating_sub(b_runs);
    let p: f64 = (lowest..=a)
        .map(|k| (ln_choose(a_runs, k) + ln_choose(b_runs, failures - k) - denominator).exp())
        .sum();
    p.min(1.0)
}

/// One-sided exact McNemar test on paired runs: with `a_only` pairs where only A failed and
/// `b_only` where only B failed, the probability of `a_only` or fewer of the `a_only + b_only`
/// discordant pairs under a fair coin (alternative: A fails less often than B).
pub fn mcnemar_less(a_only: u64, b_only: u64) -> f64 {
    binomial_half_cdf(a_only, a_only + b_only)
}

/// Two-sided exact McNemar test: twice the smaller tail, at most 1 (the test Table I reports,
/// `bench_harness::stats::mcnemar_exact_p`).
pub fn mcnemar_two_sided(a_only: u64, b_only: u64) -> f64 {
    bench_harness::stats::mcnemar_exact_p(a_only, b_only)
}

/// Discordant pairs of two equally long outcome lists (`true` = failed): (only A, only B).
pub fn discordant(a: &[bool], b: &[bool]) -> (u64, u64) {
    a.iter().zip(b).fold((0, 0), |(x, y), (&fa, &fb)| (x + u64::from(fa && !fb), y + u64::from(fb && !fa)))
}

/// `P(X <= k)` for `X ~ Binomial(n, 1/2)`.
fn binomial_half_cdf(k: u64, n: u64) -> f64 {
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let p: f64 = (0..=k.min(n)).map(|i| (ln_choose(n, i) + ln_half_n).exp()).sum();
    p.min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1e-300)
    }

    #[test]
    fn fisher_matches_exact_rational_values() {
        // C(3,0) C(3,3) / C(6,3) = 1/20.
        assert!(close(fisher_less(0, 3, 3, 3), 0.05));
        assert!(close(fisher_less(3, 3, 0, 3), 1.0));
        // Reference values from exact integer arithmetic (Python's math.comb).
        assert!(close(fisher_less(11, 50, 18, 50), 0.0928060421170617));
        assert!(close(fisher_less(7, 50, 18, 50), 0.009911281200459709));
        assert!(close(fisher_less(5, 100, 20, 100), 0.0010986162759924528));
        assert!(close(fisher_less(0, 100, 0, 100), 1.0));
    }

    #[test]
    fn mcnemar_is_the_binomial_tail_of_the_discordant_pairs() {
        assert!(close(mcnemar_less(0, 5), 1.0 / 32.0));
        assert!(close(mcnemar_less(3, 12), 0.017578125));
        assert!(close(mcnemar_less(0, 0), 1.0));
        assert!(close(mcnemar_two_sided(3, 12), 2.0 * 0.017578125));
        assert!(close(mcnemar_two_sided(12, 3), 2.0 * 0.017578125));
        assert!(close(mcnemar_two_sided(10, 10), 1.0));
        assert_eq!(discordant(&[true, true, false, false], &[true, false, true, true]), (1, 2));
    }
}

//! Statistics over beliefsteer's per-episode records: the numbers that Tables I and II report.
//!
//! * [`Summary`]: mean and sample standard deviation (n - 1) of a metric;
//! * [`wilson_interval`]: the Wilson score interval of a success rate;
//! * [`two_proportion_z_test`]: two-sided pooled z-test of two success rates;
//! * [`welch_t_test`]: two-sided Welch t-test of two means with the Welch-Satterthwaite degrees
//!   of freedom, the Student t tail from the regularised incomplete beta function;
//! * paired tests, for planners (or sweep points) run on the same trials: [`mcnemar_exact`] on
//!   success, [`paired_t_test`] and [`wilcoxon_signed_rank`] on the per-trial differences of a
//!   metric.
//!
//! * [`records`]: per-episode records as polars frames and Parquet files;
//! * [`tables`]: Tables I and II (Markdown, CSV, LaTeX) with the paper's numbers beside ours.
//! * [`traces`]: per-step traces as polars frames and Parquet files.
//!
//! The polars side is kept out of the engine so that the engine builds and tests quickly.

pub use polars;
pub mod records;
pub mod sweeps;
pub mod tables;
pub mod traces;

use std::f64::consts::SQRT_2;

/// Mean and sample standard deviation of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (divisor n - 1); NaN for fewer than two values.
    pub std: f64,
}

impl Summary {
    /// Summarises the finite values of `xs` (NaN and infinities are skipped: an undefined metric
    /// such as the time to merge of a failed episode does not count).
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Self {
        // Welford's algorithm: one pass, numerically stable.
        let (mut n, mut mean, mut m2) = (0usize, 0.0, 0.0);
        for x in xs.into_iter().filter(|x| x.is_finite()) {
            n += 1;
            let d = x - mean;
            mean += d / n as f64;
            m2 += d * (x - mean);
        }
        Self {
            n,
            mean: if n > 0 { mean } else { f64::NAN },
            std: if n > 1 {
                (m2 / (n - 1) as f64).sqrt()
            } else {
                f64::NAN
            },
        }
    }
}

/// The Wilson score interval `(low, high)` for `successes` of `n` at normal quantile `z`
/// (1.959964 for 95%).
pub fn wilson_interval(successes: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n = n as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The 97.5% standard normal quantile.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// A test statistic and its two-sided p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestResult {
    pub statistic: f64,
    pub p_value: f64,
}

/// Two-sided two-proportion z-test with the pooled standard error.
pub fn two_proportion_z_test(s1: u64, n1: u64, s2: u64, n2: u64) -> TestResult {
    let (n1f, n2f) = (n1 as f64, n2 as f64);
    let (p1, p2) = (s1 as f64 / n1f, s2 as f64 / n2f);
    let pooled = (s1 + s2) as f64 / (n1f + n2f);
    let se = (pooled * (1.0 - pooled) * (1.0 / n1f + 1.0 / n2f)).sqrt();
    if se == 0.0 || !se.is_finite() {
        // Identical all-or-nothing rates: no evidence of a difference.
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    let z = (p1 - p2) / se;
    TestResult {
        statistic: z,
        p_value: erfc(z.abs() / SQRT_2),
    }
}

/// Two-sided Welch t-test of the means of two samples.
pub fn welch_t_test(a: &Summary, b: &Summary) -> TestResult {
    let (va, vb) = (a.std * a.std / a.n as f64, b.std * b.std / b.n as f64);
    let se2 = va + vb;
    if se2.is_nan() || se2 <= 0.0 || a.n < 2 || b.n < 2 {
        return TestResult {
            statistic: f64::NAN,
            p_value: f64::NAN,
        };
    }
    let t = (a.mean - b.mean) / se2.sqrt();
    let df = se2 * se2 / (va * va / (a.n - 1) as f64 + vb * vb / (b.n - 1) as f64);
    TestResult {
        statistic: t,
        p_value: student_t_two_sided(t, df),
    }
}

/// Two-sided exact McNemar test of paired binary outcomes: `b` pairs in which only the first
/// succeeded, `c` in which only the second did (the concordant pairs carry no information).
/// Under the null the discordant pairs split as `Binomial(b + c, 1/2)`; the p-value is
/// `min(1, 2 P(X <= min(b, c)))` and the statistic `b - c`.
pub fn mcnemar_exact(b: u64, c: u64) -> TestResult {
    let n = b + c;
    let statistic = b as f64 - c as f64;
    if n == 0 {
        return TestResult {
            statistic,
            p_value: 1.0,
        };
    }
    let k_max = b.min(c);
    let nf = n as f64;
    let ln_half_n = -nf * std::f64::consts::LN_2;
    let tail: f64 = (0..=k_max)
        .map(|k| {
            let kf = k as f64;
            (ln_gamma(nf + 1.0) - ln_gamma(kf + 1.0) - ln_gamma(nf - kf + 1.0) + ln_half_n).exp()
        })
        .sum();
    TestResult {
        statistic,
        p_value: (2.0 * tail).min(1.0),
    }
}

/// Two-sided paired t-test of the mean of the paired differences `diffs` against zero (`n - 1`
/// degrees of freedom). Differences that are all exactly zero (identical episodes) give
/// statistic 0 and p = 1; fewer than two give NaN.
pub fn paired_t_test(diffs: &[f64]) -> TestResult {
    let s = Summary::of(diffs.iter().copied());
    if s.n < 2 {
        return TestResult {
            statistic: f64::NAN,
            p_value: f64::NAN,
        };
    }
    if s.std == 0.0 {
        return if s.mean == 0.0 {
            TestResult {
                statistic: 0.0,
                p_value: 1.0,
            }
        } else {
            TestResult {
                statistic: s.mean.signum() * f64::INFINITY,
                p_value: 0.0,
            }
        };
    }
    let t = s.mean / (s.std / (s.n as f64).sqrt());
    TestResult {
        statistic: t,
        p_value: student_t_two_sided(t, (s.n - 1) as f64),
    }
}

/// Two-sided Wilcoxon signed-rank test of the paired differences `diffs` against a symmetric
/// distribution about zero. Zero differences are dropped (Wilcoxon's convention) and tied
/// absolute differences share their average rank. With at most 50 non-zero differences and no
/// ties the p-value is exact (the null distribution of the rank sum by counting; scipy 1.11
/// switches to the normal approximation when zeros were dropped, this does not); otherwise it
/// is the normal approximation with the tie correction of the variance and a continuity
/// correction of 1/2 (none when the rank sum is at its mean). The statistic is `min(W+, W-)`,
/// as scipy reports it. Differences that are all zero give statistic 0 and p = 1; no (finite)
/// difference at all gives NaN.
pub fn wilcoxon_signed_rank(diffs: &[f64]) -> TestResult {
    if !diffs.iter().any(|x| x.is_finite()) {
        return TestResult {
            statistic: f64::NAN,
            p_value: f64::NAN,
        };
    }
    let mut d: Vec<f64> = diffs
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x != 0.0)
        .collect();
    let n = d.len();
    if n == 0 {
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Average ranks over runs of equal |d|, and the tie correction sum(t^3 - t).
    let mut ranks = vec![0.0; n];
    let mut ties = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && d[j + 1].abs() == d[i].abs() {
            j += 1;
        }
        let r = 0.5 * ((i + 1) + (j + 1)) as f64;
        ranks[i..=j].fill(r);
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    let w_plus: f64 = d
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let w = w_plus.min(total - w_plus);
    let p_value = if n <= 50 && ties == 0.0 {
        // counts[s]: subsets of the ranks 1..n with sum s.
        let max = n * (n + 1) / 2;
        let mut counts = vec![0.0f64; max + 1];
        counts[0] = 1.0;
        for r in 1..=n {
            for s in (r..=max).rev() {
                counts[s] += counts[s - r];
            }
        }
        let lower: f64 = counts[..=(w as usize)].iter().sum();
        (2.0 * lower / 2f64.powi(n as i32)).min(1.0)
    } else {
        let nf = n as f64;
        let mean = nf * (nf + 1.0) / 4.0;
        let var = (nf * (nf + 1.0) * (2.0 * nf + 1.0) - 0.5 * ties) / 24.0;
        let diff = w - mean;
        let correction = if diff == 0.0 {
            0.0
        } else {
            0.5 * diff.signum()
        };
        let z = (diff - correction) / var.sqrt();
        erfc(z.abs() / SQRT_2)
    };
    TestResult {
        statistic: w,
        p_value,
    }
}

/// `P(|T| > |t|)` for Student's t with `df` degrees of freedom: `I_{df/(df+t^2)}(df/2, 1/2)`.
pub fn student_t_two_sided(t: f64, df: f64) -> f64 {
    regularized_incomplete_beta(df / (df + t * t), 0.5 * df, 0.5)
}

/// The complementary error function, `erfc(x) = Q(1/2, x^2)` for `x >= 0` (the regularised upper
/// incomplete gamma function: its series below `x^2 < 1.5`, its continued fraction above),
/// accurate to about 1e-14.
pub fn erfc(x: f64) -> f64 {
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    // erfc(x) = Q(1/2, x^2), the regularised upper incomplete gamma function.
    upper_incomplete_gamma_q(0.5, x * x)
}

fn ln_gamma(x: f64) -> f64 {
    // Lanczos approximation (g = 7, n = 9), relative error about 1e-15.
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

fn upper_incomplete_gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_pre = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        // Series for P.
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..500 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        1.0 - sum * ln_pre.exp()
    } else {
        // Continued fraction for Q (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..500 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        ln_pre.exp() * h
    }
}

/// The regularised incomplete beta function `I_x(a, b)` (continued fraction, modified Lentz).
pub fn regularized_incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - regularized_incomplete_beta(1.0 - x, b, a);
    }
    let tiny = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..1000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        for aa in [
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ] {
            d = 1.0 + aa * d;
            if d.abs() < tiny {
                d = tiny;
            }
            c = 1.0 + aa / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ln_front.exp() * h / a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Reference values from scipy 1.11.4: `binomtest(b, b + c, 0.5)`, `ttest_1samp(d, 0)`,
    /// `wilcoxon(d, zero_method="wilcox", method="exact")` and, with ties or n > 50,
    /// `wilcoxon(d, zero_method="wilcox", correction=True, method="approx")`.
    #[test]
    fn paired_tests_match_scipy() {
        for (b, c, p) in [
            (3, 11, 0.057_373_046_875),
            (0, 5, 0.0625),
            (7, 0, 0.015_625),
            (40, 60, 0.056_887_933_640_980_784),
        ] {
            let r = mcnemar_exact(b, c);
            assert!(close(r.p_value, p, 1e-12), "{b} {c}: {}", r.p_value);
            assert_eq!(r.statistic, b as f64 - c as f64);
        }
        assert_eq!(mcnemar_exact(0, 0).p_value, 1.0);

        let d = [1.2, -0.4, 0.8, 2.1, 0.3, -0.1, 1.5, 0.9, 0.0, 0.7];
        let t = paired_t_test(&d);
        assert!(close(t.statistic, 2.857_738_033_247_041, 1e-12), "{t:?}");
        assert!(close(t.p_value, 0.018_849_791_698_035_075, 1e-10), "{t:?}");
        let same = paired_t_test(&[0.0; 5]);
        assert_eq!((same.statistic, same.p_value), (0.0, 1.0));

        let d2 = [
            1.2, -0.4, 0.8, 2.1, 0.3, -0.1, 1.5, 0.9, 0.6, 0.7, -0.25, 1.1,
        ];
        let w = wilcoxon_signed_rank(&d2);
        assert_eq!(w.statistic, 7.0);
        assert!(close(w.p_value, 0.009_277_343_75, 1e-12), "{w:?}");
        let d3 = [
            1.0, -1.0, 2.0, 2.0, 0.0, 3.0, -0.5, 1.0, 1.0, 4.0, -2.0, 2.0,
        ];
        let w = wilcoxon_signed_rank(&d3);
        assert_eq!(w.statistic, 12.0);
        assert!(close(w.p_value, 0.065_628_249_321_949_37, 1e-10), "{w:?}");
        let d4 = [
            0.646, 1.122, 0.63, -1.003, 1.205, 0.746, -0.237, 0.881, 0.665, 0.594, 0.328, 0.847,
            -0.436, 0.137, -0.182, 0.899, 0.34, 0.008, -0.482, 0.043, 0.308, 0.024, 1.594, 1.307,
            -2.411, -1.589, 0.125, -0.122, 0.514, 0.517, 2.418, -0.812, -0.078, 2.343, 0.947,
            0.963, -0.214, -1.348, 0.467, 0.409, -0.927, -0.383, 0.228, -0.645, 0.202, 0.395,
            0.336, -0.206, 0.894, 1.191, 0.621, -0.518, 1.032, -0.201, 1.179, -0.772, 1.214, 0.28,
            -0.949, -0.014, 0.354, 0.573, -0.682, -0.807, 0.5, -0.167, 0.536, 1.06, -1.349, 0.554,
            1.525, 0.002, -0.511, 1.052, 0.553, 1.196, -0.045, -1.182, 0.19, -0.146,
        ];
        let w = wilcoxon_signed_rank(&d4);
        assert_eq!(w.statistic, 1082.0);
        assert!(close(w.p_value, 0.009_937_274_243_628_055, 1e-10), "{w:?}");
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]).p_value, 1.0);
        // The rank sum at its mean: no continuity correction, p = 1 (scipy: statistic 5, p 1).
        let w = wilcoxon_signed_rank(&[1.0, -1.0, 2.0, -2.0]);
        assert_eq!((w.statistic, w.p_value), (5.0, 1.0));
        // Nothing to test is not "no difference".
        assert!(wilcoxon_signed_rank(&[]).p_value.is_nan());
        assert!(wilcoxon_signed_rank(&[f64::NAN]).p_value.is_nan());
    }

    #[test]
    fn summary_mean_and_sample_std() {
        let s = Summary::of([2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0, f64::NAN]);
        assert_eq!(s.n, 8);
        assert!(close(s.mean, 5.0, 1e-15));
        // Sum of squared deviations 32, / 7.
        assert!(close(s.std, (32.0f64 / 7.0).sqrt(), 1e-14));
        assert!(Summary::of([1.0]).std.is_nan());
        assert!(Summary::of([]).mean.is_nan());
    }

    #[test]
    fn wilson_reference_values() {
        // 96 of 100 at 95%, by hand: z^2 = 3.841459, centre = (0.96 + z^2/200) / (1 + z^2/100)
        // = 0.942983, half width = z / (1 + z^2/100) sqrt(0.96 0.04 / 100 + z^2 / 40000)
        // = 0.041354: (0.901629, 0.984337).
        let (lo, hi) = wilson_interval(96, 100, Z_95);
        assert!(
            close(lo, 0.901_629, 1e-6) && close(hi, 0.984_337, 1e-6),
            "{lo} {hi}"
        );
        // 0 of 10: (0, 0.2775).
        let (lo, hi) = wilson_interval(0, 10, Z_95);
        assert_eq!(lo, 0.0);
        assert!(close(hi, 0.277_533, 1e-5), "{hi}");
    }

    #[test]
    fn normal_and_t_tails() {
        assert!(close(erfc(0.0), 1.0, 1e-15));
        assert!(close(erfc(Z_95 / SQRT_2), 0.05, 1e-13));
        assert!(close(erfc(3.0), 2.209_049_699_858_544e-5, 1e-17));
        assert!(close(erfc(-1.0), 1.842_700_792_949_715, 1e-14));
        // Student t critical values: t(0.975, 10) = 2.228139, t(0.975, 1) = 12.7062,
        // t(0.995, 30) = 2.749996.
        assert!(close(
            student_t_two_sided(2.228_138_851_986_273_5, 10.0),
            0.05,
            1e-9
        ));
        assert!(close(
            student_t_two_sided(12.706_204_736_174_7, 1.0),
            0.05,
            1e-9
        ));
        assert!(close(
            student_t_two_sided(2.749_995_653_567_6, 30.0),
            0.01,
            1e-9
        ));
        assert!(close(student_t_two_sided(0.0, 5.0), 1.0, 1e-12));
    }

    #[test]
    fn two_proportion_z_reference() {
        // 96/500 vs 87/500: pooled p = 0.183, se = sqrt(0.183*0.817*0.004) = 0.024454,
        // z = 0.018 / 0.024454 = 0.73608.
        let r = two_proportion_z_test(96, 500, 87, 500);
        assert!(close(r.statistic, 0.736_08, 1e-4), "{}", r.statistic);
        assert!(close(r.p_value, 0.461_68, 1e-4), "{}", r.p_value);
        assert_eq!(two_proportion_z_test(10, 10, 5, 5).p_value, 1.0);
    }

    #[test]
    fn welch_reference() {
        // a = [1..5], b = [2, 4, 6, 8, 10]: means 3 and 6, variances 2.5 and 10,
        // t = -3 / sqrt(0.5 + 2) = -1.897367, df = 2.5^2 / (0.25/4 + 4/4) = 5.882353,
        // p = 0.10753 (scipy.stats.ttest_ind(equal_var=False)).
        let a = Summary::of([1.0, 2.0, 3.0, 4.0, 5.0]);
        let b = Summary::of([2.0, 4.0, 6.0, 8.0, 10.0]);
        let r = welch_t_test(&a, &b);
        assert!(close(r.statistic, -1.897_366_596, 1e-8), "{}", r.statistic);
        assert!(close(r.p_value, 0.107_5, 5e-4), "{}", r.p_value);
    }
}

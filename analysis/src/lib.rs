//! Statistics over beliefsteer's per-episode records: the numbers that Tables I and II report.
//!
//! * [`Summary`]: mean and sample standard deviation (n - 1) of a metric;
//! * [`wilson_interval`]: the Wilson score interval of a success rate;
//! * [`two_proportion_z_test`]: two-sided pooled z-test of two success rates;
//! * [`welch_t_test`]: two-sided Welch t-test of two means with the Welch-Satterthwaite degrees
//!   of freedom, the Student t tail from the regularised incomplete beta function.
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

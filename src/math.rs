//! Small numeric helpers shared by the simulator and the planners.

/// The complementary error function, by the Chebyshev fit of Numerical Recipes (`erfcc`):
/// relative error below 1.2e-7 everywhere, no branches but the sign and the tails, cheap enough
/// for the inner loop of the human's risk estimate and identical on every platform up to `exp`
/// rounding.
///
/// Beyond `|x| = 27.5` the exponential underflows to exactly 0 (its argument is below `-756`,
/// past `exp`'s smallest subnormal result at about `-745.1`), so the value is exactly 0 (or 2)
/// and is returned without evaluating it: the same bits, for the tails that the human's risk
/// estimate reaches in about one call in twelve.
pub fn erfc(x: f64) -> f64 {
    if x.abs() > 27.5 {
        return if x >= 0.0 { 0.0 } else { 2.0 };
    }
    erfc_fit(x)
}

/// The fit itself, evaluated at any `x`.
#[doc(hidden)]
pub fn erfc_fit(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// The standard normal cumulative distribution function.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
}

/// `P(lo < X < hi)` for `X ~ N(mean, sd^2)`.
pub fn normal_interval_probability(mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    if hi <= lo {
        return 0.0;
    }
    (normal_cdf((hi - mean) / sd) - normal_cdf((lo - mean) / sd)).max(0.0)
}

/// Minimises `f` from `x0` by the Nelder-Mead simplex method (reflection 1, expansion 2,
/// contraction 1/2, shrink 1/2; the initial simplex steps `step` along each axis) until the
/// simplex's values span less than `tol` or `max_evals` evaluations were spent. Returns the best
/// point and its value. Non-finite values count as `+inf`, so `f` may refuse a region by
/// returning NaN.
pub fn nelder_mead(
    mut f: impl FnMut(&[f64]) -> f64,
    x0: &[f64],
    step: f64,
    tol: f64,
    max_evals: usize,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut eval = |x: &[f64]| {
        let v = f(x);
        if v.is_finite() { v } else { f64::INFINITY }
    };
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    simplex.push((x0.to_vec(), eval(x0)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step;
        let v = eval(&x);
        simplex.push((x, v));
    }
    let mut evals = n + 1;
    let point = |c: &[f64], d: &[f64], t: f64| -> Vec<f64> {
        c.iter().zip(d).map(|(a, b)| a + t * (b - a)).collect()
    };
    while evals < max_evals {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[n].1);
        if (worst - best).abs() <= tol && worst.is_finite() {
            break;
        }
        let mut c = vec![0.0; n];
        for (x, _) in &simplex[..n] {
            for (ci, xi) in c.iter_mut().zip(x) {
                *ci += xi / n as f64;
            }
        }
        let xr = point(&c, &simplex[n].0, -1.0);
        let fr = eval(&xr);
        evals += 1;
        if fr < simplex[0].1 {
            let xe = point(&c, &simplex[n].0, -2.0);
            let fe = eval(&xe);
            evals += 1;
            simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (xr, fr);
        } else {
            let (xc, fc) = if fr < simplex[n].1 {
                let xc = point(&c, &xr, 0.5);
                let v = eval(&xc);
                (xc, v)
            } else {
                let xc = point(&c, &simplex[n].0, 0.5);
                let v = eval(&xc);
                (xc, v)
            };
            evals += 1;
            if fc < simplex[n].1.min(fr) {
                simplex[n] = (xc, fc);
            } else {
                let x_best = simplex[0].0.clone();
                for s in simplex.iter_mut().skip(1) {
                    s.0 = point(&x_best, &s.0, 0.5);
                    s.1 = eval(&s.0);
                }
                evals += n;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex.swap_remove(0)
}

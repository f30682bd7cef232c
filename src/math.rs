//! Small numeric helpers shared by the simulator and the planners.

/// The complementary error function, by the Chebyshev fit of Numerical Recipes (`erfcc`):
/// relative error below 1.2e-7 everywhere, no branches but the sign, cheap enough for the inner
/// loop of the human's risk estimate and identical on every platform up to `exp` rounding.
pub fn erfc(x: f64) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_reference_values() {
        // Reference values of Phi (Abramowitz and Stegun, Table 26.1).
        for (x, p) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746_068_543),
            (-1.0, 0.158_655_253_931_457),
            (1.959_963_984_540_054, 0.975),
            (-3.0, 0.001_349_898_031_630_095),
            (5.0, 0.999_999_713_348_428),
        ] {
            let got = normal_cdf(x);
            assert!(
                (got - p).abs() < 2e-8 * p.max(1e-3) / 1e-3,
                "Phi({x}) = {got}, want {p}"
            );
        }
        assert!(
            (normal_interval_probability(0.0, 1.0, -1.0, 1.0) - 0.682_689_492_137_086).abs() < 1e-7
        );
        assert_eq!(normal_interval_probability(0.0, 1.0, 1.0, -1.0), 0.0);
    }
}

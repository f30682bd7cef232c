//! Tests of `beliefsteer::experiment::confusion`.

use beliefsteer::experiment::confusion::*;

/// Per step `(t, s, v)`: a speed sequence at positions 0.
fn speeds(v: &[f64]) -> Vec<(f64, f64, f64)> {
    v.iter()
        .enumerate()
        .map(|(i, &v)| (0.1 * i as f64, 0.0, v))
        .collect()
}

#[test]
fn the_oracle_splits_ties_and_matches_the_two_point_error_rate() {
    // Types 0 and 1 drove identically; type 2 far from both.
    let a = speeds(&[10.0; 20]);
    let far = speeds(&[20.0; 20]);
    let r = oracle_recall(&[&a, &a, &far], 5.0, (1.0, 0.1), 1, 0, 0);
    assert_eq!(r, [0.5, 0.5, 1.0]);
    let r = oracle_recall(&[&a, &a, &a], 5.0, (1.0, 0.1), 1, 0, 0);
    assert_eq!(r, [1.0 / 3.0; 3]);
    // Two sequences at a standardised distance of 2 (four steps 0.1 m/s apart, noise
    // 0.1 m/s): each is recognised with probability Phi(1) = 0.8413.
    let mut b = a.clone();
    for x in b.iter_mut().take(4) {
        x.2 += 0.1;
    }
    let r = oracle_recall(&[&a, &b, &far], 5.0, (1.0, 0.1), 1, 0, 0);
    // 400 draws: standard error 0.018.
    for x in &r[..2] {
        assert!((x - 0.8413).abs() < 0.06, "{r:?}");
    }
    assert_eq!(r[2], 1.0);
    // Only the steps up to `after` count: the difference at steps 0..4 is inside 0.25 s.
    let r = oracle_recall(&[&a, &b, &far], 0.25, (1.0, 0.1), 1, 0, 0);
    assert!(r[0] < 0.9 && r[0] > 0.6, "{r:?}");
}

//! Tests of `beliefsteer::steering::dense`.

use beliefsteer::steering::dense::*;

fn solve(
    p: Vec<f64>,
    q: &[f64],
    lower: &[f64],
    upper: &[f64],
    rows: &[f64],
    rhs: &[f64],
) -> (DenseStatus, Vec<f64>) {
    let n = q.len();
    let mut qp = DenseQp::new(n, p, 100);
    let st = qp.solve(&DenseProblem {
        q,
        lower,
        upper,
        rows,
        rhs,
    });
    (st, qp.solution().to_vec())
}

/// Solves the problem and checks that it is solved to `want` within `tol`.
fn solves_to(
    p: Vec<f64>,
    q: &[f64],
    bounds: (&[f64], &[f64]),
    rows: (&[f64], &[f64]),
    want: &[f64],
    tol: f64,
) {
    let (st, x) = solve(p, q, bounds.0, bounds.1, rows.0, rows.1);
    assert_eq!(st, DenseStatus::Solved);
    let err = x
        .iter()
        .zip(want)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < tol, "{x:?}, want {want:?}");
}

/// The four-row factor and forward solve give the same bits as one row at a time (the
/// plain algorithm, written out here), for every size around the groups of four.
#[test]
fn four_rows_at_a_time_are_one_row_at_a_time() {
    let plain_factor = |a: &mut [f64], n: usize| {
        for j in 0..n {
            let mut diag = a[j * n + j];
            for k in 0..j {
                diag -= a[j * n + k] * a[j * n + k];
            }
            let diag = diag.sqrt();
            a[j * n + j] = diag;
            for i in j + 1..n {
                let d = dot(&a[i * n..i * n + j], &a[j * n..j * n + j]);
                a[i * n + j] = (a[i * n + j] - d) / diag;
            }
        }
    };
    let plain_solve = |l: &[f64], n: usize, b: &mut [f64]| {
        for i in 0..n {
            let v = b[i] - dot(&l[i * n..i * n + i], &b[..i]);
            b[i] = v / l[i * n + i];
        }
        back_substitute(l, n, b);
    };
    // Any reproducible stream of numbers will do.
    let mut rng =
        beliefsteer::rng::CounterRng::new(7, 0, beliefsteer::rng::Stream::InitialCondition, 0);
    let mut next = || rng.uniform_in(-0.5, 0.5);
    for n in 1..=13 {
        // A = B B^T + n I, positive definite.
        let b: Vec<f64> = (0..n * n).map(|_| next()).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = dot(&b[i * n..(i + 1) * n], &b[j * n..(j + 1) * n]);
            }
            a[i * n + i] += n as f64;
        }
        let (mut fast, mut plain) = (a.clone(), a);
        assert!(cholesky(&mut fast, n));
        plain_factor(&mut plain, n);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast), bits(&plain), "factor, n = {n}");
        let rhs: Vec<f64> = (0..n).map(|_| next()).collect();
        let (mut x, mut y) = (rhs.clone(), rhs);
        cholesky_solve(&fast, n, &mut x);
        plain_solve(&plain, n, &mut y);
        assert_eq!(bits(&x), bits(&y), "solve, n = {n}");
    }
}

#[test]
fn cholesky_solves_a_known_system() {
    // A = [[4, 2], [2, 3]], b = [2, 1]: x = [0.5, 0].
    let mut a = vec![4.0, 0.0, 2.0, 3.0];
    assert!(cholesky(&mut a, 2));
    let mut b = vec![2.0, 1.0];
    cholesky_solve(&a, 2, &mut b);
    assert!((b[0] - 0.5).abs() < 1e-15 && b[1].abs() < 1e-15, "{b:?}");
    let mut not_pd = vec![1.0, 0.0, 2.0, 1.0];
    assert!(!cholesky(&mut not_pd, 2));
}

const INF: f64 = f64::INFINITY;
const FREE: (&[f64], &[f64]) = (&[-INF, -INF], &[INF, INF]);

/// min 1/2 |x|^2 - x0 - x1 s.t. x0 + x1 <= 1: x = (1/2, 1/2), by hand.
#[test]
fn one_binding_row() {
    let p = vec![1.0, 0.0, 0.0, 1.0];
    solves_to(
        p,
        &[-1.0, -1.0],
        FREE,
        (&[1.0, 1.0], &[1.0]),
        &[0.5, 0.5],
        1e-7,
    );
}

/// Bounds: min 1/2 (x - 3)^2 + 1/2 (y + 3)^2 on [-1, 1]^2 is the box's corner (1, -1).
#[test]
fn bounds_clip_the_minimiser() {
    let p = vec![1.0, 0.0, 0.0, 1.0];
    let boxed: (&[f64], &[f64]) = (&[-1.0, -1.0], &[1.0, 1.0]);
    solves_to(p, &[-3.0, 3.0], boxed, (&[], &[]), &[1.0, -1.0], 1e-7);
}

/// A linear cost on a variable that only the constraints hold (the QP's slack):
/// `min x0^2 / 2 + 5 s` s.t. `2 - x0 <= s` (i.e. `-x0 - s <= -2`), `s >= 0`. Stationarity:
/// `x0 = lambda`, `lambda <= 5`, and `x0 = 2` binds: `x = (2, 0)`. With the target beyond
/// what beta pays for (`x0 >= 8` would need `lambda = 8 > 5`): `x0 = 5`, `s = 3`.
#[test]
fn a_slack_with_a_linear_cost() {
    let slack: (&[f64], &[f64]) = (&[-INF, 0.0], &[INF, INF]);
    for (target, want) in [(2.0, [2.0, 0.0]), (8.0, [5.0, 3.0])] {
        let p = vec![1.0, 0.0, 0.0, 0.0];
        solves_to(
            p,
            &[0.0, 5.0],
            slack,
            (&[-1.0, -1.0], &[-target]),
            &want,
            1e-6,
        );
    }
}

#[test]
fn bad_data_is_a_status() {
    let (st, _) = solve(vec![1.0], &[f64::NAN], &[-1.0], &[1.0], &[], &[]);
    assert_eq!(st, DenseStatus::BadData);
    let (st, _) = solve(vec![1.0], &[0.0], &[1.0], &[-1.0], &[], &[]);
    assert_eq!(st, DenseStatus::BadData);
    // An indefinite Hessian with no constraint to hold it.
    let (st, _) = solve(
        vec![-1.0],
        &[0.0],
        &[f64::NEG_INFINITY],
        &[f64::INFINITY],
        &[],
        &[],
    );
    assert_eq!(st, DenseStatus::Numerical);
}

/// Equal bounds pin a variable.
#[test]
fn equal_bounds_pin_a_variable() {
    let (st, x) = solve(
        vec![2.0, 1.0, 1.0, 2.0],
        &[1.0, -1.0],
        &[0.25, -10.0],
        &[0.25, 10.0],
        &[],
        &[],
    );
    assert!(st.is_ok(), "{st:?}");
    // y minimises y^2 + 0.25 y - y: y = 0.375.
    assert!(
        (x[0] - 0.25).abs() < 1e-6 && (x[1] - 0.375).abs() < 1e-6,
        "{x:?}"
    );
}

//! Tests of `beliefsteer::steering::qp`.

use beliefsteer::rng::{CounterRng, Stream};
use beliefsteer::steering::qp::*;
use beliefsteer::vehicle::{PathControl, PathState};

fn weights() -> QpWeights {
    QpWeights {
        target_precision: [1.0 / 9.0, 1.0 / 2.25, 1.0 / 0.09, 4.0],
        rho_u: 0.01,
        rho_du: 0.1,
        beta: 5.0,
    }
}

fn data<'a>(nominal: &'a [PathControl], cvar: Option<(f64, &'a [PathControl])>) -> QpData<'a> {
    QpData {
        xi0: PathState {
            s: 0.0,
            s_dot: 8.0,
            d: 0.0,
            d_dot: 0.0,
        },
        target: [30.0, 10.0, 3.5, 0.0],
        u_prev: PathControl::default(),
        nominal,
        cvar,
        cvar_limit: 10.0,
        probe_grad: None,
        bounds: (-6.0, 3.0, 3.0),
        trust_region: 10.0,
    }
}

/// Without constraints binding, the QP's solution is the stationary point of its objective:
/// compare with the objective evaluated directly (no better point nearby).
#[test]
fn unconstrained_solution_is_the_minimiser() {
    let n = 30;
    let mut qp = SteeringQp::new(n, 0.1, weights(), 1);
    let nominal = vec![PathControl::default(); n];
    let sol = qp.solve(&data(&nominal, None));
    assert_eq!(sol.status, QpStatus::Solved);
    let d = data(&nominal, None);
    let j0 = qp.influence_cost(&d.xi0, &d.target, &d.u_prev, &sol.u);
    for t in [0, 7, 29] {
        for dir in [(1.0, 0.0), (0.0, 1.0)] {
            for h in [1e-3, -1e-3] {
                let mut v = sol.u.clone();
                v[t].a_s += h * dir.0;
                v[t].a_d += h * dir.1;
                assert!(qp.influence_cost(&d.xi0, &d.target, &d.u_prev, &v) >= j0 - 1e-9);
            }
        }
    }
    // It heads for the target: terminal mean closer than doing nothing.
    let m = qp.terminal_mean(&d.xi0, &sol.u);
    assert!((m[2] - 3.5).abs() < 0.5, "{m:?}");
    assert!((m[1] - 10.0).abs() < 1.0, "{m:?}");
}

/// A binding linearised CVaR constraint: with gradient g = 1 on the first 15 a_d and
/// CVaR(0) = 9, J_bar = 10, the plan must keep sum_{t<15} a_d <= 1 + sigma; with beta = 5 it
/// pays some slack only if that is cheaper. Re-solving with the same data gives the same answer (in-place updates).
#[test]
fn cvar_constraint_binds_and_updates_in_place() {
    let n = 30;
    let mut qp = SteeringQp::new(n, 0.1, weights(), 1);
    let nominal = vec![PathControl::default(); n];
    let grad: Vec<PathControl> = (0..n)
        .map(|t| PathControl {
            a_s: 0.0,
            a_d: if t < 15 { 1.0 } else { 0.0 },
        })
        .collect();
    let free = qp.solve(&data(&nominal, None));
    let sum_free: f64 = free.u[..15].iter().map(|c| c.a_d).sum();
    let bound = qp.solve(&data(&nominal, Some((9.0, &grad))));
    assert_eq!(bound.status, QpStatus::Solved);
    let sum: f64 = bound.u[..15].iter().map(|c| c.a_d).sum();
    assert!(sum_free > 1.5, "{sum_free}");
    assert!(
        sum <= 1.0 + bound.slack + 1e-6,
        "{sum} vs 1 + {}",
        bound.slack
    );
    let again = qp.solve(&data(&nominal, Some((9.0, &grad))));
    assert_eq!(again.u, bound.u);
    // Bounds hold.
    assert!(
        bound
            .u
            .iter()
            .all(|c| c.a_s >= -6.0 - 1e-7 && c.a_s <= 3.0 + 1e-7 && c.a_d.abs() <= 3.0 + 1e-7)
    );
}

/// Random per-step controls in `[-scale, scale]`.
fn controls(r: &mut CounterRng, n: usize, scale: f64) -> Vec<PathControl> {
    (0..n)
        .map(|_| PathControl {
            a_s: r.uniform_in(-scale, scale),
            a_d: r.uniform_in(-scale, scale),
        })
        .collect()
}

/// The dense solver against clarabel on random steering problems of the planners' shapes
/// (horizons, blocks, binding and slack CVaR rows, probing terms, tight and loose trust
/// regions, extra rows, sparse and dense): the same solutions and objectives.
#[test]
fn the_dense_solver_matches_clarabel() {
    let mut r = CounterRng::new(2026, 0, Stream::InitialCondition, 0);
    let (mut worst_u, mut worst_j, mut binding) = (0.0f64, 0.0f64, 0);
    for case in 0..400 {
        let n = [10, 30, 30, 17][case % 4];
        let block = [1, 3, 3, 5, 30][case % 5];
        let extra = [0, 0, 1, 4, 12][(case / 5) % 5];
        let w = QpWeights {
            target_precision: [
                r.uniform_in(0.01, 1.0),
                r.uniform_in(0.1, 2.0),
                r.uniform_in(1.0, 20.0),
                4.0,
            ],
            rho_u: r.uniform_in(0.005, 0.1),
            rho_du: r.uniform_in(0.05, 1.0),
            beta: r.uniform_in(1.0, 10.0),
        };
        let nominal = controls(&mut r, n, 2.0);
        let grad = controls(&mut r, n, if case % 3 == 0 { 0.0 } else { 5.0 });
        let probe = controls(&mut r, n, 0.3);
        let used = (0..extra).filter(|_| r.uniform() < 0.7).count();
        let rows: Vec<LinearRow> = (0..used)
            .map(|_| LinearRow {
                coeffs: controls(&mut r, n, 1.0),
                bound: r.uniform_in(-3.0, 3.0),
            })
            .collect();
        let xi0 = PathState {
            s: r.uniform_in(-20.0, 0.0),
            s_dot: r.uniform_in(0.0, 14.0),
            d: r.uniform_in(-0.5, 4.0),
            d_dot: r.uniform_in(-0.5, 0.5),
        };
        let d = QpData {
            xi0,
            target: [
                r.uniform_in(10.0, 60.0),
                r.uniform_in(0.0, 14.0),
                r.uniform_in(0.0, 3.5),
                0.0,
            ],
            u_prev: PathControl {
                a_s: r.uniform_in(-2.0, 2.0),
                a_d: r.uniform_in(-1.0, 1.0),
            },
            nominal: &nominal,
            cvar: (case % 3 != 0).then(|| (r.uniform_in(0.0, 30.0), grad.as_slice())),
            cvar_limit: 10.0,
            probe_grad: (case % 2 == 0).then_some(probe.as_slice()),
            bounds: (-6.0, 3.0, 2.5),
            trust_region: [0.05, 0.5, 1.5, 10.0][case % 4],
        };
        let mut dense = SteeringQp::with_rows(n, 0.1, w, block, extra);
        let mut clar =
            SteeringQp::with_rows(n, 0.1, w, block, extra).with_solver(QpSolver::Clarabel);
        let a = dense.solve_with_rows(&d, &rows);
        let b = clar.solve_with_rows(&d, &rows);
        assert_eq!(a.status, QpStatus::Solved, "case {case}: {:?}", b.status);
        assert_eq!(b.status, QpStatus::Solved, "case {case}");
        binding += usize::from(a.slack > 1e-6);
        let du =
            a.u.iter()
                .zip(&b.u)
                .map(|(x, y)| (x.a_s - y.a_s).abs().max((x.a_d - y.a_d).abs()))
                .fold(a.slack - b.slack, |m: f64, v| m.abs().max(v));
        // The objectives (the linear terms included) at both solutions.
        let objective = |u: &[PathControl], slack: f64| {
            let mut j = dense.influence_cost(&d.xi0, &d.target, &d.u_prev, u) + w.beta * slack;
            if let Some(g) = d.probe_grad {
                j += u
                    .iter()
                    .zip(g)
                    .map(|(c, g)| c.a_s * g.a_s + c.a_d * g.a_d)
                    .sum::<f64>();
            }
            j
        };
        let (ja, jb) = (objective(&a.u, a.slack), objective(&b.u, b.slack));
        let dj = (ja - jb).abs() / (1.0 + jb.abs());
        worst_u = worst_u.max(du);
        worst_j = worst_j.max(dj);
        // The objective is determined to the tolerance (1e-8 relative), the solution only
        // to what the curvature in its flattest direction (rho_u) makes of that.
        assert!(du < 1e-3, "case {case}: solutions differ by {du}");
        assert!(dj < 1e-7, "case {case}: objectives {ja} vs {jb}");
        // Each is within the gap tolerance (1e-8, absolute or relative to the QP's own
        // objective, which is J less its value at u = 0) of the optimum.
        let zero = vec![PathControl::default(); n];
        let qp_objective = jb - dense.influence_cost(&d.xi0, &d.target, &d.u_prev, &zero);
        assert!(
            ja <= jb + 2e-8 * (1.0 + qp_objective.abs()),
            "case {case}: {ja} worse than {jb} (QP objective {qp_objective})"
        );
        // The dense solution is feasible: bounds, trust region, CVaR and extra rows.
        let tol = 1e-7;
        for (t, c) in a.u.iter().enumerate() {
            let first = (t / block) * block;
            let last = (first + block).min(n);
            let mean = |f: fn(&PathControl) -> f64| {
                nominal[first..last].iter().map(f).sum::<f64>() / (last - first) as f64
            };
            let (ms, md) = (mean(|c| c.a_s), mean(|c| c.a_d));
            let tr = d.trust_region;
            let (s_hi, d_hi) = (3.0f64.min(ms + tr), 2.5f64.min(md + tr));
            let (s_lo, d_lo) = (
                (-6.0f64).max(ms - tr).min(s_hi),
                (-2.5f64).max(md - tr).min(d_hi),
            );
            assert!(
                c.a_s >= s_lo - tol && c.a_s <= s_hi + tol,
                "case {case} t {t}"
            );
            assert!(
                c.a_d >= d_lo - tol && c.a_d <= d_hi + tol,
                "case {case} t {t}"
            );
        }
        let row = |coeffs: &[PathControl]| -> f64 {
            coeffs
                .iter()
                .zip(&a.u)
                .map(|(g, c)| g.a_s * c.a_s + g.a_d * c.a_d)
                .sum()
        };
        if let Some((v, g)) = d.cvar {
            let lin = v + row(g)
                - g.iter()
                    .zip(&nominal)
                    .map(|(g, c)| g.a_s * c.a_s + g.a_d * c.a_d)
                    .sum::<f64>();
            assert!(
                lin <= d.cvar_limit + a.slack + 1e-6,
                "case {case}: CVaR row {lin}"
            );
        }
        for lr in &rows {
            assert!(
                row(&lr.coeffs) <= lr.bound + a.slack + 1e-6,
                "case {case}: extra row"
            );
        }
        assert!(dj < 1e-7, "case {case}: objectives {ja} vs {jb}");
    }
    // The cases exercise the slack.
    assert!(binding > 40, "{binding} cases with slack");
    eprintln!("dense vs clarabel: controls within {worst_u:.1e}, objectives {worst_j:.1e}");
}

#[test]
fn trust_region_limits_the_step() {
    let n = 10;
    let mut qp = SteeringQp::new(n, 0.1, weights(), 1);
    let nominal = vec![PathControl::default(); n];
    let mut d = data(&nominal, None);
    d.trust_region = 0.25;
    let sol = qp.solve(&d);
    assert!(sol.status.is_ok());
    assert!(
        sol.u
            .iter()
            .all(|c| c.a_s.abs() <= 0.25 + 1e-7 && c.a_d.abs() <= 0.25 + 1e-7)
    );
}

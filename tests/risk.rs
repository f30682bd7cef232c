//! The CPU reference evaluator: CVaR exactly as Eq. 6, exact pathwise gradients, and results
//! that do not depend on batching or threads.

use beliefsteer::belief::modes::ModeLibrary;
use beliefsteer::risk::rollout::worst_indices;
use beliefsteer::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluation, Evaluator, FastEvaluator, Request, RequestKey,
    RiskParams, Snapshot, tail_size,
};
use beliefsteer::scenario::{Interaction, Scenario, ScenarioKind};
use beliefsteer::vehicle::{PathControl, PathState};

fn evaluator(kind: ScenarioKind, params: RiskParams) -> CpuEvaluator {
    CpuEvaluator::for_scenario(
        &Scenario::builtin(kind),
        params,
        ModeLibrary::builtin(),
        0.95,
    )
}

fn snapshot(kind: ScenarioKind) -> Snapshot {
    let (ego, hs, hv) = match Scenario::builtin(kind).interaction() {
        // Ego on the ramp beside and slightly ahead of the human, drifting toward the lane.
        Interaction::Merge { .. } => (
            PathState {
                s: -10.0,
                s_dot: 9.0,
                d: 0.8,
                d_dot: 0.6,
            },
            -15.0,
            10.0,
        ),
        // Both about 1.5 s from the conflict zone.
        Interaction::Crossing { .. } => (
            PathState {
                s: -13.0,
                s_dot: 5.0,
                d: 0.0,
                d_dot: 0.0,
            },
            -11.0,
            6.0,
        ),
    };
    let third = 1.0 / 3.0;
    Snapshot {
        ego,
        human_s: hs,
        human_v: hv,
        human_v_ref: hv,
        pi: vec![0.5, 0.3, 0.2],
        w: vec![0.2, 0.5, 0.3, third, third, third, 0.6, 0.3, 0.1],
        filters: ModeLibrary::builtin().filters_init(hv, hv, 0.01),
    }
}

fn plan(n: usize, a_s: f64, a_d: f64) -> Vec<PathControl> {
    (0..n)
        .map(|t| PathControl {
            a_s: a_s * (1.0 - t as f64 / n as f64),
            a_d: if t < 12 { a_d } else { -a_d },
        })
        .collect()
}

fn key(request: u32) -> RequestKey {
    RequestKey {
        seed: 5,
        trial: 2,
        step: 7,
        request,
    }
}

fn eval(
    ev: &CpuEvaluator,
    snap: &Snapshot,
    mode: usize,
    u: &[PathControl],
    entropy: bool,
) -> Evaluation {
    ev.evaluate_one(&Request {
        snapshot: snap,
        mode,
        controls: u,
        key: key(mode as u32),
        cvar: Cvar::Gradient,
        entropy: if entropy {
            Entropy::Gradient
        } else {
            Entropy::Off
        },
    })
}

/// The central difference of `E[H]` with every control of `steps` moved together along one axis.
fn entropy_difference(
    ev: &CpuEvaluator,
    snap: &Snapshot,
    u: &[PathControl],
    steps: std::ops::Range<usize>,
    lateral: bool,
) -> f64 {
    let h = 1e-5;
    let at = |dx: f64| {
        let mut v = u.to_vec();
        for t in steps.clone() {
            if lateral {
                v[t].a_d += dx
            } else {
                v[t].a_s += dx
            }
        }
        eval(ev, snap, 0, &v, true).expected_entropy
    };
    (at(h) - at(-h)) / (2.0 * h)
}

/// The largest absolute component of a gradient.
fn largest_component(g: &[PathControl]) -> f64 {
    g.iter()
        .map(|g| g.a_s.abs().max(g.a_d.abs()))
        .fold(0.0, f64::max)
}

/// The gradient's `a_d` (lateral) or `a_s` component at step t.
fn component(g: &[PathControl], t: usize, lateral: bool) -> f64 {
    if lateral { g[t].a_d } else { g[t].a_s }
}

#[test]
fn tail_sizes() {
    assert_eq!(tail_size(0.05, 100), 5);
    assert_eq!(tail_size(0.07, 100), 7); // 0.07 * 100 = 7.000000000000001 in f64
    assert_eq!(tail_size(0.051, 100), 6);
    assert_eq!(tail_size(0.2, 1), 1);
    assert_eq!(tail_size(0.001, 100), 1);
    assert_eq!(tail_size(0.999, 10), 10);
}

#[test]
fn worst_indices_match_a_brute_force_sort_including_ties() {
    let costs: [f64; 8] = [3.0, 7.0, 7.0, 1.0, 9.0, 7.0, 0.5, 9.0];
    for m in 1..=costs.len() {
        let mut brute: Vec<usize> = (0..costs.len()).collect();
        brute.sort_by(|a, b| costs[*b].total_cmp(&costs[*a]).then(a.cmp(b)));
        brute.truncate(m);
        assert_eq!(worst_indices(&costs, m), brute, "m = {m}");
    }
}

#[test]
fn cvar_var_and_mean_against_brute_force() {
    for kind in ScenarioKind::PAPER {
        for (alpha, samples) in [(0.05, 100), (0.07, 100), (0.2, 37), (0.5, 1), (0.05, 1000)] {
            let params = RiskParams {
                alpha,
                samples,
                ..RiskParams::default()
            };
            let ev = evaluator(kind, params);
            let snap = snapshot(kind);
            let u = plan(30, 0.8, 0.5);
            for mode in [0, 4, 8] {
                let got = eval(&ev, &snap, mode, &u, false);
                // Brute force: every sample's cost, sorted descending.
                let costs = beliefsteer::risk::rollout::sample_costs(
                    &ev,
                    &Request {
                        snapshot: &snap,
                        mode,
                        controls: &u,
                        key: key(mode as u32),
                        cvar: Cvar::Gradient,
                        entropy: Entropy::Off,
                    },
                );
                let mut sorted = costs.clone();
                sorted.sort_by(|a, b| b.total_cmp(a));
                let m = tail_size(alpha, samples);
                let cvar = sorted[..m].iter().sum::<f64>() / m as f64;
                assert!(
                    (got.cvar - cvar).abs() <= 1e-12 * cvar.abs().max(1.0),
                    "{kind} {alpha} {samples}: {} vs {cvar}",
                    got.cvar
                );
                assert_eq!(got.var, sorted[m - 1]);
                let mean = costs.iter().sum::<f64>() / samples as f64;
                assert!((got.mean - mean).abs() <= 1e-12 * mean.abs().max(1.0));
                assert!(got.cvar >= got.mean - 1e-12 && got.cvar >= got.var);
                if samples == 1 {
                    assert_eq!(got.cvar, got.mean);
                }
            }
        }
    }
}

/// Central differences of CVaR with common random numbers: the worst set is fixed as long as
/// the step does not reorder the tail, which holds for h = 1e-5 here (checked by the VaR not
/// crossing another sample's cost).
#[test]
fn cvar_gradient_matches_central_differences() {
    for kind in ScenarioKind::PAPER {
        let ev = evaluator(kind, RiskParams::default());
        let snap = snapshot(kind);
        let u = plan(30, 0.8, 0.5);
        for mode in [0, 5, 8] {
            let got = eval(&ev, &snap, mode, &u, false);
            let scale = got
                .cvar_grad
                .iter()
                .map(|g| g.a_s.abs().max(g.a_d.abs()))
                .fold(0.0, f64::max);
            assert!(scale > 0.0, "{kind} mode {mode}: zero gradient");
            for t in [0, 3, 10, 29] {
                for lateral in [false, true] {
                    let h = 1e-5;
                    let at = |dx: f64| {
                        let mut v = u.clone();
                        if lateral {
                            v[t].a_d += dx
                        } else {
                            v[t].a_s += dx
                        }
                        eval(&ev, &snap, mode, &v, false).cvar
                    };
                    let fd = (at(h) - at(-h)) / (2.0 * h);
                    let g = if lateral {
                        got.cvar_grad[t].a_d
                    } else {
                        got.cvar_grad[t].a_s
                    };
                    assert!(
                        (g - fd).abs() <= 1e-5 * scale + 1e-6 * fd.abs(),
                        "{kind} mode {mode} t {t} lateral {lateral}: {g} vs {fd} (scale {scale})"
                    );
                }
            }
        }
    }
}

#[test]
fn expected_entropy_and_its_gradient() {
    for kind in ScenarioKind::PAPER {
        let ev = evaluator(kind, RiskParams::default());
        let snap = snapshot(kind);
        let u = plan(30, 0.8, 0.5);
        let got = eval(&ev, &snap, 0, &u, true);
        // The value alone is the same number, bit for bit, with no gradient.
        let value = ev.evaluate_one(&Request {
            snapshot: &snap,
            mode: 0,
            controls: &u,
            key: key(0),
            cvar: Cvar::Off,
            entropy: Entropy::Value,
        });
        assert_eq!(
            value.expected_entropy.to_bits(),
            got.expected_entropy.to_bits()
        );
        assert!(value.entropy_grad.is_empty() && value.cvar.is_nan());
        let prior_h = {
            let h = |p: &[f64]| {
                -p.iter()
                    .filter(|x| **x > 0.0)
                    .map(|x| x * x.ln())
                    .sum::<f64>()
            };
            h(&snap.pi) + h(&snap.w[0..3]) + h(&snap.w[3..6]) + h(&snap.w[6..9])
        };
        assert!(got.expected_entropy.is_finite() && got.expected_entropy > 0.0);
        // Bounded by the maximum entropy log 3 + 3 log 3.
        assert!(
            got.expected_entropy <= 4.0 * 3f64.ln() + 1e-9,
            "{}",
            got.expected_entropy
        );
        println!(
            "{kind}: prior H {prior_h:.4}, E[H] after 5 steps {:.4}",
            got.expected_entropy
        );
        assert_eq!(got.entropy_grad.len(), 30);
        assert!(
            got.entropy_grad[5..]
                .iter()
                .all(|g| g.a_s == 0.0 && g.a_d == 0.0)
        );
        let scale = largest_component(&got.entropy_grad);
        assert!(scale > 0.0);
        for t in 0..5 {
            for lateral in [false, true] {
                let fd = entropy_difference(&ev, &snap, &u, t..t + 1, lateral);
                let g = component(&got.entropy_grad, t, lateral);
                assert!(
                    (g - fd).abs() <= 1e-6 * scale.max(1e-3) + 1e-6 * fd.abs(),
                    "{kind} t {t} lateral {lateral}: {g} vs {fd}"
                );
            }
        }
    }
}

#[test]
fn results_do_not_depend_on_batching_or_threads() {
    let ev = evaluator(ScenarioKind::MERGE, RiskParams::default());
    let snaps: Vec<Snapshot> = (0..6)
        .map(|k| {
            let mut s = snapshot(ScenarioKind::MERGE);
            s.ego.s += k as f64;
            s
        })
        .collect();
    let plans: Vec<Vec<PathControl>> = (0..6).map(|k| plan(30, 0.2 * k as f64, 0.3)).collect();
    let requests: Vec<Request<'_>> = (0..54)
        .map(|i| Request {
            snapshot: &snaps[i % 6],
            mode: i % 9,
            controls: &plans[i / 9],
            key: RequestKey {
                seed: 1,
                trial: (i % 6) as u32,
                step: 3,
                request: (i % 9) as u32,
            },
            cvar: if i % 5 != 1 {
                Cvar::Gradient
            } else {
                Cvar::Off
            },
            entropy: match i % 8 {
                0 => Entropy::Gradient,
                4 => Entropy::Value,
                _ => Entropy::Off,
            },
        })
        .collect();
    let mut whole = Vec::new();
    ev.evaluate(&requests, &mut whole);
    // Split into uneven batches, one by one, and on a one-thread pool.
    let mut split = Vec::new();
    for chunk in requests.chunks(7) {
        let mut part = Vec::new();
        ev.evaluate(chunk, &mut part);
        split.extend(part);
    }
    let single: Vec<Evaluation> = requests.iter().map(|r| ev.evaluate_one(r)).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut one_thread = Vec::new();
    pool.install(|| ev.evaluate(&requests, &mut one_thread));
    // Bit-for-bit (compared through Debug, since NaN != NaN for the requests without entropy).
    let show = |v: &Vec<Evaluation>| format!("{v:?}");
    assert_eq!(show(&whole), show(&split));
    assert_eq!(show(&whole), show(&single));
    assert_eq!(show(&whole), show(&one_thread));
}

/// With the covariance-steering SDP's feedback gains, the rollouts' spread is steered: the
/// gradient stays exact (the deviation from the mean does not depend on the plan), and a plan
/// that brushes past the human has a lower CVaR than in open loop.
#[test]
fn feedback_gains_keep_gradients_exact_and_tighten_the_tail() {
    let base = evaluator(ScenarioKind::MERGE, RiskParams::default());
    let p = RiskParams::default();
    let problem = beliefsteer::planner::ours::feedback_problem(
        base.dt,
        p.horizon,
        p.process_noise,
        [0.3, 0.3, 0.1, 0.1],
    );
    let sol = beliefsteer::steering::covsteer::solve(&problem).unwrap();
    assert!(sol.is_solved(), "{}", sol.status);
    let gains: Vec<[[f64; 4]; 2]> = sol
        .gains
        .iter()
        .map(|k| std::array::from_fn(|r| std::array::from_fn(|c| k[(r, c)])))
        .collect();
    let ev = CpuEvaluator {
        feedback: Some(gains),
        ..base.clone()
    };
    let snap = snapshot(ScenarioKind::MERGE);
    let u = plan(30, 0.8, 0.5);
    let closed = eval(&ev, &snap, 4, &u, false);
    let open = eval(&base, &snap, 4, &u, false);
    println!(
        "CVaR open loop {:.3}, with feedback {:.3}",
        open.cvar, closed.cvar
    );
    assert!(closed.cvar < open.cvar);
    let scale = closed
        .cvar_grad
        .iter()
        .map(|g| g.a_s.abs().max(g.a_d.abs()))
        .fold(0.0, f64::max);
    for t in [0, 9, 20] {
        let h = 1e-5;
        let at = |dx: f64| {
            let mut v = u.clone();
            v[t].a_d += dx;
            eval(&ev, &snap, 4, &v, false).cvar
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        assert!(
            (closed.cvar_grad[t].a_d - fd).abs() <= 1e-5 * scale + 1e-6 * fd.abs(),
            "t {t}: {} vs {fd}",
            closed.cvar_grad[t].a_d
        );
    }
}

/// The rollouts draw each sample's target speed from the belief's posterior over the mode's
/// `v*` (its filter's `N(vt, p11)`), exactly where a prior `N(v_ref + mu, Sigma)` with the same
/// mean and variance would put it: a library whose priors are the posteriors, with no filters,
/// gives the same numbers bit for bit (values chosen so that `v_ref + (vt - v_ref)` is exact).
#[test]
fn rollouts_draw_the_target_speed_from_the_posterior() {
    for kind in ScenarioKind::PAPER {
        let mut snap = snapshot(kind);
        snap.human_v_ref = 6.0;
        let (vt, p11) = (0.5, 0.25);
        for f in &mut snap.filters {
            f.vt = vt;
            f.p11 = p11;
        }
        let mut prior_lib = ModeLibrary::builtin();
        for i in &mut prior_lib.intents {
            for m in &mut i.modes {
                m.target_speed = [vt - 6.0, p11];
            }
        }
        let mut bare = snap.clone();
        bare.filters.clear();
        let posterior = evaluator(kind, RiskParams::default());
        let prior = CpuEvaluator {
            library: prior_lib,
            ..posterior.clone()
        };
        let u = plan(30, 1.0, 0.4);
        for mode in [0, 4, 8] {
            let a = eval(&posterior, &snap, mode, &u, false);
            let b = eval(&prior, &bare, mode, &u, false);
            assert_eq!(a.cvar.to_bits(), b.cvar.to_bits(), "{kind:?} mode {mode}");
            assert_eq!(a.mean.to_bits(), b.mean.to_bits(), "{kind:?} mode {mode}");
            assert_eq!(a.cvar_grad, b.cvar_grad, "{kind:?} mode {mode}");
        }
    }
}

/// At the crossing, a human the belief has seen standing (posterior target speed about zero) is
/// predicted to stay put: driving through the zone in front of it is far less risky than
/// against the same human predicted from its mode's prior target speed.
#[test]
fn a_human_seen_standing_is_predicted_to_stand() {
    let kind = ScenarioKind::INTERSECTION;
    let ev = evaluator(kind, RiskParams::default());
    let mut prior = snapshot(kind);
    prior.human_s = -9.0;
    prior.human_v = 0.0;
    prior.human_v_ref = 6.0;
    prior.filters = ev.library.filters_init(0.0, 6.0, 0.01);
    let mut standing = prior.clone();
    for f in &mut standing.filters {
        f.vt = 0.0;
        f.p11 = 0.01;
    }
    let u = plan(30, 1.5, 0.0);
    for mode in 0..ev.library.num_modes() {
        let a = eval(&ev, &standing, mode, &u, false);
        let b = eval(&ev, &prior, mode, &u, false);
        assert!(
            a.cvar < 0.5 * b.cvar,
            "mode {mode}: standing {} against prior {}",
            a.cvar,
            b.cvar
        );
    }
}

/// The crossing's step cost is built from the footprints' overlap with the conflict square: a
/// human standing short of the square costs a passing ego next to nothing however close it
/// stands, and the cost is the clearance's exponential once both cars overlap the square.
#[test]
fn the_crossing_cost_counts_only_cars_that_overlap_the_conflict_square() {
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    let Interaction::Crossing {
        ego_zone,
        human_zone,
    } = sc.interaction()
    else {
        panic!("the intersection is a crossing");
    };
    let c = beliefsteer::risk::CostParams::default();
    let (l, w) = (sc.footprint.length, sc.footprint.width);
    let ce = 0.5 * (ego_zone.0 + ego_zone.1);
    let ch = 0.5 * (human_zone.0 + human_zone.1);
    let cost = |se: f64, sh: f64| c.step_cost(&sc.interaction(), l, w, &[se, 5.0, 0.0, 0.0], sh);
    let clearance = |se: f64, sh: f64| {
        ((se - ce).powi(2) + (sh - ch).powi(2) + c.smoothing.powi(2)).sqrt() - 0.5 * (l + w)
    };
    // The human standing 0.5, 1 and 2 m short of the square, the ego in its middle.
    for short in [0.5, 1.0, 2.0] {
        let sh = human_zone.0 - short;
        let unweighted = ((c.safe_gap - clearance(ce, sh)) / c.scale).exp();
        assert!(
            cost(ce, sh) < 0.05 * unweighted && cost(ce, sh) < 0.1,
            "{short} m short: {} (clearance term {unweighted})",
            cost(ce, sh)
        );
    }
    // The ego waiting 1 m short of its zone while the human crosses its middle.
    assert!(cost(ego_zone.0 - 1.0, ch) < 0.01);
    // Both in the middle of their zones: the weight is 1 up to the logistic tails.
    let both = ((c.safe_gap - clearance(ce, ch)) / c.scale).exp();
    assert!(
        (cost(ce, ch) / both - 1.0).abs() < 1e-6,
        "{} vs {both}",
        cost(ce, ch)
    );
    // At an entry the car counts half.
    let at_entry = ((c.safe_gap - clearance(ce, human_zone.0)) / c.scale).exp();
    assert!((cost(ce, human_zone.0) / at_entry - 0.5).abs() < 1e-6);
}

/// With the lookahead's controls in blocks, the gradient is the exact derivative along each
/// block's direction (all its controls moved together), spread evenly over the block: a central
/// difference moving a whole block agrees with the block's summed gradient.
#[test]
fn the_blocked_entropy_gradient_is_exact_along_each_block() {
    for kind in ScenarioKind::PAPER {
        let params = RiskParams {
            entropy_lookahead: 23,
            entropy_block: 3,
            ..RiskParams::default()
        };
        let ev = evaluator(kind, params);
        let snap = snapshot(kind);
        let u = plan(30, 0.8, 0.5);
        let got = eval(&ev, &snap, 0, &u, true);
        assert!(
            got.entropy_grad[23..]
                .iter()
                .all(|g| *g == PathControl::default())
        );
        let scale = largest_component(&got.entropy_grad);
        assert!(scale > 0.0);
        // Blocks [0, 3), [3, 6), ..., [21, 23) (the last one shorter).
        for b in 0..8 {
            let steps = 3 * b..(3 * b + 3).min(23);
            // Every control of the block carries the same share.
            for t in steps.clone() {
                assert_eq!(got.entropy_grad[t], got.entropy_grad[steps.start]);
            }
            for lateral in [false, true] {
                let fd = entropy_difference(&ev, &snap, &u, steps.clone(), lateral);
                let g: f64 = steps
                    .clone()
                    .map(|t| component(&got.entropy_grad, t, lateral))
                    .sum();
                assert!(
                    (g - fd).abs() <= 1e-6 * scale.max(1e-3) + 1e-6 * fd.abs(),
                    "{kind} block {b} lateral {lateral}: {g} vs {fd}"
                );
            }
        }
    }
}

/// `Cvar::Value` gives the same CVaR, VaR and mean as `Cvar::Gradient`, bit for bit, and no
/// gradient, on both CPU evaluators (the planner asks for the values alone where it only scores a
/// plan).
#[test]
fn cvar_values_alone_are_those_with_the_gradient() {
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let reference = evaluator(kind, RiskParams::default());
        let fast = FastEvaluator::new(reference.clone());
        let snap = snapshot(kind);
        let u = plan(30, 0.8, 0.2);
        for mode in [0, 4, 8] {
            let request = |cvar| Request {
                snapshot: &snap,
                mode,
                controls: &u,
                key: key(mode as u32),
                cvar,
                entropy: Entropy::Off,
            };
            let both = [
                (
                    reference.evaluate_one(&request(Cvar::Gradient)),
                    reference.evaluate_one(&request(Cvar::Value)),
                ),
                (
                    fast.evaluate_one(&request(Cvar::Gradient)),
                    fast.evaluate_one(&request(Cvar::Value)),
                ),
            ];
            for (with, alone) in both {
                assert!(with.cvar.is_finite() && with.cvar_grad.len() == 30);
                assert!(largest_component(&with.cvar_grad) > 0.0);
                assert_eq!(
                    [with.mean, with.var, with.cvar].map(f64::to_bits),
                    [alone.mean, alone.var, alone.cvar].map(f64::to_bits),
                    "{kind:?} mode {mode}"
                );
                assert!(alone.cvar_grad.is_empty());
            }
        }
    }
}

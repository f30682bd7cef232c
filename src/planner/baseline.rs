//! What the three baselines (`ap-ih`, `cc-mpc`, `ap-mp`) share with each other and with `ours`.
//!
//! Every baseline runs in the same world, against the same human, with the same information as
//! `ours`: the ego's own path-frame state and the interacting human's noisy `(s, v)`. They reuse
//! the engine's machinery rather than their own copies of it:
//!
//! * the belief: [`crate::belief::BeliefTracker`] over the shipped mode library (`cc-mpc`) or
//!   its flattened version, one mode per intent ([`ModeLibrary::flattened`](crate::belief::ModeLibrary::flattened): `ap-ih`, `ap-mp`),
//!   updated by Algorithm 1 from every mode's Kalman-filter likelihood;
//! * the prediction: each mode's response model (`crate::belief::modes`) run forward from the
//!   mode's filter along the ego's plan, as a Gaussian over the human's position and speed
//!   ([`predict_human`]);
//! * the plan: the steering QP of [`crate::steering::qp`] (J_influence toward a mode's ego
//!   target, smoothness, bounds, trust region), with the baselines' constraints as extra soft
//!   linear rows ([`LinearRow`]) on the path-frame model, which is linear, so the ego's part of
//!   every constraint is exact and only the human's prediction is fixed at the nominal plan;
//! * the targets: [`mode_target`](super::mpc::mode_target), the rule of `ours` (the mode's `ego_target` placed ahead of or
//!   behind the human's predicted position, or past / before the conflict zone), with one
//!   addition for planners that follow a single mode's target rather than a mixture: in the
//!   merge a "behind" target the ego can no longer drop back to (braking at 60% of its limit over
//!   the horizon) becomes the "ahead" one, the mirror image of `ours`' test that turns an
//!   unreachable "ahead" into "behind". (Mixing lets `ours` average such a target away; a single
//!   goal would have the ego stop in the lane in front of the human, waiting to get behind it.
//!   On the tuning seeds this took `ap-ih` from 25 to 29 merges of 30.)
//!
//! **Clearance** ([`clearance_at`]). The footprints collide only when they overlap along both
//! axes, so the clearance is a disjunction, linearised by its branch that is best satisfied at the
//! nominal plan (the usual sequential-convex treatment of a non-convex keep-out set, conservative:
//! meeting the chosen branch implies clearance):
//!
//! * merge: the ego `L + m + k sd` ahead of the human's predicted position (or as far behind it),
//!   or laterally out of the main lane (centre at most `d_lane - W - m_lat - k sd_d`, with
//!   `m_lat` = [`LATERAL_MARGIN`]);
//! * crossing: nothing while the human's prediction is at least `H + m + k sd_h` from the
//!   conflict square's centre along its lane (`H = (L + W) / 2`), otherwise the ego at least as
//!   far past the square's centre (or as far before it).
//!
//! Which side (ahead or behind, through first or waiting) is chosen once per prediction for the
//! whole horizon from the nominal plan ([`side_of`]), so that the rows of different steps never
//! ask for contradictory things (before the square at one step and past it at the next).
//!
//! `m` is a deterministic margin and `k sd` a tightening by the clearance's predicted standard
//! deviation (`k = 0` for `ap-ih`, the Gaussian CVaR factor of [`gaussian_cvar_factor`] for
//! `cc-mpc`).
//!
//! A baseline whose solves all fail falls back to braking in its lane ([`fallback`](super::mpc::fallback)), as `ours`
//! does, and says why. What every planner shares (the scenario setting, the fallback, the warm
//! start, the targets, the per-mode QP, the parameter checks) is the shared MPC core,
//! [`super::mpc`].

use super::mpc::Setting;
use crate::belief::modes::{FeatureParams, Interaction, Mode, ModeFilter};
use crate::steering::qp::LinearRow;
use crate::vehicle::{PathControl, PathState};

/// Lateral margin (m) of the merge's "out of the lane" branch.
pub const LATERAL_MARGIN: f64 = 0.2;

/// The open-loop variances of the ego's `(s, d)` at states `0..=n` under the evaluator's process
/// noise (`w_t = (n_s z1, n_sd z1, n_d z2, n_dd z2)` per step, `crate::risk`), from a known
/// state: `Sigma_{t+1} = A Sigma_t A^T + w w^T` per axis (Eq. 10; independent of the plan).
pub fn ego_variance(n: usize, dt: f64, process_noise: [f64; 4]) -> Vec<(f64, f64)> {
    let step = |p: [f64; 3], np: f64, nv: f64| {
        // p = (var pos, cov, var vel)
        let (pp, pv, vv) = (p[0], p[1], p[2]);
        [
            pp + 2.0 * dt * pv + dt * dt * vv + np * np,
            pv + dt * vv + np * nv,
            vv + nv * nv,
        ]
    };
    let (mut s, mut d) = ([0.0; 3], [0.0; 3]);
    let mut out = Vec::with_capacity(n + 1);
    out.push((0.0, 0.0));
    for _ in 0..n {
        s = step(s, process_noise[0], process_noise[1]);
        d = step(d, process_noise[2], process_noise[3]);
        out.push((s[0], d[0]));
    }
    out
}

/// A mode's Gaussian prediction of the human at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanPrediction {
    /// Mean position along its lane (m) and speed (m/s).
    pub s: f64,
    pub v: f64,
    /// Variances of the position (m^2) and the speed (m^2/s^2).
    pub var_s: f64,
    pub var_v: f64,
}

/// Mode `mode`'s prediction of the human at the ego's states `ego[0..]` (index 0 is now), from
/// its Kalman filter over `(v, v*)` and the observed position `s0` (variance `var_s0`): the
/// linear-Gaussian state `(s, v, v*)` propagated by the mode's response model
/// `v' = v + dt (kv (v* - v) + kp phi) + dt e`, `s' = s + dt (v + v') / 2`, with the pressure
/// `phi` at the ego's state and the human's mean (the mean speed is floored at zero; the
/// covariance is the linear model's).
pub fn predict_human(
    mode: &Mode,
    filter: &ModeFilter<f64>,
    s0: f64,
    var_s0: f64,
    features: &FeatureParams,
    interaction: &Interaction,
    ego: &[[f64; 4]],
    dt: f64,
) -> Vec<HumanPrediction> {
    let (kv, kp) = (mode.speed_gain, mode.pressure_gain);
    let f00 = 1.0 - kv * dt;
    let f01 = kv * dt;
    let q = (mode.accel_sd * dt).powi(2);
    // Mean (s, v, v*) and the covariance's upper triangle.
    let (mut s, mut v, vt) = (s0, filter.v, filter.vt);
    let mut p = [
        [var_s0, 0.0, 0.0],
        [0.0, filter.p00, filter.p01],
        [0.0, filter.p01, filter.p11],
    ];
    // x' = F x + c, F = [[1, a, b], [0, f00, f01], [0, 0, 1]].
    let a = 0.5 * dt * (1.0 + f00);
    let b = 0.5 * dt * f01;
    let fm = [[1.0, a, b], [0.0, f00, f01], [0.0, 0.0, 1.0]];
    let g = [0.5 * dt, 1.0, 0.0];
    let mut out = Vec::with_capacity(ego.len());
    out.push(HumanPrediction {
        s,
        v,
        var_s: p[0][0],
        var_v: p[1][1],
    });
    for x in ego.iter().take(ego.len().saturating_sub(1)) {
        let phi: f64 = features.pressure(interaction, x, s, v);
        let v1 = (f00 * v + f01 * vt + kp * phi * dt).max(0.0);
        s += 0.5 * dt * (v + v1);
        v = v1;
        // P' = F P F^T + q g g^T.
        let mut fp = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                fp[r][c] = (0..3).map(|k| fm[r][k] * p[k][c]).sum();
            }
        }
        let mut np = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                np[r][c] = (0..3).map(|k| fp[r][k] * fm[c][k]).sum::<f64>() + q * g[r] * g[c];
            }
        }
        p = np;
        out.push(HumanPrediction {
            s,
            v,
            var_s: p[0][0].max(0.0),
            var_v: p[1][1].max(0.0),
        });
    }
    out
}

/// The margins of a clearance constraint (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearanceSpec {
    /// `m` (m).
    pub margin: f64,
    /// `k`, multiplying the clearance's predicted standard deviation.
    pub tightening: f64,
}

/// The coefficient of `a_{s,k}` (or `a_{d,k}`) in the position after `t` steps: `dt^2 (t - k - 1/2)`
/// for `k < t`.
fn position_gain(t: usize, k: usize, dt: f64) -> f64 {
    if k < t {
        dt * dt * ((t - 1 - k) as f64 + 0.5)
    } else {
        0.0
    }
}

/// Which side of the human the ego's clearance constraints keep it on, for one prediction over
/// the whole horizon (so that the rows of different steps never contradict each other).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Merge: ahead of the human. Crossing: through the square before it.
    Ahead,
    /// Merge: behind it. Crossing: waiting before the square while it is there.
    Behind,
}

/// The side the nominal ego plan `ego[0..=N]` takes with respect to the prediction `pred`
/// (module docs): merge, the side it ends the horizon on; crossing, `Ahead` when the ego has
/// reached the square's centre by the first step at which the human's prediction comes within
/// the margin of the square, else `Behind`.
pub fn side_of(
    setting: &Setting,
    spec: &ClearanceSpec,
    ego: &[[f64; 4]],
    pred: &[HumanPrediction],
) -> Side {
    let n = ego.len().min(pred.len());
    if n == 0 {
        return Side::Ahead;
    }
    match setting.interaction {
        Interaction::Merge { .. } => {
            if ego[n - 1][0] >= pred[n - 1].s {
                Side::Ahead
            } else {
                Side::Behind
            }
        }
        Interaction::Crossing {
            ego_zone,
            human_zone,
        } => {
            let half = 0.5 * (setting.length + setting.width);
            let ce = 0.5 * (ego_zone.0 + ego_zone.1);
            let ch = 0.5 * (human_zone.0 + human_zone.1);
            let first = (0..n).find(|&t| {
                (pred[t].s - ch).abs() - half - spec.margin - spec.tightening * pred[t].var_s.sqrt()
                    < 0.0
            });
            match first {
                Some(t) if ego[t][0] < ce => Side::Behind,
                _ => Side::Ahead,
            }
        }
    }
}

/// The linearised clearance at state `t` on side `side` (module docs): the chosen branch's
/// margin-adjusted clearance at the nominal ego state `ego_t` (>= 0: met), and the row that keeps
/// it (`None` when the branch does not involve the ego: the crossing human is clear of the square
/// on its own). `xi0` is the ego's state now, `var_t` the ego's `(s, d)` variances at `t`.
pub fn clearance_at(
    setting: &Setting,
    spec: &ClearanceSpec,
    xi0: &PathState,
    t: usize,
    ego_t: &[f64; 4],
    var_t: (f64, f64),
    pred: &HumanPrediction,
    side: Side,
) -> (f64, Option<LinearRow>) {
    let dt = setting.dt;
    let (m, k) = (spec.margin, spec.tightening);
    // A row `sign * pos_axis(t) <= limit` over the controls before t.
    let row = |axis: usize, sign: f64, limit: f64| {
        let free = if axis == 0 {
            xi0.s + t as f64 * dt * xi0.s_dot
        } else {
            xi0.d + t as f64 * dt * xi0.d_dot
        };
        let coeffs = (0..t)
            .map(|j| {
                let g = sign * position_gain(t, j, dt);
                if axis == 0 {
                    PathControl { a_s: g, a_d: 0.0 }
                } else {
                    PathControl { a_s: 0.0, a_d: g }
                }
            })
            .collect();
        LinearRow {
            coeffs,
            bound: limit - sign * free,
        }
    };
    let (len, wid) = (setting.length, setting.width);
    match setting.interaction {
        Interaction::Merge { line_d, .. } => {
            let sd_long = (var_t.0 + pred.var_s).sqrt();
            let sd_lat = var_t.1.sqrt();
            let need = len + m + k * sd_long;
            let (long, long_row) = match side {
                Side::Ahead => (ego_t[0] - pred.s - need, row(0, -1.0, -(pred.s + need))),
                Side::Behind => (pred.s - ego_t[0] - need, row(0, 1.0, pred.s - need)),
            };
            let d_max = 2.0 * line_d - wid - LATERAL_MARGIN - k * sd_lat;
            let lateral = d_max - ego_t[2];
            if lateral >= long {
                (lateral, Some(row(2, 1.0, d_max)))
            } else {
                (long, Some(long_row))
            }
        }
        Interaction::Crossing {
            ego_zone,
            human_zone,
        } => {
            let half = 0.5 * (len + wid);
            let (ce, ch) = (
                0.5 * (ego_zone.0 + ego_zone.1),
                0.5 * (human_zone.0 + human_zone.1),
            );
            let human = (pred.s - ch).abs() - half - m - k * pred.var_s.sqrt();
            if human >= 0.0 {
                return (human, None);
            }
            let need = half + m + k * var_t.0.sqrt();
            match side {
                Side::Behind => (ce - need - ego_t[0], Some(row(0, 1.0, ce - need))),
                Side::Ahead => (ego_t[0] - ce - need, Some(row(0, -1.0, -(ce + need)))),
            }
        }
    }
}

/// Clearance rows of one prediction along the nominal ego states `ego[0..=N]` at the states
/// `steps`, on the side the nominal takes ([`side_of`]): pushes the rows into `rows` (when given)
/// and returns the smallest margin-adjusted clearance at the nominal over those states.
pub fn clearance_rows(
    setting: &Setting,
    spec: &ClearanceSpec,
    xi0: &PathState,
    ego: &[[f64; 4]],
    ego_var: &[(f64, f64)],
    pred: &[HumanPrediction],
    steps: &[usize],
    mut rows: Option<&mut Vec<LinearRow>>,
) -> f64 {
    let side = side_of(setting, spec, ego, pred);
    let mut worst = f64::INFINITY;
    for &t in steps {
        if t >= ego.len() || t >= pred.len() {
            continue;
        }
        let var = ego_var.get(t).copied().unwrap_or((0.0, 0.0));
        let (c, row) = clearance_at(setting, spec, xi0, t, &ego[t], var, &pred[t], side);
        worst = worst.min(c);
        if let (Some(r), Some(rows)) = (row, rows.as_deref_mut()) {
            rows.push(r);
        }
    }
    worst
}

/// The states at which constraints are imposed: `stride, 2 stride, ...` up to `n`, and `n`.
pub fn checked_steps(n: usize, stride: usize) -> Vec<usize> {
    let stride = stride.max(1);
    let mut v: Vec<usize> = (1..=n).filter(|t| t % stride == 0).collect();
    if n > 0 && v.last() != Some(&n) {
        v.push(n);
    }
    v
}

/// The number of rows a QP needs for `modes` predictions over a horizon of `n` steps.
pub fn rows_needed(n: usize, stride: usize, modes: usize) -> usize {
    checked_steps(n, stride).len() * modes
}

/// `Phi^-1(p)`, the standard normal quantile, for `p` in (0, 1): Acklam's rational
/// approximation (relative error below 1.2e-9); +-infinity at 0 and 1, NaN outside.
pub fn normal_quantile(p: f64) -> f64 {
    if p.is_nan() || !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    if p == 0.0 {
        return f64::NEG_INFINITY;
    }
    if p == 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let lo = 0.02425;
    if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// The standard normal density.
pub fn normal_pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The Gaussian CVaR factor `phi(Phi^-1(1 - eps)) / eps`: for `X ~ N(mu, sd^2)`,
/// `CVaR_eps(X) = mu + sd phi(Phi^-1(1 - eps)) / eps` (the mean of the worst `eps` tail), so a
/// constraint `mu + factor sd <= 0` bounds the tail's mean, and with it the chance
/// `P(X > 0) <= eps`. NaN unless `eps` is in (0, 1).
pub fn gaussian_cvar_factor(eps: f64) -> f64 {
    if !(eps > 0.0 && eps < 1.0) {
        return f64::NAN;
    }
    normal_pdf(normal_quantile(1.0 - eps)) / eps
}

//! Identifying the policy library ([`crate::belief::policy`]): each type's setting of the
//! driver (risk bounds and preferred-speed offset) by maximum likelihood on episodes of that type
//! against the persistently exciting ego ([`super::identify::ExcitingEgo`]), on a training seed.
//!
//! **The objective** of a type is the sum, over its training episodes in the scenarios given (the
//! command fits each scenario on its own, since the scenarios' drivers need not share settings),
//! of the log-likelihood that a [`PolicyBelief`] with the setting as its one hypothesis gives the
//! observed positions and speeds: the shadow driver at that setting, run from what the ego sees,
//! filtered as the belief filters it. The exciting ego never reads the human, so the episodes do
//! not depend on the setting, and one run scores every setting of a batch at once (a belief with
//! one hypothesis per setting).
//!
//! **The search** (the likelihood is piecewise smooth in the settings, with jumps where a replan
//! moves by a step, so it is searched, not differentiated):
//! 1. a grid of 6 x 6 x 6 settings, `risk_lower` in {0.04, 0.1, 0.18, 0.28, 0.4, 0.55},
//!    `risk_upper` in {0.25, 0.4, 0.55, 0.7, 0.85, 0.97} (pairs with `upper <= lower` left out)
//!    and `speed_offset` in {-1.5, -0.5, 0.5, 1.5, 2.5, 3.5} m/s;
//! 2. a pattern search from the grid's best: the six neighbours at steps of (0.03, 0.06, 0.4),
//!    moving to the best that improves the objective, halving the steps when none does, until
//!    they have been halved four times or after 30 rounds.
//!
//! The fit is deterministic: episodes run in parallel and their sums are added in trial order.

use super::confusion::PolicyFollower;
use super::identify::{ExcitingEgo, with_type};
use crate::belief::policy::{PolicyBelief, PolicySetting};
use crate::episode::{Recorder, StepRecord, run_episode};
use crate::human::HumanType;
use crate::scenario::Scenario;
use rayon::prelude::*;

/// How the policy fit runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyFitOptions {
    /// Episodes per scenario and type.
    pub trials: u32,
    /// The filters' process noise (m/s^2).
    pub accel_sd: f64,
    /// The filters' outliers: share and acceleration sd (m/s^2).
    pub outlier: (f64, f64),
    /// Particles per setting over the preferred speed's error.
    pub particles: usize,
    /// Rounds of the pattern search at most.
    pub max_rounds: usize,
}

impl Default for PolicyFitOptions {
    fn default() -> Self {
        Self {
            trials: 100,
            accel_sd: 0.3,
            outlier: (0.05, 2.5),
            particles: 1,
            max_rounds: 30,
        }
    }
}

/// Summed scores of a batch of settings over a set of episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingScores {
    /// Per setting: the joint log-likelihood of the observed positions and speeds.
    pub joint: Vec<f64>,
    /// Per setting: the one-step predictive log-likelihood of the observed speeds.
    pub speed: Vec<f64>,
    /// Observations scored (the same for every setting).
    pub steps: usize,
}

struct Scorer<'a> {
    scenario: &'a Scenario,
    follower: PolicyFollower,
}

impl Recorder for Scorer<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        self.follower.observe(self.scenario, s);
    }
}

/// Scores `settings` on episodes `0..trials` of type `ty` against the exciting ego under `seed`,
/// in each of `scenarios`, with the filters of `opts`.
pub fn score_settings(
    scenarios: &[Scenario],
    seed: u64,
    trials: u32,
    ty: HumanType,
    settings: &[PolicySetting],
    opts: &PolicyFitOptions,
) -> SettingScores {
    let typed: Vec<Scenario> = scenarios.iter().map(|s| with_type(s, ty)).collect();
    let jobs: Vec<(usize, u32)> = (0..typed.len())
        .flat_map(|i| (0..trials).map(move |t| (i, t)))
        .collect();
    let runs: Vec<PolicyBelief> = jobs
        .par_iter()
        .map(|&(i, trial)| {
            let sc = &typed[i];
            let mut rec = Scorer {
                scenario: sc,
                follower: PolicyFollower::new(PolicyBelief::new(
                    settings,
                    opts.accel_sd,
                    opts.outlier,
                    opts.particles,
                )),
            };
            run_episode(
                sc,
                &mut ExcitingEgo::default(),
                seed,
                trial,
                &mut [&mut rec],
            );
            rec.follower.belief
        })
        .collect();
    let mut out = SettingScores {
        joint: vec![0.0; settings.len()],
        speed: vec![0.0; settings.len()],
        steps: 0,
    };
    for b in &runs {
        for (o, x) in out.joint.iter_mut().zip(&b.log_weight) {
            *o += x;
        }
        for (o, x) in out.speed.iter_mut().zip(&b.speed_log_likelihood) {
            *o += x;
        }
        out.steps += b.scored;
    }
    out
}

/// The grid of the search's first stage (module docs).
pub fn grid() -> Vec<PolicySetting> {
    const LOWER: [f64; 6] = [0.04, 0.1, 0.18, 0.28, 0.4, 0.55];
    const UPPER: [f64; 6] = [0.25, 0.4, 0.55, 0.7, 0.85, 0.97];
    const OFFSET: [f64; 6] = [-1.5, -0.5, 0.5, 1.5, 2.5, 3.5];
    let mut g = Vec::new();
    for &risk_lower in &LOWER {
        for &risk_upper in UPPER.iter().filter(|&&u| u > risk_lower) {
            for &speed_offset in &OFFSET {
                g.push(PolicySetting {
                    risk_lower,
                    risk_upper,
                    speed_offset,
                });
            }
        }
    }
    g
}

/// One type's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct TypeFit {
    pub setting: PolicySetting,
    /// The objective at the fit, per observation.
    pub train_per_step: f64,
    /// Settings scored.
    pub evaluations: u32,
}

/// Fits one type's setting (module docs); `progress` hears each stage.
pub fn fit_type(
    scenarios: &[Scenario],
    seed: u64,
    ty: HumanType,
    opts: &PolicyFitOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> TypeFit {
    let g = grid();
    progress(&format!("{}: grid of {} settings", ty.name(), g.len()));
    let sc = score_settings(scenarios, seed, opts.trials, ty, &g, opts);
    let steps = sc.steps.max(1) as f64;
    let mut evaluations = g.len() as u32;
    let (mut best, mut value) = (g[0], sc.joint[0]);
    for (s, &v) in g.iter().zip(&sc.joint) {
        if v > value {
            (best, value) = (*s, v);
        }
    }
    let mut step = [0.03, 0.06, 0.4];
    let mut halvings = 0;
    for round in 0..opts.max_rounds {
        if halvings == 4 {
            break;
        }
        let mut nb = Vec::new();
        for (axis, &h) in step.iter().enumerate() {
            for sign in [-1.0, 1.0] {
                let mut s = best;
                match axis {
                    0 => s.risk_lower += sign * h,
                    1 => s.risk_upper += sign * h,
                    _ => s.speed_offset += sign * h,
                }
                if s.check("candidate").is_ok() {
                    nb.push(s);
                }
            }
        }
        let scores = score_settings(scenarios, seed, opts.trials, ty, &nb, opts);
        evaluations += nb.len() as u32;
        let mut moved = false;
        for (s, &v) in nb.iter().zip(&scores.joint) {
            if v > value {
                (best, value) = (*s, v);
                moved = true;
            }
        }
        if !moved {
            for h in &mut step {
                *h *= 0.5;
            }
            halvings += 1;
        }
        progress(&format!(
            "{}: round {}, {:.4} nats/step at ({:.3}, {:.3}, {:+.3})",
            ty.name(),
            round + 1,
            value / steps,
            best.risk_lower,
            best.risk_upper,
            best.speed_offset
        ));
    }
    TypeFit {
        setting: best,
        train_per_step: value / steps,
        evaluations,
    }
}

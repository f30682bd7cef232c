//! A belief over the human's type that simulates the driver: one *shadow* CEI driver per type
//! hypothesis, run from what the ego sees.
//!
//! The mode library's modes are Gaussian responses to the state the ego sees; the CEI driver is
//! a satisficing optimiser that holds its input between replans, and its types differ in when
//! they replan (their risk bands), which no memoryless response expresses. A policy hypothesis
//! is instead the driver itself, at one setting (risk bounds and preferred-speed offset): it is
//! built by the scenario's own driver constructor from the first observation of the human, fed at
//! every step with what the human sees of the ego (the ego knows its own state and the command it
//! applied) and with the ego's estimate of the human's own state, and its decided acceleration is
//! the prediction that the next observation is scored against.
//!
//! Per hypothesis `h` a filter over the human's `(s, v)` carries that estimate: predicted with the
//! hypothesis's decided acceleration `a_h` by the scenario's human dynamics, and updated with the
//! observed `(s, v)` under the sensor's independent noise. The prediction's error is a mixture of
//! two accelerations held over the step: with probability `1 - outlier_share` one of sd
//! `accel_sd` (the shadow's small mismatches), with probability `outlier_share` one of sd
//! `sqrt(accel_sd^2 + outlier_accel_sd^2)` (a replan that the shadow makes a step early or late,
//! or a decision it gets wrong: the input jumps by up to the driver's full range). The update is
//! the two Kalman updates' moment-matched mixture, weighted by their responsibilities. Without the
//! wide component, one mistimed replan of the true setting's shadow costs the true hypothesis tens
//! of nats (on the held-out episodes of a first fit from 10 episodes per type, the intersection's
//! cooperative driver's speeds scored -1.10 nats per step against the mode library's +0.11); with
//! it, the cost of a mismatch is bounded by about `-ln outlier_share` per step. The innovation's
//! log-likelihood is added to the hypothesis's log-weight; the posterior is the softmax of the
//! log-weights (uniform prior, no forgetting). Only positions and speeds are read, as the mode
//! library's filters and the confusion matrix's oracle read them (the observed net acceleration
//! that the `cei` ego planner uses is left out). [`PolicyBelief::observe`] takes what the ego knows
//! at a step ([`PolicyObservation`]); the experiment layer's `PolicyFollower` feeds it from
//! episode records.
//!
//! **Particles over the preferred speed** (`speed_particles`, 1 in the shipped library): the
//! driver's preferred speed is its initial speed plus the setting's offset, and the ego knows the
//! initial speed only through the sensor (sd `velocity_std`). With `P > 1` each setting carries
//! `P` shadows whose preferred speeds are offset by `-(P-1)/2 .. (P-1)/2` sensor sds, weighted by
//! a normal prior over that error; a setting's likelihood is the particles' mixture. Measured on
//! the 100 held-out episodes per type of `beliefsteer probe-response`, with a first fit that gave
//! both scenarios one setting per type: 5 particles moved the recall of the intersection's
//! cooperative driver behind the probing ego from 75 to 76% and no other row by more than 3
//! points, at five times the cost, so the shipped library has one.
//!
//! **What the ego is assumed to know.** The driver's form (the CEI agent) and its constants shared
//! by every type (horizon, memory, saturation time, its car following: the scenario file's
//! `[human]` table) are the model class; the per-type settings (risk bounds and preferred-speed
//! offset) are *identified* from the exciting ego's episodes on a training seed
//! (`beliefsteer fit-policy`, [`crate::experiment::policy_fit`]) and shipped in
//! `experiments/policy.toml` ([`PolicyLibrary`]); the scenario file's own `[human.<type>]`
//! settings are never read by the belief.
//!
//! **Its score** ([`PolicyBelief::speed_log_likelihood`]): beside the filters' joint likelihood,
//! each hypothesis accumulates the one-step predictive log-likelihood of the observed *speed*
//! alone (the marginal of the innovation), the quantity the mode library's fit scores, so the two
//! forms are compared on the same observations.

use super::fit::log_sum_exp;
use crate::config::{ConfigFile, FieldError, Source};
use crate::human::config::HumanTypeConfig;
use crate::human::{Driver, HumanType, Leader};
use crate::scenario::{HumanRole, HumanStart, Scenario};
use crate::vehicle::{EgoState, HumanState, Lane, PathState};
use serde::{Deserialize, Serialize};

/// One setting of the driver that a hypothesis simulates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySetting {
    /// Perceived-risk bounds: below `risk_lower` for the saturation time it relaxes, above
    /// `risk_upper` it replans for safety.
    pub risk_lower: f64,
    pub risk_upper: f64,
    /// Its preferred speed minus its speed when the ego first saw it (m/s).
    pub speed_offset: f64,
}

impl PolicySetting {
    /// Checks the setting (`field` names it in errors): `0 < risk_lower < risk_upper <= 1`, a
    /// finite offset within +-10 m/s.
    pub fn check(&self, field: &str) -> Result<(), FieldError> {
        if !(self.risk_lower > 0.0 && self.risk_lower < 1.0) {
            return Err(FieldError::new(
                format!("{field}.risk_lower"),
                self.risk_lower,
                "in (0, 1)",
            ));
        }
        if !(self.risk_upper > self.risk_lower && self.risk_upper <= 1.0) {
            return Err(FieldError::new(
                format!("{field}.risk_upper"),
                self.risk_upper,
                format!("in (risk_lower = {}, 1]", self.risk_lower),
            ));
        }
        if !self.speed_offset.is_finite() || self.speed_offset.abs() > 10.0 {
            return Err(FieldError::new(
                format!("{field}.speed_offset"),
                self.speed_offset,
                "a finite speed in [-10, 10] m/s",
            ));
        }
        Ok(())
    }
}

/// One identified type: its name and setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyType {
    pub name: String,
    #[serde(flatten)]
    pub setting: PolicySetting,
}

/// How a policy library was identified (`beliefsteer fit-policy`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyProvenance {
    /// The command line that wrote it.
    pub command: String,
    pub version: String,
    pub scenarios: Vec<String>,
    pub train_seed: u64,
    pub held_out_seed: u64,
    /// Episodes per scenario and type, in each set.
    pub episodes_per_type: u32,
    /// The rows of the per-row figures below: `scenario/type`.
    pub rows: Vec<String>,
    /// Settings scored in the search.
    pub evaluations: Vec<u32>,
    /// The training log-likelihood of the fitted setting (nats per observation, the joint
    /// position and speed likelihood the search maximises).
    pub train_per_step: Vec<f64>,
    /// The held-out one-step predictive log-likelihood of the observed speed under the fitted
    /// setting (nats per step).
    pub held_out_speed_per_step: Vec<f64>,
}

/// One scenario's identified types, in the order of the mode library's intents (aggressive,
/// neutral, cooperative).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyScenario {
    /// The scenario's name (`merge`, `intersection`).
    pub name: String,
    #[serde(rename = "type")]
    pub types: Vec<PolicyType>,
}

/// The identified settings of the driver's types per scenario (`experiments/policy.toml`; the
/// scenarios' drivers need not share settings: the shipped intersection's cooperative driver
/// prefers 2 m/s below its initial speed, the merge's 0.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyLibrary {
    /// The filters' process noise (m/s^2, module docs).
    pub accel_sd: f64,
    /// The share of steps whose prediction error is an outlier, and its acceleration sd (m/s^2).
    pub outlier_share: f64,
    pub outlier_accel_sd: f64,
    /// Particles per type over the preferred speed's error (odd; 1: none; module docs).
    pub speed_particles: usize,
    #[serde(rename = "scenario")]
    pub scenarios: Vec<PolicyScenario>,
    #[serde(default)]
    pub provenance: Option<PolicyProvenance>,
}

/// The shipped `experiments/policy.toml`, compiled in.
pub const POLICY_TOML: &str = include_str!("../../experiments/policy.toml");

impl ConfigFile for PolicyLibrary {
    type Raw = PolicyLibrary;

    fn validate(raw: PolicyLibrary, _source: &Source) -> Result<Self, FieldError> {
        if !(raw.accel_sd > 0.0 && raw.accel_sd <= 10.0) {
            return Err(FieldError::new(
                "accel_sd",
                raw.accel_sd,
                "in (0, 10] m/s^2",
            ));
        }
        if !(raw.outlier_share >= 0.0 && raw.outlier_share < 1.0) {
            return Err(FieldError::new(
                "outlier_share",
                raw.outlier_share,
                "in [0, 1) (0: a plain Kalman filter)",
            ));
        }
        if !(raw.outlier_accel_sd > 0.0 && raw.outlier_accel_sd <= 20.0) {
            return Err(FieldError::new(
                "outlier_accel_sd",
                raw.outlier_accel_sd,
                "in (0, 20] m/s^2",
            ));
        }
        if raw.speed_particles.is_multiple_of(2) || raw.speed_particles > 15 {
            return Err(FieldError::new(
                "speed_particles",
                raw.speed_particles,
                "an odd number from 1 to 15",
            ));
        }
        if raw.scenarios.is_empty() {
            return Err(FieldError::message(
                "scenario",
                "at least one [[scenario]] with its three [[scenario.type]]",
            ));
        }
        for (j, sc) in raw.scenarios.iter().enumerate() {
            let at = format!("scenario[{j}] ({})", sc.name);
            if raw.scenarios[..j].iter().any(|o| o.name == sc.name) {
                return Err(FieldError::new(
                    format!("scenario[{j}].name"),
                    &sc.name,
                    "a scenario named once",
                ));
            }
            if sc.types.len() != HumanType::ALL.len() {
                return Err(FieldError::new(
                    format!("{at}.type"),
                    format!("{} entries", sc.types.len()),
                    "one [[scenario.type]] per intent: aggressive, neutral, cooperative",
                ));
            }
            for (i, (t, want)) in sc.types.iter().zip(HumanType::ALL).enumerate() {
                if t.name != want.name() {
                    return Err(FieldError::new(
                        format!("{at}.type[{i}].name"),
                        &t.name,
                        format!("\"{}\" (the intents' order)", want.name()),
                    ));
                }
                t.setting.check(&format!("{at}.type[{i}] ({})", t.name))?;
            }
        }
        Ok(raw)
    }
}

impl PolicyLibrary {
    /// The shipped, identified library.
    pub fn builtin() -> Self {
        crate::config::parse_named(POLICY_TOML, "experiments/policy.toml")
            .expect("the shipped policy library is valid (tested)")
    }

    /// Reads and checks a policy library file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, crate::config::ConfigError> {
        crate::config::read(path)
    }

    /// The names of the scenarios the library has types for, in file order.
    pub fn scenario_names(&self) -> Vec<&str> {
        self.scenarios.iter().map(|s| s.name.as_str()).collect()
    }

    /// The settings of `scenario`'s types in intent order; the error names the scenarios the
    /// library has.
    pub fn settings(&self, scenario: &str) -> Result<Vec<PolicySetting>, FieldError> {
        self.scenarios
            .iter()
            .find(|s| s.name == scenario)
            .map(|s| s.types.iter().map(|t| t.setting).collect())
            .ok_or_else(|| {
                let names = self.scenario_names();
                FieldError::new(
                    "scenario",
                    scenario,
                    format!(
                        "a scenario the policy library was fitted for: {}",
                        names.join(", ")
                    ),
                )
            })
    }

    /// A belief over `scenario`'s types.
    pub fn belief(&self, scenario: &str) -> Result<PolicyBelief, FieldError> {
        Ok(PolicyBelief::new(
            &self.settings(scenario)?,
            self.accel_sd,
            (self.outlier_share, self.outlier_accel_sd),
            self.speed_particles,
        ))
    }

    /// The file's text, led by `header`'s comment lines; it parses back to an equal library.
    pub fn to_toml(&self, header: &str) -> String {
        let mut o = String::new();
        for line in header.lines() {
            o.push_str(format!("# {line}").trim_end());
            o.push('\n');
        }
        o.push('\n');
        o.push_str(&toml::to_string(self).expect("a policy library serialises"));
        o
    }
}

/// What the ego knows at a step, as the policy belief reads it.
#[derive(Debug, Clone, Copy)]
pub struct PolicyObservation<'a> {
    pub ego: &'a EgoState,
    pub ego_path: &'a PathState,
    /// The command acceleration the ego applied over the step that just ended (0 before the
    /// first): what the human sees of its acceleration now.
    pub ego_last_command: f64,
    /// The interacting human's lane and its observed `(s, v)`.
    pub lane: Lane,
    pub human: (f64, f64),
    /// The other humans' observed `(s, v)` (they share the interacting human's lane).
    pub others: &'a [(f64, f64)],
}

/// One hypothesis: a shadow driver with its state estimate.
#[derive(Debug, Clone)]
struct Shadow {
    driver: Driver,
    /// Mean `(s, v)` and covariance of the estimate of the human's state at the last record.
    mean: [f64; 2],
    cov: [[f64; 2]; 2],
    /// The acceleration the shadow decided at the last record, and its plan's command (before
    /// car following).
    accel: f64,
    plan: f64,
    /// Its log prior weight within its setting, and its cumulative joint log-likelihood.
    log_prior: f64,
    log_likelihood: f64,
}

/// The preferred-speed nodes of a setting's particles, in sensor speed sds, and their log prior
/// weights (a normal prior over the error of the first observed speed).
fn speed_nodes(particles: usize) -> Vec<(f64, f64)> {
    let half = (particles / 2) as f64;
    let nodes: Vec<f64> = (0..particles).map(|j| j as f64 - half).collect();
    let lz = log_sum_exp(nodes.iter().map(|c| -0.5 * c * c));
    nodes.into_iter().map(|c| (c, -0.5 * c * c - lz)).collect()
}

/// One filter step of a hypothesis's state estimate: from the last posterior covariance `p`,
/// the prediction over `dt` with an acceleration of variance `q` held over the step, and the
/// update by innovation `y` under the sensor's variances `r = (position, speed)`.
struct FilterStep {
    /// The joint log-likelihood of `y`, and of its speed component alone.
    log_likelihood: f64,
    speed_log_likelihood: f64,
    /// `K y`: what the update adds to the predicted mean.
    correction: [f64; 2],
    /// The posterior covariance.
    cov: [[f64; 2]; 2],
}

fn kalman_step(p: &[[f64; 2]; 2], dt: f64, q: f64, r: (f64, f64), y: [f64; 2]) -> FilterStep {
    let (g0, g1) = (0.5 * dt * dt, dt);
    // F = [[1, dt], [0, 1]]; P' = F P F^T + q g g^T.
    let p00 = p[0][0] + 2.0 * dt * p[0][1] + dt * dt * p[1][1] + q * g0 * g0;
    let p01 = p[0][1] + dt * p[1][1] + q * g0 * g1;
    let p11 = p[1][1] + q * g1 * g1;
    // S = P' + R.
    let (s00, s01, s11) = (p00 + r.0, p01, p11 + r.1);
    let det = s00 * s11 - s01 * s01;
    let (i00, i01, i11) = (s11 / det, -s01 / det, s00 / det);
    let maha = y[0] * (i00 * y[0] + i01 * y[1]) + y[1] * (i01 * y[0] + i11 * y[1]);
    let tau = std::f64::consts::TAU;
    // K = P' S^-1; P = (I - K) P' (symmetrised).
    let k00 = p00 * i00 + p01 * i01;
    let k01 = p00 * i01 + p01 * i11;
    let k10 = p01 * i00 + p11 * i01;
    let k11 = p01 * i01 + p11 * i11;
    let c00 = (1.0 - k00) * p00 - k01 * p01;
    let c01 = 0.5 * ((1.0 - k00) * p01 - k01 * p11 + (-k10 * p00 + (1.0 - k11) * p01));
    let c11 = -k10 * p01 + (1.0 - k11) * p11;
    FilterStep {
        log_likelihood: -0.5 * maha - 0.5 * det.ln() - tau.ln(),
        speed_log_likelihood: -0.5 * y[1] * y[1] / s11 - 0.5 * (tau * s11).ln(),
        correction: [k00 * y[0] + k01 * y[1], k10 * y[0] + k11 * y[1]],
        cov: [[c00, c01], [c01, c11]],
    }
}

/// The belief over types by shadow drivers (module docs).
#[derive(Debug, Clone)]
pub struct PolicyBelief {
    settings: Vec<PolicySetting>,
    shadows: Vec<Shadow>,
    /// Cumulative log-likelihood of the observed positions and speeds per hypothesis.
    pub log_weight: Vec<f64>,
    /// Cumulative one-step predictive log-likelihood of the observed speed alone.
    pub speed_log_likelihood: Vec<f64>,
    /// Observations scored (the first only starts the filters).
    pub scored: usize,
    accel_sd: f64,
    /// The outliers' share and their acceleration sd (module docs).
    outlier: (f64, f64),
    /// Particles per setting (module docs).
    particles: usize,
}

impl PolicyBelief {
    /// A belief over `settings` (each a hypothesis), with the filters' process noise
    /// `accel_sd` (m/s^2) and outliers `(share, accel_sd)` (module docs).
    pub fn new(
        settings: &[PolicySetting],
        accel_sd: f64,
        outlier: (f64, f64),
        particles: usize,
    ) -> Self {
        Self {
            settings: settings.to_vec(),
            shadows: Vec::new(),
            log_weight: vec![0.0; settings.len()],
            speed_log_likelihood: vec![0.0; settings.len()],
            scored: 0,
            accel_sd,
            outlier,
            particles: particles.max(1),
        }
    }

    /// The index of the most likely hypothesis (the first of equals).
    pub fn most_likely(&self) -> usize {
        let mut best = 0;
        for (i, &l) in self.log_weight.iter().enumerate() {
            if l > self.log_weight[best] {
                best = i;
            }
        }
        best
    }

    /// The acceleration each hypothesis's shadow decided at the last observation (its prediction
    /// of the human's acceleration over the coming step; empty before the first).
    pub fn predicted_accels(&self) -> Vec<f64> {
        self.most_likely_particles().map(|s| s.accel).collect()
    }

    /// The plan's command acceleration (before car following) of each hypothesis's most likely
    /// particle at the last observation.
    pub fn predicted_plans(&self) -> Vec<f64> {
        self.most_likely_particles().map(|s| s.plan).collect()
    }

    fn most_likely_particles(&self) -> impl Iterator<Item = &Shadow> {
        self.shadows.chunks(self.particles).map(|g| {
            g.iter().fold(&g[0], |b, x| {
                if x.log_prior + x.log_likelihood > b.log_prior + b.log_likelihood {
                    x
                } else {
                    b
                }
            })
        })
    }

    /// The posterior probabilities.
    pub fn posterior(&self) -> Vec<f64> {
        let m = self
            .log_weight
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = self.log_weight.iter().map(|l| (l - m).exp()).collect();
        let z: f64 = e.iter().sum();
        e.into_iter().map(|x| x / z).collect()
    }

    /// Takes one step's observation: scores the interacting human's observed state against each
    /// hypothesis's prediction, then lets each shadow decide its next acceleration (a non-finite
    /// observation changes nothing).
    pub fn observe(&mut self, scenario: &Scenario, rec: &PolicyObservation<'_>) {
        let dt = scenario.dt;
        let sensor = &scenario.common.sensor;
        let (ps2, vs2) = (
            sensor.position_std.max(1e-9).powi(2),
            sensor.velocity_std.max(1e-9).powi(2),
        );
        let z = [rec.human.0, rec.human.1];
        // A non-finite observation is refused, as the mode library's tracker refuses it: the
        // belief stays as it was.
        if !(z[0].is_finite() && z[1].is_finite()) {
            return;
        }
        if self.shadows.is_empty() {
            let start = HumanStart {
                lane: rec.lane,
                state: HumanState { s: z[0], v: z[1] },
                role: HumanRole::Interacting,
            };
            let mut common = scenario.common.clone();
            let nodes = speed_nodes(self.particles);
            let spread = sensor.velocity_std.max(0.0);
            let mut shadows = Vec::with_capacity(self.settings.len() * nodes.len());
            for st in &self.settings {
                for &(c, log_prior) in &nodes {
                    // The scenario's own constructor, with the hypothesis's setting in the slot
                    // of one type (the file's settings are never read); the particle's preferred
                    // speed is offset by its node.
                    if let Some(h) = common.human.as_mut() {
                        h.aggressive = HumanTypeConfig {
                            risk_lower: st.risk_lower,
                            risk_upper: st.risk_upper,
                            speed_offset: st.speed_offset + c * spread,
                        };
                    }
                    shadows.push(Shadow {
                        driver: scenario
                            .model
                            .driver(&common, &start, HumanType::Aggressive),
                        mean: z,
                        cov: [[ps2, 0.0], [0.0, vs2]],
                        accel: 0.0,
                        plan: 0.0,
                        log_prior,
                        log_likelihood: 0.0,
                    });
                }
            }
            self.shadows = shadows;
        } else {
            let q = self.accel_sd * self.accel_sd;
            let qw = q + self.outlier.1 * self.outlier.1;
            let eps = self.outlier.0;
            self.scored += 1;
            let mut speed = vec![0.0; self.shadows.len()];
            for (sh, lv) in self.shadows.iter_mut().zip(&mut speed) {
                let prior = scenario.model.step_human(
                    &HumanState {
                        s: sh.mean[0],
                        v: sh.mean[1],
                    },
                    sh.accel,
                    dt,
                );
                let y = [z[0] - prior.s, z[1] - prior.v];
                let nominal = kalman_step(&sh.cov, dt, q, (ps2, vs2), y);
                let wide = kalman_step(&sh.cov, dt, qw, (ps2, vs2), y);
                // The mixture's log-likelihoods and the nominal component's responsibility.
                let mix = |a: f64, b: f64| {
                    let (la, lb) = ((1.0 - eps).ln() + a, eps.ln() + b);
                    let m = la.max(lb);
                    let l = m + ((la - m).exp() + (lb - m).exp()).ln();
                    (l, (la - l).exp())
                };
                let (joint, r) = mix(nominal.log_likelihood, wide.log_likelihood);
                // The speed's predictive under the particle's weight before this observation,
                // then the weight updated.
                *lv = sh.log_prior
                    + sh.log_likelihood
                    + mix(nominal.speed_log_likelihood, wide.speed_log_likelihood).0;
                sh.log_likelihood += joint;
                // Moment-matched posterior of the two components.
                let m = |i: usize| r * nominal.correction[i] + (1.0 - r) * wide.correction[i];
                sh.mean = [prior.s + m(0), (prior.v + m(1)).max(0.0)];
                for (i, row) in sh.cov.iter_mut().enumerate() {
                    for (j, c) in row.iter_mut().enumerate() {
                        let (a, b) = (nominal.correction, wide.correction);
                        *c = r * nominal.cov[i][j]
                            + (1.0 - r) * wide.cov[i][j]
                            + r * (1.0 - r) * (a[i] - b[i]) * (a[j] - b[j]);
                    }
                }
            }
            let p = self.particles;
            for (k, g) in self.shadows.chunks(p).enumerate() {
                let before = self.log_weight[k];
                self.log_weight[k] = log_sum_exp(g.iter().map(|x| x.log_prior + x.log_likelihood));
                self.speed_log_likelihood[k] +=
                    log_sum_exp(speed[k * p..(k + 1) * p].iter().copied()) - before;
            }
        }
        // What the human sees of the ego now, as the world builds it.
        let view = scenario.model.human_view(rec.ego, rec.ego_path);
        let seen = crate::human::OtherCar {
            d: view.d,
            v: view.v,
            a: scenario
                .model
                .net_acceleration(rec.ego_last_command, rec.ego.v),
            lateral: view.lateral,
        };
        let len = scenario.footprint.length;
        for sh in &mut self.shadows {
            let (s, v) = (sh.mean[0], sh.mean[1]);
            let mut leader: Option<Leader> = None;
            let mut consider = |s_ahead: f64, v_ahead: f64| {
                let gap = s_ahead - s - len;
                if s_ahead > s && leader.is_none_or(|l| gap < l.gap) {
                    leader = Some(Leader {
                        gap,
                        speed: v_ahead,
                    });
                }
            };
            // Every other human is in its lane (the world's rule: a scenario's humans share it).
            for &(s_o, v_o) in rec.others {
                consider(s_o, v_o);
            }
            if view.ego_in_lane {
                consider(rec.ego_path.s, rec.ego_path.s_dot);
            }
            (sh.accel, sh.plan) = match &mut sh.driver {
                Driver::Cei { agent, follow } => {
                    let out = agent.decide(s, v, &seen);
                    let plan = agent.params.vehicle.max_accel * out.u;
                    let accel = match (follow, leader) {
                        (Some(idm), Some(l)) => plan.min(idm.accel(v, Some(l)).max(-9.0)),
                        _ => plan,
                    };
                    (accel, plan)
                }
                Driver::Idm(p) => {
                    let a = p.accel(v, leader).clamp(-9.0, p.accel_max);
                    (a, a)
                }
            };
        }
    }
}

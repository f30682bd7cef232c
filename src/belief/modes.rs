//! The ego's mode library: Gaussian human response models, one per (intent, mode).
//!
//! This is the ego's *model* of the human (the ground truth is the CEI driver of
//! [`crate::human::cei`], which the ego never reads). Mode (i, k) predicts the human's
//! acceleration from the interaction state:
//!
//! ```text
//! a_ik = kv_ik (v_ref + v*_ik - v_h) + kp_ik phi + e,   v*_ik ~ N(mu_ik, Sigma_ik),  e ~ N(0, sa_ik^2)
//! ```
//!
//! where `N(mu_ik, Sigma_ik)` is the mode's target velocity Gaussian of the paper (Sec. III-A,
//! relative to the speed `v_ref` at which the ego first saw the human) and `phi` is the
//! ego's *pressure* on the conflict, the channel through which the ego's motion influences the
//! human (and through which probing is informative):
//!
//! * merge: `phi = sigma((d + tau_p d_dot - d_line) / kd) * sigma((s_e - s_h) / ks)`: the ego's
//!   predicted lateral progress over the lane line times its longitudinal advantage;
//! * crossing: `phi = c_x sigma((t_h - t_e) / kt) sigma((T_near - t_e) / kn) sigma((e_1 - s_e) / 1 m)
//!   sigma((h_1 - s_h) / 1 m)`, with arrival times at the zone entries
//!   `t = (entry - s) / sqrt(v^2 + c^2)`: the ego's time advantage while it is near the zone and
//!   neither car has left it, scaled by `crossing_scale` c_x so that one set of gains fits both
//!   scenarios. The scale is signed: the merge's pressure lies in [0, 1] and the crossing's
//!   between 0 and c_x. A negative c_x says that the drivers answer the ego's time advantage at
//!   a crossing the opposite way from its lead in a merge, as the CEI driver does: pressed in a
//!   merge it yields, while at a crossing an ego that hurries clears the zone sooner and the
//!   driver behind it speeds up.
//!
//! Every function of the state is written over [`Real`], so the evaluator gets exact pathwise
//! derivatives from dual numbers.
//!
//! **Likelihood** (the `l_ik = p(z(t) | i, k)` of Algorithm 1). The observation is the human's
//! observed speed `z = v + n`, `n ~ N(0, sv^2)`. Under mode (i, k) the pair `(v, v*)` is a
//! linear-Gaussian state (`v* ` constant, `v' = v + dt (kv (v* - v) + kp phi) + e dt` with `phi`
//! computed from the states the ego observed at the previous step), so each mode runs a
//! two-state Kalman filter ([`ModeFilter`]) started at the first observation with
//! `(v, v*) ~ N((z_0, v_ref + mu_ik), diag(sv^2, Sigma_ik))`, and `l_ik` is its one-step predictive
//! density of the new observation, `N(z; v^-, P^-_vv + sv^2)`. The filter's marginal over `v*`,
//! `N(vt, p11)`, is the belief's posterior over the mode's target speed: every prediction from
//! the mode starts from it ([`ModeLibrary::target_posterior`]). These are the exact sequential
//! likelihoods `p(z(t) | z(<t), i, k)` of the mode's model (no double counting of the sensor
//! noise, which consecutive speed differences would do).
//!
//! Each mode also names the ego's target distribution under it (`ego_target`): where the ego
//! should end up relative to the human (ahead or behind, with a gap) and with what spread. That is
//! the target of `J_influence` (Eq. 8).

use crate::autodiff::Real;
pub use crate::config::ConfigError;
use crate::config::{ConfigFile, FieldError, Source};
pub use crate::scenario::Interaction;
use serde::Deserialize;

/// Where the ego should end up relative to the human under a mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Place {
    /// In front of the human (merge ahead, cross first).
    Ahead,
    /// Behind it (merge behind, let it cross first).
    Behind,
}

/// The ego's target distribution under a mode.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoTarget {
    pub place: Place,
    /// Bumper-to-bumper gap to keep (m).
    pub gap: f64,
    /// Standard deviation of the terminal longitudinal position (m).
    pub gap_sd: f64,
    /// Standard deviation of the terminal speed (m/s).
    pub speed_sd: f64,
    /// Standard deviation of the terminal lateral position (m).
    pub lateral_sd: f64,
}

/// One mode's response model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mode {
    pub name: String,
    /// Prior weight within its intent.
    pub weight: f64,
    /// `[mu, Sigma]`: the target velocity Gaussian (m/s relative to v_ref, m^2/s^2).
    pub target_speed: [f64; 2],
    /// kv (1/s).
    pub speed_gain: f64,
    /// kp (m/s^2 at full pressure).
    pub pressure_gain: f64,
    /// sa (m/s^2).
    pub accel_sd: f64,
    pub ego_target: EgoTarget,
}

impl Mode {
    /// `mu_ik`
    pub fn target_mean(&self) -> f64 {
        self.target_speed[0]
    }
    /// `Sigma_ik`
    pub fn target_var(&self) -> f64 {
        self.target_speed[1]
    }

    /// The mode's acceleration at speed `v` under pressure `phi` for target speed `v_target`
    /// (absolute), noise-free.
    #[inline]
    pub fn accel<T: Real>(&self, v_target: f64, v: T, phi: T) -> T {
        (-v + v_target) * self.speed_gain + phi * self.pressure_gain
    }

    /// Variance of one step's observed speed change (module docs).
    pub fn step_variance(&self, dt: f64, sensor_velocity_sd: f64) -> f64 {
        (self.accel_sd * dt).powi(2)
            + (self.speed_gain * dt).powi(2) * self.target_var()
            + 2.0 * sensor_velocity_sd.powi(2)
    }
}

/// A mode's Kalman filter over the human's speed `v` and the mode's target speed `v*`: the mean
/// and the covariance `[[p00, p01], [p01, p11]]` (module docs). The covariance of a linear
/// Gaussian filter does not depend on the observations or on the pressure, so only the mean
/// carries derivatives through a lookahead: the covariance is plain `f64` in every number type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeFilter<T> {
    pub v: T,
    pub vt: T,
    pub p00: f64,
    pub p01: f64,
    pub p11: f64,
}

impl ModeFilter<f64> {
    /// Lifts the filter into another number type (for derivatives through a lookahead).
    pub fn lift<T: Real>(&self) -> ModeFilter<T> {
        ModeFilter {
            v: T::cst(self.v),
            vt: T::cst(self.vt),
            p00: self.p00,
            p01: self.p01,
            p11: self.p11,
        }
    }
}

impl Mode {
    /// The filter at the first observation `z0` (with `v_ref` the speed targets are relative
    /// to and `r = sv^2`).
    pub fn filter_init(&self, z0: f64, v_ref: f64, r: f64) -> ModeFilter<f64> {
        ModeFilter {
            v: z0,
            vt: v_ref + self.target_mean(),
            p00: r,
            p01: 0.0,
            p11: self.target_var(),
        }
    }

    /// One predict-update step of the filter with pressure `phi` and the new observation `z`;
    /// returns the log predictive density of `z`.
    #[inline]
    pub fn filter_step<T: Real>(&self, f: &mut ModeFilter<T>, phi: T, z: T, dt: f64, r: f64) -> T {
        let gain = self.filter_gain(f, dt, r);
        self.filter_mean_step(f, &gain, phi, z, dt)
    }

    /// The part of a filter step that does not depend on the observations: the predicted
    /// covariance, the gain and the predictive density's normalisation (the same for every
    /// sample of a lookahead, so computed once per step there).
    #[inline]
    pub fn filter_gain<T>(&self, f: &ModeFilter<T>, dt: f64, r: f64) -> FilterGain {
        let f00 = 1.0 - self.speed_gain * dt;
        let f01 = self.speed_gain * dt;
        let q = (self.accel_sd * dt).powi(2);
        let p00 = f.p00 * (f00 * f00) + f.p01 * (2.0 * f00 * f01) + f.p11 * (f01 * f01) + q;
        let p01 = f.p01 * f00 + f.p11 * f01;
        let p11 = f.p11 + 1e-10;
        let s = p00 + r;
        let (k0, k1) = (p00 / s, p01 / s);
        FilterGain {
            s2: s * 2.0,
            log_norm: (s * std::f64::consts::TAU).ln() * 0.5,
            k0,
            k1,
            p00: p00 - k0 * p00,
            p01: p01 - k0 * p01,
            p11: p11 - k1 * p01,
        }
    }

    /// The rest of the step, on the mean, with the step's `gain`; returns the log predictive
    /// density of `z` (with the covariance set to the gain's).
    #[inline]
    pub fn filter_mean_step<T: Real>(
        &self,
        f: &mut ModeFilter<T>,
        gain: &FilterGain,
        phi: T,
        z: T,
        dt: f64,
    ) -> T {
        let f00 = 1.0 - self.speed_gain * dt;
        let f01 = self.speed_gain * dt;
        let v = f.v * f00 + f.vt * f01 + phi * (self.pressure_gain * dt);
        let y = z - v;
        let ll = -(y * y) / gain.s2 - gain.log_norm;
        *f = ModeFilter {
            v: v + y * gain.k0,
            vt: f.vt + y * gain.k1,
            p00: gain.p00,
            p01: gain.p01,
            p11: gain.p11,
        };
        ll
    }
}

/// What a filter step computes from the covariance alone ([`Mode::filter_gain`]): twice the
/// predictive variance, the log normalisation, the gains and the updated covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterGain {
    pub s2: f64,
    pub log_norm: f64,
    pub k0: f64,
    pub k1: f64,
    pub p00: f64,
    pub p01: f64,
    pub p11: f64,
}

/// An intent and its modes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intent {
    pub name: String,
    pub prior: f64,
    #[serde(rename = "mode")]
    pub modes: Vec<Mode>,
}

/// The shape of the pressure feature.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureParams {
    pub lateral_lookahead: f64,
    pub lateral_scale: f64,
    pub longitudinal_scale: f64,
    pub time_scale: f64,
    pub near_time: f64,
    pub near_scale: f64,
    pub speed_floor: f64,
    /// Scale of the crossing pressure relative to the merge's (both lie in [0, 1] before it).
    pub crossing_scale: f64,
}

/// A library's held-out score on one group of episodes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Score {
    pub scenario: String,
    pub human_type: String,
    pub episodes: usize,
    /// Predicted observations.
    pub steps: usize,
    /// The summed log-likelihood (nats).
    pub log_likelihood: f64,
}

impl Score {
    /// Nats per predicted observation.
    pub fn per_step(&self) -> f64 {
        self.log_likelihood / self.steps.max(1) as f64
    }
}

/// Where a fitted library came from (`beliefsteer fit-modes` writes it; a hand-written library
/// has none).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The command line that wrote it.
    pub command: String,
    /// The engine's version.
    pub version: String,
    pub scenarios: Vec<String>,
    /// The experiment seed of the training episodes and of the held-out ones.
    pub train_seed: u64,
    pub held_out_seed: u64,
    /// Episodes per scenario and type, in each of the two sets.
    pub episodes_per_type: u32,
    /// Observations predicted in the training set.
    pub train_steps: usize,
    /// The training log-likelihood (nats per step) after each round of the fit.
    pub train_per_step: Vec<f64>,
    /// The held-out score of this library, and of the library the fit started from, per
    /// scenario and type (the last row is the total).
    pub held_out: Vec<Score>,
    pub held_out_start: Vec<Score>,
    /// The fits from each start (the crossing scale's two signs) and which was kept.
    #[serde(default)]
    pub candidates: Vec<Candidate>,
}

/// One start of the fit and how it scored on the training seed (`beliefsteer fit-modes` runs one
/// per sign of the crossing scale and keeps the one whose responses to the probes agree best).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Candidate {
    /// The crossing scale the fit started from.
    pub start_crossing_scale: f64,
    /// The one it ended at.
    pub crossing_scale: f64,
    /// The training log-likelihood at the end (nats per step).
    pub train_per_step: f64,
    /// Sign agreement of its probe responses with the driver's on the training seed.
    pub train_sign_agreement: f64,
    pub selected: bool,
}

/// The validated library.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeLibrary {
    pub features: FeatureParams,
    #[serde(rename = "intent")]
    pub intents: Vec<Intent>,
    /// Set for a fitted library.
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

/// The shipped library, compiled in: the one identified from the simulated drivers by
/// `beliefsteer fit-modes`.
pub const MODES_TOML: &str = include_str!("../../experiments/modes.toml");
/// The hand-written (expert) library, compiled in.
pub const MODES_EXPERT_TOML: &str = include_str!("../../experiments/modes_expert.toml");

impl FeatureParams {
    /// The ego's pressure `phi` on the conflict (module docs) from the ego's path state
    /// `(s, s_dot, d, d_dot)` and the human's `(s_h, v_h)`.
    #[inline]
    pub fn pressure<T: Real>(&self, g: &Interaction, ego: &[T; 4], sh: T, vh: T) -> T {
        match *g {
            Interaction::Merge { line_d, .. } => {
                let lat = ((ego[2] + ego[3] * self.lateral_lookahead - line_d)
                    / self.lateral_scale)
                    .sigmoid();
                let adv = ((ego[0] - sh) / self.longitudinal_scale).sigmoid();
                lat * adv
            }
            Interaction::Crossing {
                ego_zone,
                human_zone,
            } => {
                let c2 = self.speed_floor * self.speed_floor;
                let te = (-ego[0] + ego_zone.0) / (ego[1] * ego[1] + c2).sqrt();
                let th = (-sh + human_zone.0) / (vh * vh + c2).sqrt();
                let adv = ((th - te) / self.time_scale).sigmoid();
                let near = ((-te + self.near_time) / self.near_scale).sigmoid();
                let ego_in = (-ego[0] + ego_zone.1).sigmoid();
                let human_in = (-sh + human_zone.1).sigmoid();
                adv * near * ego_in * human_in * self.crossing_scale
            }
        }
    }
}

impl ConfigFile for ModeLibrary {
    type Raw = ModeLibrary;

    fn validate(raw: ModeLibrary, _source: &Source) -> Result<Self, FieldError> {
        raw.check()?;
        Ok(raw)
    }
}

impl ModeLibrary {
    /// The shipped `experiments/modes.toml` (the identified library).
    pub fn builtin() -> Self {
        Self::from_toml_str(MODES_TOML, "experiments/modes.toml")
            .expect("the shipped mode library is valid (tested)")
    }

    /// The shipped hand-written `experiments/modes_expert.toml`.
    pub fn expert() -> Self {
        Self::from_toml_str(MODES_EXPERT_TOML, "experiments/modes_expert.toml")
            .expect("the shipped expert library is valid (tested)")
    }

    /// The library as a file of the form of `experiments/modes.toml`, each line led by
    /// `header`'s comment lines; it parses back to an equal library (floats are written in
    /// their shortest exact form).
    pub fn to_toml(&self, header: &str) -> String {
        use std::fmt::Write;
        let q = |s: &str| toml::Value::String(s.to_string()).to_string();
        let mut o = String::new();
        for line in header.lines() {
            let _ = if line.is_empty() {
                writeln!(o, "#")
            } else {
                writeln!(o, "# {line}")
            };
        }
        let f = &self.features;
        let _ = writeln!(o, "\n[features]");
        for (k, v) in [
            ("lateral_lookahead", f.lateral_lookahead),
            ("lateral_scale", f.lateral_scale),
            ("longitudinal_scale", f.longitudinal_scale),
            ("time_scale", f.time_scale),
            ("near_time", f.near_time),
            ("near_scale", f.near_scale),
            ("speed_floor", f.speed_floor),
            ("crossing_scale", f.crossing_scale),
        ] {
            let _ = writeln!(o, "{k} = {v:?}");
        }
        for intent in &self.intents {
            let _ = writeln!(
                o,
                "\n[[intent]]\nname = {}\nprior = {:?}",
                q(&intent.name),
                intent.prior
            );
            for m in &intent.modes {
                let t = &m.ego_target;
                let place = match t.place {
                    Place::Ahead => "ahead",
                    Place::Behind => "behind",
                };
                let _ = writeln!(
                    o,
                    "\n[[intent.mode]]\nname = {}\nweight = {:?}\ntarget_speed = [{:?}, {:?}]\nspeed_gain = {:?}\npressure_gain = {:?}\naccel_sd = {:?}\nego_target = {{ place = \"{place}\", gap = {:?}, gap_sd = {:?}, speed_sd = {:?}, lateral_sd = {:?} }}",
                    q(&m.name),
                    m.weight,
                    m.target_speed[0],
                    m.target_speed[1],
                    m.speed_gain,
                    m.pressure_gain,
                    m.accel_sd,
                    t.gap,
                    t.gap_sd,
                    t.speed_sd,
                    t.lateral_sd
                );
            }
        }
        if let Some(p) = &self.provenance {
            let table = toml::Value::try_from(p).expect("the provenance is plain data");
            let mut wrapped = toml::Table::new();
            wrapped.insert("provenance".into(), table);
            let _ = write!(
                o,
                "\n{}",
                toml::to_string(&wrapped).expect("the provenance serialises")
            );
        }
        o
    }

    /// Reads and validates a library file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, ConfigError> {
        crate::config::read(path)
    }

    /// Parses and validates library text.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        crate::config::parse_named(text, source_name)
    }

    fn check(&self) -> Result<(), FieldError> {
        let bad =
            |field: String, value: f64, allowed: &str| Err(FieldError::new(field, value, allowed));
        let f = &self.features;
        for (k, v) in [
            ("lateral_scale", f.lateral_scale),
            ("longitudinal_scale", f.longitudinal_scale),
            ("time_scale", f.time_scale),
            ("near_scale", f.near_scale),
            ("speed_floor", f.speed_floor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("features.{k}"), v, "must be a finite number > 0");
            }
        }
        if !(f.crossing_scale.is_finite() && f.crossing_scale != 0.0) {
            return bad(
                "features.crossing_scale".into(),
                f.crossing_scale,
                "must be a finite number other than 0 (its sign is the crossing response's)",
            );
        }
        for (k, v) in [
            ("lateral_lookahead", f.lateral_lookahead),
            ("near_time", f.near_time),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("features.{k}"), v, "must be a finite number >= 0");
            }
        }
        if self.intents.is_empty() {
            return bad("intent".into(), 0.0, "at least one [[intent]] is required");
        }
        let total: f64 = self.intents.iter().map(|i| i.prior).sum();
        if (total - 1.0).abs() > 1e-6 {
            return bad(
                "intent.prior (sum)".into(),
                total,
                "intent priors must sum to 1 (within 1e-6)",
            );
        }
        for (i, intent) in self.intents.iter().enumerate() {
            let at = |k: &str| format!("intent[{i}] ({}).{k}", intent.name);
            if !(intent.prior.is_finite() && intent.prior >= 0.0) {
                return bad(at("prior"), intent.prior, "must be a probability >= 0");
            }
            if intent.modes.is_empty() {
                return bad(
                    at("mode"),
                    0.0,
                    "an intent needs at least one [[intent.mode]]",
                );
            }
            let wsum: f64 = intent.modes.iter().map(|m| m.weight).sum();
            if (wsum - 1.0).abs() > 1e-6 {
                return bad(
                    at("mode.weight (sum)"),
                    wsum,
                    "mode weights within an intent must sum to 1 (within 1e-6)",
                );
            }
            for (k, m) in intent.modes.iter().enumerate() {
                let at = |key: &str| {
                    format!("intent[{i}] ({}).mode[{k}] ({}).{key}", intent.name, m.name)
                };
                if !(m.weight.is_finite() && m.weight >= 0.0) {
                    return bad(at("weight"), m.weight, "must be a probability >= 0");
                }
                if !m.target_speed[0].is_finite() {
                    return bad(
                        at("target_speed[0]"),
                        m.target_speed[0],
                        "the mean must be finite",
                    );
                }
                // A 1x1 covariance is symmetric positive definite exactly when it is > 0.
                if !(m.target_speed[1].is_finite() && m.target_speed[1] > 0.0) {
                    return bad(
                        at("target_speed[1]"),
                        m.target_speed[1],
                        "the covariance Sigma must be positive definite (> 0)",
                    );
                }
                for (key, v) in [("speed_gain", m.speed_gain), ("accel_sd", m.accel_sd)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return bad(at(key), v, "must be a finite number >= 0");
                    }
                }
                if m.accel_sd <= 0.0 {
                    return bad(
                        at("accel_sd"),
                        m.accel_sd,
                        "must be > 0 (the response noise makes the likelihood proper)",
                    );
                }
                if !m.pressure_gain.is_finite() {
                    return bad(at("pressure_gain"), m.pressure_gain, "must be finite");
                }
                let t = &m.ego_target;
                for (key, v) in [("gap", t.gap)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return bad(
                            at(&format!("ego_target.{key}")),
                            v,
                            "must be a finite number >= 0",
                        );
                    }
                }
                for (key, v) in [
                    ("gap_sd", t.gap_sd),
                    ("speed_sd", t.speed_sd),
                    ("lateral_sd", t.lateral_sd),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return bad(
                            at(&format!("ego_target.{key}")),
                            v,
                            "a standard deviation must be > 0",
                        );
                    }
                }
            }
        }
        Ok(())
    }

    /// Modes per intent (the belief's shape).
    pub fn shape(&self) -> Vec<usize> {
        self.intents.iter().map(|i| i.modes.len()).collect()
    }

    /// All modes, intent-major (mode (i, k) at offset sum_{j<i} K_j + k).
    pub fn modes(&self) -> impl Iterator<Item = &Mode> {
        self.intents.iter().flat_map(|i| i.modes.iter())
    }

    pub fn num_modes(&self) -> usize {
        self.intents.iter().map(|i| i.modes.len()).sum()
    }

    /// The flat library of the `ours-flat` ablation (K_i = 1): each intent's modes merged into
    /// one with the weight-averaged gains, the mixture's target-speed mean and variance, the
    /// root-mean-square noise and the first mode's ego target.
    pub fn flattened(&self) -> Self {
        let intents = self
            .intents
            .iter()
            .map(|i| {
                let w = |f: fn(&Mode) -> f64| i.modes.iter().map(|m| m.weight * f(m)).sum::<f64>();
                let mean = w(|m| m.target_speed[0]);
                // Law of total variance: the mixture's target-speed variance.
                let var = w(|m| m.target_speed[1] + m.target_speed[0].powi(2)) - mean * mean;
                let first = &i.modes[0];
                Intent {
                    name: i.name.clone(),
                    prior: i.prior,
                    modes: vec![Mode {
                        name: format!("{}-flat", i.name),
                        weight: 1.0,
                        target_speed: [mean, var.max(1e-6)],
                        speed_gain: w(|m| m.speed_gain),
                        pressure_gain: w(|m| m.pressure_gain),
                        accel_sd: w(|m| m.accel_sd.powi(2)).sqrt(),
                        ego_target: first.ego_target,
                    }],
                }
            })
            .collect();
        Self {
            features: self.features,
            intents,
            provenance: None,
        }
    }

    /// The belief's posterior over mode `m`'s target speed `v*`, as (mean, variance): its
    /// filter's marginal `N(vt, p11)` when `filters` holds every mode's filter (after the first
    /// observation), else the mode's prior `N(v_ref + mu, Sigma)`. (A filter starts at the prior,
    /// [`Mode::filter_init`], so the two agree at the first observation.) Every prediction of the
    /// human from a mode (rollouts, the entropy lookahead, the influence targets, the baselines'
    /// predictions) draws or takes `v*` from here: a driver seen standing for seconds is
    /// predicted to stand, not to accelerate back to its prior target.
    pub fn target_posterior(
        &self,
        filters: &[ModeFilter<f64>],
        v_ref: f64,
        m: usize,
    ) -> (f64, f64) {
        match filters.get(m) {
            Some(f) if filters.len() >= self.num_modes() => (f.vt, f.p11.max(0.0)),
            _ => {
                let mode = self.modes().nth(m).expect("mode index");
                (v_ref + mode.target_mean(), mode.target_var())
            }
        }
    }

    /// Filters of every mode (intent-major) at the first observation.
    pub fn filters_init(&self, z0: f64, v_ref: f64, r: f64) -> Vec<ModeFilter<f64>> {
        self.modes().map(|m| m.filter_init(z0, v_ref, r)).collect()
    }

    /// One step of every mode's filter: the pressure from the interaction state the ego saw at
    /// the previous step `(ego, s_h, v_h)`, the new observed speed `z`; writes each mode's log
    /// predictive density into `out`.
    pub fn filter_log_likelihoods<T: Real>(
        &self,
        g: &Interaction,
        filters: &mut [ModeFilter<T>],
        ego: &[T; 4],
        sh: T,
        vh: T,
        z: T,
        dt: f64,
        sensor_velocity_sd: f64,
        out: &mut [T],
    ) {
        let phi = self.features.pressure(g, ego, sh, vh);
        let r = sensor_velocity_sd * sensor_velocity_sd;
        for ((m, f), o) in self.modes().zip(filters.iter_mut()).zip(out.iter_mut()) {
            *o = m.filter_step(f, phi, z, dt, r);
        }
    }

    /// [`Self::filter_log_likelihoods`] with each filter's step gain computed beforehand
    /// (`gains[k]` for `filters[k]`; [`Mode::filter_gain`]): the same numbers.
    #[allow(clippy::too_many_arguments)]
    pub fn filter_log_likelihoods_with<T: Real>(
        &self,
        g: &Interaction,
        filters: &mut [ModeFilter<T>],
        gains: &[FilterGain],
        ego: &[T; 4],
        sh: T,
        vh: T,
        z: T,
        dt: f64,
        out: &mut [T],
    ) {
        let phi = self.features.pressure(g, ego, sh, vh);
        for (((m, f), o), gain) in self
            .modes()
            .zip(filters.iter_mut())
            .zip(out.iter_mut())
            .zip(gains)
        {
            *o = m.filter_mean_step(f, gain, phi, z, dt);
        }
    }
}

//! Identifying the mode library from recorded episodes of the simulated drivers
//! ([`crate::experiment::identify`]): maximum likelihood of the filters' own sequential
//! likelihood, so that the fitted library is the best library *of this form* at predicting, one
//! step at a time, the speeds the ego's sensor reports.
//!
//! **The model fitted** is the library's own: intent i (type i of the driver) is a mixture over
//! its modes, and an episode's observed speeds `z_1..z_T` have, under mode (i, k), the
//! likelihood `prod_t l_ikt` of the mode's Kalman filter ([`Mode::filter_step`], the very
//! function the belief's tracker runs), so an episode of type i has the likelihood
//! `sum_k w_ik prod_t l_ikt`. The mode is fixed within an episode, as the filters assume.
//!
//! **The fit** maximises within boxes (the ranges of `features_from_x` and `mode_from_x`:
//! for instance a lateral lookahead of at most 4 s, a time scale of at least 0.02 s, a speed
//! floor of at most 10 m/s), so a parameter that ends on a bound says that the form wants more
//! than the range allows. It alternates, for `rounds` rounds:
//! 1. expectation-maximisation per intent (`em_iterations` iterations): the responsibilities
//!    `r_ek ∝ w_ik prod_t l_ikt` of each episode e of the intent's type; the weights
//!    `w_ik = mean_e r_ek` (floored at `min_weight`, renormalised); each mode's parameters
//!    `(mu, ln Sigma, ln kv, kp, ln sa)` by Nelder-Mead on `sum_e r_ek log prod_t l_ikt`
//!    (started from the current ones);
//! 2. the pressure feature's shape (the library's `[features]`, shared by every mode and both
//!    scenarios), by Nelder-Mead on the logarithms of its parameters (the signed crossing scale
//!    as it is), on the total mixture log-likelihood with the modes fixed.
//!
//! The likelihood has (at least) two local optima in the crossing scale's sign, and a local
//! search stays on the side it starts from; `beliefsteer fit-modes` therefore fits from both
//! signs and chooses between them ([`crate::experiment::probe_response::fit_both_signs`]).
//!
//! It starts from a given library (the expert one) and ends with each mode's ego target set by
//! what its episodes did: a mode whose episodes mostly saw the human go first has the ego go
//! behind (gap 6 m, sd 3 m), otherwise ahead (gap 4 m, sd 2.5 m), with speed and lateral
//! spreads 1.5 m/s and 0.3 m, the expert library's values. Modes are named by their fitted
//! behaviour (target speed: `fast` above +0.5 m/s, `slow` below -0.5; pressure response: `press`
//! above +0.3 m/s^2, `yield` below -0.3, otherwise `steady`).
//!
//! The fit is deterministic: the same episodes and options give the same library on any number
//! of threads (parallel sums are collected and added in order).
//!
//! **The score** ([`score`]) is the held-out one-step predictive log-likelihood: for each
//! episode of type i, `log sum_k w_ik prod_t l_ikt = sum_t log p(z_t | z_<t, i)`, the exact
//! sequential predictive of the intent's mixture, summed over episodes and divided by the
//! number of predicted observations (nats per step). It scores any library of this form on the
//! same episodes, so the fitted and the expert libraries are compared side by side.

pub use super::modes::Score;
use super::modes::{EgoTarget, Mode, ModeLibrary, Place};
use crate::human::HumanType;
use crate::math::nelder_mead;
use crate::scenario::Interaction;
use rayon::prelude::*;

/// How the fit runs (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    pub rounds: usize,
    pub em_iterations: usize,
    /// Nelder-Mead evaluations per mode and M-step.
    pub mode_evaluations: usize,
    /// Nelder-Mead evaluations of the features per round.
    pub feature_evaluations: usize,
    /// The floor of a mode's weight within its intent.
    pub min_weight: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            rounds: 3,
            em_iterations: 6,
            mode_evaluations: 300,
            feature_evaluations: 300,
            min_weight: 0.02,
        }
    }
}

/// A sequence ready for the filters: the first observation and, per step, the pressure of the
/// state seen before it and the observed speed.
struct Prepared<'a> {
    seq: &'a Sequence,
    intent: usize,
    z0: f64,
    r: f64,
    phi: Vec<f64>,
}

impl<'a> Prepared<'a> {
    fn new(seq: &'a Sequence, lib: &ModeLibrary) -> Self {
        let mut p = Self {
            seq,
            intent: seq.human_type.index(),
            z0: seq.human_v.first().copied().unwrap_or(0.0),
            r: seq.sensor_velocity_sd * seq.sensor_velocity_sd,
            phi: Vec::new(),
        };
        p.refresh(lib);
        p
    }

    /// The pressures under `lib`'s features.
    fn refresh(&mut self, lib: &ModeLibrary) {
        let q = self.seq;
        let n = q.len().saturating_sub(1);
        self.phi.clear();
        self.phi.extend((0..n).map(|t| {
            lib.features
                .pressure(&q.interaction, &q.ego[t], q.human_s[t], q.human_v[t])
        }));
    }

    /// `log prod_t l_t` under `mode` (the tracker's filter, started as the tracker starts it:
    /// `v_ref` is the first observation).
    fn log_likelihood(&self, mode: &Mode) -> f64 {
        let mut f = mode.filter_init(self.z0, self.z0, self.r);
        let dt = self.seq.dt;
        self.phi
            .iter()
            .zip(self.seq.human_v.iter().skip(1))
            .map(|(&phi, &z)| mode.filter_step(&mut f, phi, z, dt, self.r))
            .sum()
    }

    fn steps(&self) -> usize {
        self.phi.len()
    }
}

/// `ln sum exp` of `x` (`-inf` for none; a non-finite largest term is returned as it is).
pub(crate) fn log_sum_exp(x: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = x.clone().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + x.map(|v| (v - m).exp()).sum::<f64>().ln()
}

/// `log sum_k w_ik prod_t l_ikt` of an episode under its type's intent.
fn mixture_log_likelihood(lib: &ModeLibrary, p: &Prepared<'_>) -> f64 {
    let intent = &lib.intents[p.intent];
    log_sum_exp(
        intent
            .modes
            .iter()
            .map(|m| m.weight.max(1e-300).ln() + p.log_likelihood(m)),
    )
}

/// The held-out score (module docs) per (scenario, type), in the order first seen, and the
/// total last (scenario and type `all`).
///
/// # Panics
/// If the library's intents are not the driver's three types in order (a fit's precondition,
/// checked by [`fit`]).
pub fn score(lib: &ModeLibrary, sequences: &[Sequence]) -> Vec<Score> {
    let prepared: Vec<Prepared<'_>> = sequences.iter().map(|q| Prepared::new(q, lib)).collect();
    let ll: Vec<f64> = prepared
        .par_iter()
        .map(|p| mixture_log_likelihood(lib, p))
        .collect();
    let mut out: Vec<Score> = Vec::new();
    for (p, l) in prepared.iter().zip(&ll) {
        let ty = p.seq.human_type.name();
        let at = match out
            .iter()
            .position(|s| s.scenario == p.seq.scenario && s.human_type == ty)
        {
            Some(i) => i,
            None => {
                out.push(Score {
                    scenario: p.seq.scenario.clone(),
                    human_type: ty.into(),
                    episodes: 0,
                    steps: 0,
                    log_likelihood: 0.0,
                });
                out.len() - 1
            }
        };
        out[at].episodes += 1;
        out[at].steps += p.steps();
        out[at].log_likelihood += l;
    }
    let total = Score {
        scenario: "all".into(),
        human_type: "all".into(),
        episodes: out.iter().map(|s| s.episodes).sum(),
        steps: out.iter().map(|s| s.steps).sum(),
        log_likelihood: out.iter().map(|s| s.log_likelihood).sum(),
    };
    out.push(total);
    out
}

/// Why a library cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error(
        "the starting library's intents are {found:?}: a fit needs the driver's three types in order (aggressive, neutral, cooperative)"
    )]
    Intents { found: Vec<String> },
    #[error("no episodes of the {0} type to fit its intent on")]
    NoEpisodes(&'static str),
}

const MAX_SPEED_GAIN: f64 = 5.0;

fn mode_to_x(m: &Mode) -> [f64; 5] {
    [
        m.target_speed[0],
        m.target_speed[1].ln(),
        m.speed_gain.max(1e-3).ln(),
        m.pressure_gain,
        m.accel_sd.ln(),
    ]
}

fn mode_from_x(x: &[f64], template: &Mode) -> Option<Mode> {
    let kv = x[2].exp();
    let (sigma, sa) = (x[1].exp(), x[4].exp());
    if !(kv <= MAX_SPEED_GAIN && (1e-4..=25.0).contains(&sigma) && (0.02..=5.0).contains(&sa)) {
        return None;
    }
    if x[0].abs() > 10.0 || x[3].abs() > 20.0 {
        return None;
    }
    Some(Mode {
        target_speed: [x[0], sigma],
        speed_gain: kv,
        pressure_gain: x[3],
        accel_sd: sa,
        ..template.clone()
    })
}

/// The logarithms of the features (`lateral_lookahead` and `near_time` may be 0, and are
/// floored at 1e-3 for the logarithm), except the crossing scale, which is signed and kept as it
/// is (its size within [0.01, 5]).
fn features_to_x(f: &super::modes::FeatureParams) -> [f64; 8] {
    [
        f.lateral_lookahead.max(1e-3).ln(),
        f.lateral_scale.ln(),
        f.longitudinal_scale.ln(),
        f.time_scale.ln(),
        f.near_time.max(1e-3).ln(),
        f.near_scale.ln(),
        f.speed_floor.ln(),
        f.crossing_scale,
    ]
}

fn features_from_x(x: &[f64]) -> Option<super::modes::FeatureParams> {
    let mut e: Vec<f64> = x.iter().map(|v| v.exp()).collect();
    e[7] = x[7];
    let f = super::modes::FeatureParams {
        lateral_lookahead: e[0],
        lateral_scale: e[1],
        longitudinal_scale: e[2],
        time_scale: e[3],
        near_time: e[4],
        near_scale: e[5],
        speed_floor: e[6],
        crossing_scale: e[7],
    };
    let within = (1e-3..=4.0).contains(&f.lateral_lookahead)
        && (0.02..=10.0).contains(&f.lateral_scale)
        && (0.1..=50.0).contains(&f.longitudinal_scale)
        && (0.02..=10.0).contains(&f.time_scale)
        && (1e-3..=20.0).contains(&f.near_time)
        && (0.02..=10.0).contains(&f.near_scale)
        && (0.1..=10.0).contains(&f.speed_floor)
        && (0.01..=5.0).contains(&f.crossing_scale.abs());
    within.then_some(f)
}

/// One recorded episode, as the ego saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// The scenario's name.
    pub scenario: String,
    pub interaction: Interaction,
    pub human_type: HumanType,
    pub trial: u32,
    /// Per step: the ego's path-frame state `(s, s_dot, d, d_dot)`.
    pub ego: Vec<[f64; 4]>,
    /// Per step: the interacting human's observed position and speed.
    pub human_s: Vec<f64>,
    pub human_v: Vec<f64>,
    /// Whether the human was further past its conflict entry than the ego past its own at the
    /// end (in the merge: ahead of the ego).
    pub human_first: bool,
    /// The world step (s).
    pub dt: f64,
    /// The sensor's speed noise (m/s).
    pub sensor_velocity_sd: f64,
}

impl Sequence {
    pub fn len(&self) -> usize {
        self.human_v.len()
    }

    pub fn is_empty(&self) -> bool {
        self.human_v.is_empty()
    }
}

/// What [`fit`] measured along the way.
#[derive(Debug, Clone, PartialEq)]
pub struct FitTrace {
    /// The training log-likelihood (nats per step) after each round.
    pub train_per_step: Vec<f64>,
}

fn check_intents(lib: &ModeLibrary) -> Result<(), FitError> {
    let names: Vec<String> = lib.intents.iter().map(|i| i.name.clone()).collect();
    let want: Vec<&str> = HumanType::ALL.iter().map(|t| t.name()).collect();
    if names != want {
        return Err(FitError::Intents { found: names });
    }
    Ok(())
}

/// The total training log-likelihood per step.
fn train_per_step(lib: &ModeLibrary, prepared: &[Prepared<'_>]) -> f64 {
    // Collected, then summed in order: the same result on any number of threads.
    let ll: f64 = prepared
        .par_iter()
        .map(|p| mixture_log_likelihood(lib, p))
        .collect::<Vec<f64>>()
        .iter()
        .sum();
    ll / prepared.iter().map(Prepared::steps).sum::<usize>().max(1) as f64
}

/// The E-step: each episode's posterior over `modes`, `r_ek ∝ w_k prod_t l_kt`.
fn responsibilities(modes: &[Mode], data: &[&Prepared<'_>]) -> Vec<Vec<f64>> {
    data.par_iter()
        .map(|p| {
            let l: Vec<f64> = modes
                .iter()
                .map(|m| m.weight.max(1e-300).ln() + p.log_likelihood(m))
                .collect();
            let z = log_sum_exp(l.iter().copied());
            l.iter().map(|v| (v - z).exp()).collect()
        })
        .collect()
}

/// One EM iteration of intent `i` (module docs).
fn em_step(lib: &mut ModeLibrary, i: usize, data: &[&Prepared<'_>], opts: &FitOptions) {
    let modes = lib.intents[i].modes.clone();
    let k = modes.len();
    let resp = responsibilities(&modes, data);
    // Weights.
    let mut w: Vec<f64> = (0..k)
        .map(|j| resp.iter().map(|r| r[j]).sum::<f64>() / data.len().max(1) as f64)
        .map(|v| v.max(opts.min_weight))
        .collect();
    let total: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= total);
    // M-step, each mode on its responsibility-weighted episodes.
    let fitted: Vec<Mode> = (0..k)
        .into_par_iter()
        .map(|j| {
            let m = &modes[j];
            let weighted: Vec<(f64, &Prepared<'_>)> = resp
                .iter()
                .zip(data)
                .filter(|(r, _)| r[j] > 1e-6)
                .map(|(r, p)| (r[j], *p))
                .collect();
            if weighted.is_empty() {
                return m.clone();
            }
            let objective = |x: &[f64]| match mode_from_x(x, m) {
                Some(mode) => -weighted
                    .iter()
                    .map(|(r, p)| r * p.log_likelihood(&mode))
                    .sum::<f64>(),
                None => f64::NAN,
            };
            let (x, _) = nelder_mead(objective, &mode_to_x(m), 0.3, 1e-6, opts.mode_evaluations);
            mode_from_x(&x, m).unwrap_or_else(|| m.clone())
        })
        .collect();
    for (j, mut m) in fitted.into_iter().enumerate() {
        m.weight = w[j];
        lib.intents[i].modes[j] = m;
    }
}

/// Fits `start`'s modes and features to `train` (module docs). Returns the fitted library (with
/// the start's provenance cleared) and the training trace.
pub fn fit(
    start: &ModeLibrary,
    train: &[Sequence],
    opts: &FitOptions,
    mut progress: impl FnMut(&str),
) -> Result<(ModeLibrary, FitTrace), FitError> {
    check_intents(start)?;
    let mut lib = start.clone();
    lib.provenance = None;
    let mut prepared: Vec<Prepared<'_>> = train
        .iter()
        .filter(|q| q.len() >= 2)
        .map(|q| Prepared::new(q, &lib))
        .collect();
    for ty in HumanType::ALL {
        if !prepared.iter().any(|p| p.intent == ty.index()) {
            return Err(FitError::NoEpisodes(ty.name()));
        }
    }
    let mut trace = FitTrace {
        train_per_step: Vec::new(),
    };
    for round in 0..opts.rounds {
        for it in 0..opts.em_iterations {
            for i in 0..lib.intents.len() {
                let data: Vec<&Prepared<'_>> = prepared.iter().filter(|p| p.intent == i).collect();
                em_step(&mut lib, i, &data, opts);
            }
            progress(&format!(
                "round {}/{} · EM {}/{} · {:.4} nats/step",
                round + 1,
                opts.rounds,
                it + 1,
                opts.em_iterations,
                train_per_step(&lib, &prepared)
            ));
        }
        // The features, with the modes fixed.
        let base = lib.clone();
        let sequences: Vec<&Sequence> = prepared.iter().map(|p| p.seq).collect();
        let objective = |x: &[f64]| {
            let Some(f) = features_from_x(x) else {
                return f64::NAN;
            };
            let mut l = base.clone();
            l.features = f;
            let ll: f64 = sequences
                .par_iter()
                .map(|q| mixture_log_likelihood(&l, &Prepared::new(q, &l)))
                .collect::<Vec<f64>>()
                .iter()
                .sum();
            -ll
        };
        let (x, _) = nelder_mead(
            objective,
            &features_to_x(&lib.features),
            0.2,
            1e-4,
            opts.feature_evaluations,
        );
        if let Some(f) = features_from_x(&x) {
            lib.features = f;
        }
        for p in prepared.iter_mut() {
            p.refresh(&lib);
        }
        let per_step = train_per_step(&lib, &prepared);
        progress(&format!(
            "round {}/{} · features · {per_step:.4} nats/step",
            round + 1,
            opts.rounds
        ));
        trace.train_per_step.push(per_step);
    }
    finish(&mut lib, &prepared);
    Ok((lib, trace))
}

/// Ego targets from who went first, and names from the fitted behaviour (module docs).
fn finish(lib: &mut ModeLibrary, prepared: &[Prepared<'_>]) {
    for (i, intent) in lib.intents.iter_mut().enumerate() {
        let data: Vec<&Prepared<'_>> = prepared.iter().filter(|p| p.intent == i).collect();
        let resp = responsibilities(&intent.modes, &data);
        let mut names: Vec<String> = Vec::new();
        for (j, m) in intent.modes.iter_mut().enumerate() {
            let (mut first, mut all) = (0.0, 0.0);
            for (r, p) in resp.iter().zip(&data) {
                all += r[j];
                if p.seq.human_first {
                    first += r[j];
                }
            }
            let behind = all > 0.0 && first / all > 0.5;
            m.ego_target = if behind {
                EgoTarget {
                    place: Place::Behind,
                    gap: 6.0,
                    gap_sd: 3.0,
                    speed_sd: 1.5,
                    lateral_sd: 0.3,
                }
            } else {
                EgoTarget {
                    place: Place::Ahead,
                    gap: 4.0,
                    gap_sd: 2.5,
                    speed_sd: 1.5,
                    lateral_sd: 0.3,
                }
            };
            let speed = if m.target_speed[0] > 0.5 {
                "fast-"
            } else if m.target_speed[0] < -0.5 {
                "slow-"
            } else {
                ""
            };
            let response = if m.pressure_gain > 0.3 {
                "press"
            } else if m.pressure_gain < -0.3 {
                "yield"
            } else {
                "steady"
            };
            let mut name = format!("{speed}{response}");
            let mut n = 2;
            while names.contains(&name) {
                name = format!("{speed}{response}-{n}");
                n += 1;
            }
            names.push(name.clone());
            m.name = name;
        }
    }
}

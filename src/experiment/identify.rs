//! Identification data: episodes of the simulated drivers against a persistently exciting ego,
//! recorded as the ego sees them, for fitting the mode library ([`crate::belief::fit`]) and for
//! the probe-response diagnostic ([`super::probe_response`]).
//!
//! **The exciting ego** ([`ExcitingEgo`]) drives a random sequence of probes, drawn from its own
//! counter-based stream of `(seed, trial)` so that every episode is reproducible: segments of
//! 0.5 to 2 s, each one of
//!
//! * *creep*: a small acceleration (0.2 to 0.8 m/s^2); in the merge it also nudges its lateral
//!   target to just short of the lane line, so part of its footprint leans over;
//! * *hold*: zero acceleration, the lateral target kept;
//! * *brake to yield*: braking at 0.8 to 3 m/s^2; in the merge, with probability one half, back
//!   to the ramp's centre;
//! * *press*: a firm acceleration (0.8 to 2.5 m/s^2); in the merge it moves into the lane.
//!
//! Speeds stay in `[0, v_0 + 5]` (a probe that would leave them holds instead); laterally it
//! follows its target with a critically damped PD law (gains 2 s^-2 and 2.8 s^-1, clipped at
//! 2.5 m/s^2). It never reads the human: the excitation is independent of the response, which
//! is what makes the fit's regressors informative.
//!
//! **What is recorded** ([`Sequence`]): per step, the ego's exact path-frame state and the
//! human's *observed* position and speed (the ego's sensor, with its noise), which is exactly
//! what the belief's tracker reads, plus who went first.

pub use crate::belief::fit::Sequence;
use crate::episode::{FinalRecord, Recorder, StepRecord, run_episode};
use crate::human::HumanType;
use crate::planner::{Observation, Plan, PlanStatus, Planner, PlannerContext};
use crate::rng::{CounterRng, Stream};
use crate::scenario::{Interaction, Scenario};
use crate::vehicle::PathControl;

/// One probe of the exciting ego's repertoire and of the diagnostic's fixed set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeKind {
    Creep,
    Hold,
    Brake,
    Press,
}

impl ProbeKind {
    pub const ALL: [ProbeKind; 4] = [Self::Creep, Self::Hold, Self::Brake, Self::Press];

    pub fn name(self) -> &'static str {
        match self {
            Self::Creep => "creep",
            Self::Hold => "hold",
            Self::Brake => "brake",
            Self::Press => "press",
        }
    }
}

/// Lateral PD law of the scripted egos: `a_d = kp (d* - d) - kd d_dot`, clipped.
const LATERAL_KP: f64 = 2.0;
const LATERAL_KD: f64 = 2.8;
const LATERAL_MAX: f64 = 2.5;
/// The scripted egos stay below their initial speed plus this (m/s).
const SPEED_HEADROOM: f64 = 5.0;

/// A lateral target and a longitudinal acceleration, held within the speed range.
fn scripted_control(obs: &Observation<'_>, v0: f64, a_s: f64, target_d: f64) -> PathControl {
    let xi = obs.ego_path;
    let v = xi.s_dot;
    let a_s = if (v <= 0.05 && a_s < 0.0) || (v >= v0 + SPEED_HEADROOM && a_s > 0.0) {
        0.0
    } else {
        a_s
    };
    let a_d =
        (LATERAL_KP * (target_d - xi.d) - LATERAL_KD * xi.d_dot).clamp(-LATERAL_MAX, LATERAL_MAX);
    PathControl { a_s, a_d }
}

/// Where a probe puts the merge's lateral target (`line_d` the lane line; 0 the ramp's centre,
/// `2 line_d` the lane's).
fn merge_target(kind: ProbeKind, current: f64, line_d: f64, back: bool) -> f64 {
    match kind {
        ProbeKind::Creep => current.max(line_d - 0.4),
        ProbeKind::Hold => current,
        ProbeKind::Brake if back => 0.0,
        ProbeKind::Brake => current,
        ProbeKind::Press => 2.0 * line_d,
    }
}

/// The persistently exciting ego (module docs).
#[derive(Debug, Clone, Default)]
pub struct ExcitingEgo {
    rng: Option<CounterRng>,
    interaction: Option<Interaction>,
    v0: f64,
    /// The current segment: its acceleration, end time and lateral target.
    accel: f64,
    until: f64,
    target_d: f64,
}

impl ExcitingEgo {
    fn next_segment(&mut self, t: f64) {
        let Some(rng) = self.rng.as_mut() else {
            return;
        };
        let kind = ProbeKind::ALL[((rng.uniform() * 4.0) as usize).min(3)];
        let strength = rng.uniform();
        let back = rng.uniform() < 0.5;
        self.until = t + rng.uniform_in(0.5, 2.0);
        self.accel = match kind {
            ProbeKind::Creep => 0.2 + 0.6 * strength,
            ProbeKind::Hold => 0.0,
            ProbeKind::Brake => -(0.8 + 2.2 * strength),
            ProbeKind::Press => 0.8 + 1.7 * strength,
        };
        if let Some(Interaction::Merge { line_d, .. }) = self.interaction {
            self.target_d = merge_target(kind, self.target_d, line_d, back);
        }
    }
}

impl Planner for ExcitingEgo {
    fn name(&self) -> &str {
        "exciting"
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        // Its own stream, disjoint from the world's.
        *self = Self {
            rng: Some(CounterRng::new(ctx.seed, ctx.trial, Stream::Excitation, 0)),
            interaction: Some(ctx.scenario.interaction()),
            ..Self::default()
        };
    }

    fn plan(&mut self, obs: &Observation<'_>, _diag: &mut [f64]) -> Plan {
        if obs.step == 0 {
            self.v0 = obs.ego.v;
        }
        if obs.t + 1e-9 >= self.until {
            self.next_segment(obs.t);
        }
        Plan {
            control: scripted_control(obs, self.v0, self.accel, self.target_d),
            status: PlanStatus::Nominal,
        }
    }
}

/// One probe of the diagnostic: the ego holds its speed (on the ramp's centre in the merge)
/// until `onset`, then applies `kind` at a fixed strength for `duration`, then holds again.
/// Strengths: creep +0.5 m/s^2 (and the merge's lean toward the line), brake -2 m/s^2, press
/// +2 m/s^2 (and, in the merge, the move into the lane).
#[derive(Debug, Clone)]
pub struct ScriptedProbe {
    pub kind: ProbeKind,
    pub onset: f64,
    pub duration: f64,
    interaction: Option<Interaction>,
    v0: f64,
    target_d: f64,
}

impl ScriptedProbe {
    pub fn new(kind: ProbeKind, onset: f64, duration: f64) -> Self {
        Self {
            kind,
            onset,
            duration,
            interaction: None,
            v0: 0.0,
            target_d: 0.0,
        }
    }

    /// The probe's acceleration.
    pub fn accel(kind: ProbeKind) -> f64 {
        match kind {
            ProbeKind::Creep => 0.5,
            ProbeKind::Hold => 0.0,
            ProbeKind::Brake => -2.0,
            ProbeKind::Press => 2.0,
        }
    }
}

impl Planner for ScriptedProbe {
    fn name(&self) -> &str {
        self.kind.name()
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        self.interaction = Some(ctx.scenario.interaction());
        self.target_d = 0.0;
    }

    fn plan(&mut self, obs: &Observation<'_>, _diag: &mut [f64]) -> Plan {
        if obs.step == 0 {
            self.v0 = obs.ego.v;
        }
        let on = obs.t + 1e-9 >= self.onset && obs.t + 1e-9 < self.onset + self.duration;
        let a = if on { Self::accel(self.kind) } else { 0.0 };
        if on && let Some(Interaction::Merge { line_d, .. }) = self.interaction {
            self.target_d = merge_target(self.kind, self.target_d, line_d, false);
        }
        Plan {
            control: scripted_control(obs, self.v0, a, self.target_d),
            status: PlanStatus::Nominal,
        }
    }
}

/// Progress past each car's conflict entry: `(ego, human)` (the merge's entry is common).
fn progress(g: &Interaction, ego_s: f64, human_s: f64) -> (f64, f64) {
    match *g {
        Interaction::Merge { .. } => (ego_s, human_s),
        Interaction::Crossing {
            ego_zone,
            human_zone,
        } => (ego_s - ego_zone.0, human_s - human_zone.0),
    }
}

/// Records a [`Sequence`] from an episode.
#[derive(Debug)]
pub struct SequenceRecorder {
    pub sequence: Sequence,
}

impl SequenceRecorder {
    pub fn new(scenario: &Scenario, human_type: HumanType, trial: u32) -> Self {
        Self {
            sequence: Sequence {
                scenario: scenario.name().to_string(),
                interaction: scenario.interaction(),
                human_type,
                trial,
                ego: Vec::new(),
                human_s: Vec::new(),
                human_v: Vec::new(),
                human_first: false,
                dt: scenario.dt,
                sensor_velocity_sd: scenario.common.sensor.velocity_std.max(1e-3),
            },
        }
    }
}

impl Recorder for SequenceRecorder {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        let x = s.ego_path;
        let q = &mut self.sequence;
        q.ego.push([x.s, x.s_dot, x.d, x.d_dot]);
        q.human_s.push(s.observed[0].s);
        q.human_v.push(s.observed[0].v);
    }

    fn on_finish(&mut self, last: &FinalRecord<'_>, _summary: &crate::episode::EpisodeSummary) {
        let (e, h) = progress(
            &self.sequence.interaction,
            last.ego_path.s,
            last.humans[0].s,
        );
        self.sequence.human_first = h > e;
    }
}

/// The scenario with every interacting human of type `ty`.
pub fn with_type(scenario: &Scenario, ty: HumanType) -> Scenario {
    let mut weights = [0.0; 3];
    weights[ty.index()] = 1.0;
    scenario.with_type_weights(weights)
}

/// Episodes `trials` of every type against the exciting ego under `seed`, in trial order and
/// type order (aggressive first), in parallel.
pub fn record_exciting(scenario: &Scenario, seed: u64, trials: u32) -> Vec<Sequence> {
    use rayon::prelude::*;
    let jobs: Vec<(HumanType, u32)> = HumanType::ALL
        .iter()
        .flat_map(|&ty| (0..trials).map(move |t| (ty, t)))
        .collect();
    let typed: Vec<Scenario> = HumanType::ALL
        .iter()
        .map(|&ty| with_type(scenario, ty))
        .collect();
    jobs.par_iter()
        .map(|&(ty, trial)| {
            let sc = &typed[ty.index()];
            let mut ego = ExcitingEgo::default();
            let mut rec = SequenceRecorder::new(sc, ty, trial);
            run_episode(sc, &mut ego, seed, trial, &mut [&mut rec]);
            rec.sequence
        })
        .collect()
}

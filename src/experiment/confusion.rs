//! Does the mode library explain each human type? The confusion matrix of the belief's most
//! likely intent against the CEI driver's true type.
//!
//! For each true type, `episodes` trials run with that type forced and a passive `idm` ego, so
//! the evidence is what the human does on its own and in reaction to ordinary driving, not to
//! probing (probing is `ours`'s business, and a fixed scripted probe provokes reactions, such as
//! emergency braking, that every type shares). A [`BeliefTracker`] follows the interacting human from the ego's noisy observations,
//! exactly as `ours` does, and after `after` seconds (or at the episode's end if it is shorter)
//! its most likely intent is counted against the true type. Intent i of the library is matched
//! with type i (aggressive, neutral, cooperative).
//!
//! **Any belief** that reads the human's type from the observations can be counted the same way
//! ([`TypeReader`], [`reader_confusion_matrices`]): the mode library's tracker above, and the
//! policy belief of shadow drivers ([`crate::belief::policy`], [`policy_confusion_matrices`]).
//!
//! **The oracle's recall** ([`ConfusionMatrix::oracle`]) says how far any belief could get on
//! the same episodes. The episodes of the three types start alike (the trial's draws do not
//! depend on the type), so for each trial the human's true positions and speeds under each type
//! are three known sequences. An oracle that knows them, and sees them through the sensor's
//! independent Gaussian noise on position and speed at every step up to the time, decides by
//! maximum likelihood; its expected recall per type is computed by Monte Carlo (`ORACLE_DRAWS`
//! noise draws per trial and type, Philox stream [`Stream::Oracle`]; exact ties, between types
//! that drove identically, are split evenly). With equal priors maximum likelihood maximises the
//! sum of the recalls, so no belief that reads the observed human has a larger *mean* recall,
//! and none has every row above that mean. That holds where the ego's own motion does not
//! depend on the human (the probing ego of the probe-response diagnostic); behind a reactive ego
//! (`idm`) the ego's path is further evidence that the oracle leaves out. The sensor's clip of
//! speeds at zero only removes information, so the bound holds for the clipped observations.

use crate::belief::modes::{Interaction, ModeLibrary};
use crate::belief::policy::PolicyLibrary;
use crate::belief::policy::PolicyObservation;
use crate::belief::{BeliefTracker, PolicyBelief};
use crate::config::FieldError;
use crate::episode::{Recorder, StepRecord, run_episode};
use crate::human::HumanType;
use crate::planner::{Planner, PlannerKind};
use crate::rng::{CounterRng, Stream};
use crate::scenario::{Scenario, ScenarioKind};

/// The interacting human's true `(t, s, v)` at one observation.
type Truth = (f64, f64, f64);

/// Noise draws per trial and type of the oracle's recall (module docs).
pub const ORACLE_DRAWS: u32 = 400;

/// Counts of (true type, most likely intent).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConfusionMatrix {
    pub scenario: String,
    /// The belief read: `modes` (the mode library's tracker) or `policy` (the shadow drivers).
    pub belief: String,
    /// `counts[true][predicted]`.
    pub counts: [[u32; 3]; 3],
    pub episodes_per_type: u32,
    pub after_seconds: f64,
    /// The oracle's expected recall per true type (module docs).
    pub oracle: [f64; 3],
}

impl ConfusionMatrix {
    /// The fraction of each true type identified correctly.
    pub fn recall(&self) -> [f64; 3] {
        std::array::from_fn(|i| {
            f64::from(self.counts[i][i]) / f64::from(self.counts[i].iter().sum::<u32>().max(1))
        })
    }

    /// The oracle's mean recall over the types: an upper bound on any belief's mean recall, and
    /// so on its smallest (module docs).
    pub fn oracle_mean(&self) -> f64 {
        self.oracle.iter().sum::<f64>() / 3.0
    }

    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "{} · {} · most likely intent after {:.1} s (rows: true type, {} episodes each; columns: belief; oracle: the recall of a maximum-likelihood classifier that knows each type's true trajectory from each start, mean {:.0}%)\n\n| true \\ belief | aggressive | neutral | cooperative | recall | oracle |\n|---|---:|---:|---:|---:|---:|\n",
            self.scenario,
            match self.belief.as_str() {
                "policy" => "policy belief (shadow drivers)",
                _ => "mode library",
            },
            self.after_seconds,
            self.episodes_per_type,
            100.0 * self.oracle_mean()
        );
        for (i, t) in HumanType::ALL.iter().enumerate() {
            let c = self.counts[i];
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.0}% | {:.0}% |\n",
                t.name(),
                c[0],
                c[1],
                c[2],
                100.0 * self.recall()[i],
                100.0 * self.oracle[i]
            ));
        }
        s
    }
}

/// A belief that follows the interacting human from the ego's observations in an episode, as
/// `ours` does (refused observations leave it unchanged).
pub struct Follower<'a> {
    pub tracker: BeliefTracker,
    library: &'a ModeLibrary,
    interaction: Interaction,
    dt: f64,
    sensor_sd: f64,
    gamma: f64,
}

impl<'a> Follower<'a> {
    pub fn new(scenario: &Scenario, library: &'a ModeLibrary, gamma: f64) -> Self {
        Self {
            tracker: BeliefTracker::new(library),
            library,
            interaction: scenario.interaction(),
            dt: scenario.dt,
            sensor_sd: scenario.common.sensor.velocity_std.max(1e-3),
            gamma,
        }
    }

    /// Feeds the step's observation of the interacting human.
    pub fn observe(&mut self, s: &StepRecord<'_>) {
        let h = s.observed[0];
        let _ = self.tracker.observe(
            self.library,
            &self.interaction,
            &s.ego_path,
            h.s,
            h.v,
            self.dt,
            self.sensor_sd,
            self.gamma,
        );
    }
}

/// What reads the interacting human's type from an episode's observations: a belief whose most
/// likely intent (or type hypothesis) is counted against the true type.
pub trait TypeReader {
    /// Takes one step's record.
    fn observe(&mut self, scenario: &Scenario, s: &StepRecord<'_>);
    /// The index of the most likely intent (0 aggressive, 1 neutral, 2 cooperative).
    fn verdict(&self) -> usize;
}

impl TypeReader for Follower<'_> {
    fn observe(&mut self, _scenario: &Scenario, s: &StepRecord<'_>) {
        Follower::observe(self, s);
    }
    fn verdict(&self) -> usize {
        self.tracker.belief.most_likely_intent()
    }
}

/// A policy belief ([`PolicyBelief`]) fed from an episode's records: what the ego knows at each
/// step, the command it applied over the last one included.
pub struct PolicyFollower {
    pub belief: PolicyBelief,
    last_command: f64,
    others: Vec<(f64, f64)>,
}

impl PolicyFollower {
    pub fn new(belief: PolicyBelief) -> Self {
        Self {
            belief,
            last_command: 0.0,
            others: Vec::new(),
        }
    }

    /// Feeds the step's record.
    pub fn observe(&mut self, scenario: &Scenario, s: &StepRecord<'_>) {
        let Some(h) = s.observed.first() else {
            return;
        };
        self.others.clear();
        self.others
            .extend(s.observed[1..].iter().map(|o| (o.s, o.v)));
        self.belief.observe(
            scenario,
            &PolicyObservation {
                ego: &s.ego,
                ego_path: &s.ego_path,
                ego_last_command: self.last_command,
                lane: h.lane,
                human: (h.s, h.v),
                others: &self.others,
            },
        );
        self.last_command = s.command.accel;
    }
}

impl TypeReader for PolicyFollower {
    fn observe(&mut self, scenario: &Scenario, s: &StepRecord<'_>) {
        PolicyFollower::observe(self, scenario, s);
    }
    fn verdict(&self) -> usize {
        self.belief.most_likely()
    }
}

/// Follows a reader through an episode and takes its verdict at each of the `after` times (at
/// the episode's end for those it does not reach).
struct Watcher<'a> {
    scenario: &'a Scenario,
    reader: Box<dyn TypeReader + 'a>,
    after: &'a [f64],
    verdicts: Vec<usize>,
    /// The interacting human's true `(t, s, v)` at each observation the belief took.
    truth: Vec<(f64, f64, f64)>,
}

impl Recorder for Watcher<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        if self.verdicts.len() == self.after.len() {
            return;
        }
        self.reader.observe(self.scenario, s);
        let h = s.humans[0];
        self.truth.push((s.t, h.s, h.v));
        while self.verdicts.len() < self.after.len()
            && s.t + 1e-9 >= self.after[self.verdicts.len()]
        {
            self.verdicts.push(self.reader.verdict());
        }
    }
}

/// The scenario with every interacting human of type `ty`.
pub use super::identify::with_type;

/// The confusion matrix (module docs) behind a passive `idm` ego.
pub fn confusion_matrix(
    kind: ScenarioKind,
    library: &ModeLibrary,
    episodes: u32,
    after: f64,
    seed: u64,
    gamma: f64,
) -> ConfusionMatrix {
    let make = || PlannerKind::Idm.build();
    confusion_matrices(kind, library, &make, episodes, &[after], seed, gamma)
        .pop()
        .expect("one matrix per time")
}

/// The confusion matrices behind the ego `make` builds, one per time of `after` (increasing),
/// from the same episodes.
pub fn confusion_matrices(
    kind: ScenarioKind,
    library: &ModeLibrary,
    make: &(dyn Fn() -> Box<dyn Planner> + Sync),
    episodes: u32,
    after: &[f64],
    seed: u64,
    gamma: f64,
) -> Vec<ConfusionMatrix> {
    let reader =
        |sc: &Scenario| -> Box<dyn TypeReader + '_> { Box::new(Follower::new(sc, library, gamma)) };
    let reader: &MakeReader<'_> = &reader;
    reader_confusion_matrices(kind, "modes", reader, make, episodes, after, seed)
}

/// The policy belief's ([`PolicyBelief`]) confusion matrices from the same episodes as
/// [`confusion_matrices`]; refused when the library has no settings for the scenario.
pub fn policy_confusion_matrices(
    kind: ScenarioKind,
    policy: &PolicyLibrary,
    make: &(dyn Fn() -> Box<dyn Planner> + Sync),
    episodes: u32,
    after: &[f64],
    seed: u64,
) -> Result<Vec<ConfusionMatrix>, FieldError> {
    let belief = policy.belief(kind.name())?;
    let reader = |_: &Scenario| -> Box<dyn TypeReader + '_> {
        Box::new(PolicyFollower::new(belief.clone()))
    };
    let reader: &MakeReader<'_> = &reader;
    Ok(reader_confusion_matrices(
        kind, "policy", reader, make, episodes, after, seed,
    ))
}

/// What builds a reader for one episode's scenario.
pub type MakeReader<'a> = dyn Fn(&Scenario) -> Box<dyn TypeReader + 'a> + Sync + 'a;

/// The confusion matrices of the readers that `reader` builds (named `belief` in the
/// matrices), behind the ego `make` builds, one
/// per time of `after` (increasing), from the same episodes as [`confusion_matrices`].
pub fn reader_confusion_matrices(
    kind: ScenarioKind,
    belief: &str,
    reader: &MakeReader<'_>,
    make: &(dyn Fn() -> Box<dyn Planner> + Sync),
    episodes: u32,
    after: &[f64],
    seed: u64,
) -> Vec<ConfusionMatrix> {
    use rayon::prelude::*;
    let base = Scenario::builtin(kind);
    let typed: Vec<Scenario> = HumanType::ALL
        .iter()
        .map(|&t| with_type(&base, t))
        .collect();
    let jobs: Vec<(HumanType, u32)> = HumanType::ALL
        .iter()
        .flat_map(|&ty| (0..episodes).map(move |t| (ty, t)))
        .collect();
    let runs: Vec<(HumanType, Vec<usize>, Vec<Truth>)> = jobs
        .par_iter()
        .map(|&(ty, trial)| {
            let sc = &typed[ty.index()];
            let mut planner = make();
            let mut w = Watcher {
                scenario: sc,
                reader: reader(sc),
                after,
                verdicts: Vec::new(),
                truth: Vec::new(),
            };
            run_episode(sc, planner.as_mut(), seed, trial, &mut [&mut w]);
            while w.verdicts.len() < after.len() {
                let v = w.reader.verdict();
                w.verdicts.push(v);
            }
            (ty, w.verdicts, w.truth)
        })
        .collect();
    let sensor = &base.common.sensor;
    let sd = (sensor.position_std, sensor.velocity_std);
    after
        .iter()
        .enumerate()
        .map(|(j, &a)| {
            let mut counts = [[0u32; 3]; 3];
            for (ty, v, _) in &runs {
                counts[ty.index()][v[j].min(2)] += 1;
            }
            // Jobs are type-major: trial t of type i is job i * episodes + t.
            let mut oracle = [0.0; 3];
            for trial in 0..episodes as usize {
                let truths: [&[(f64, f64, f64)]; 3] =
                    std::array::from_fn(|i| runs[i * episodes as usize + trial].2.as_slice());
                let r = oracle_recall(&truths, a, sd, seed, trial as u32, j as u32);
                for (o, x) in oracle.iter_mut().zip(r) {
                    *o += x / f64::from(episodes.max(1));
                }
            }
            ConfusionMatrix {
                scenario: kind.name().into(),
                belief: belief.into(),
                counts,
                episodes_per_type: episodes,
                after_seconds: a,
                oracle,
            }
        })
        .collect()
}

/// The oracle's expected recall per true type on one trial (module docs): the three types'
/// true `(t, s, v)` sequences, the steps up to `after` that all three reached, the sensor's
/// position and speed noise `sd`.
#[doc(hidden)]
pub fn oracle_recall(
    truths: &[&[(f64, f64, f64)]; 3],
    after: f64,
    sd: (f64, f64),
    seed: u64,
    trial: u32,
    which: u32,
) -> [f64; 3] {
    let n = truths
        .iter()
        .map(|q| q.iter().take_while(|x| x.0 <= after + 1e-9).count())
        .min()
        .unwrap_or(0);
    // Standardised differences: with z = m_i + noise, the log-likelihood of type k is
    // -|z - m_k|^2 / 2 in units of the noise.
    let (ss, sv) = (sd.0.max(1e-9), sd.1.max(1e-9));
    let std_of = |q: &[(f64, f64, f64)]| -> Vec<f64> {
        q[..n]
            .iter()
            .flat_map(|&(_, s, v)| [s / ss, v / sv])
            .collect()
    };
    let m: [Vec<f64>; 3] = std::array::from_fn(|i| std_of(truths[i]));
    let mut recall = [0.0; 3];
    for (i, ri) in recall.iter_mut().enumerate() {
        // Types whose sequence is exactly the true one tie with it in every draw.
        let same: Vec<bool> = (0..3).map(|k| m[k] == m[i]).collect();
        let ties = same.iter().filter(|&&b| b).count() as f64;
        let others: Vec<usize> = (0..3).filter(|&k| !same[k]).collect();
        if others.is_empty() {
            *ri = 1.0 / ties;
            continue;
        }
        // Type k beats the truth when |z - m_k|^2 < |z - m_i|^2, i.e. with z = m_i + e when
        // e . (m_k - m_i) > |m_k - m_i|^2 / 2.
        let diffs: Vec<Vec<f64>> = others
            .iter()
            .map(|&k| m[k].iter().zip(&m[i]).map(|(a, b)| a - b).collect())
            .collect();
        let half: Vec<f64> = diffs
            .iter()
            .map(|d| 0.5 * d.iter().map(|x| x * x).sum::<f64>())
            .collect();
        let mut rng = CounterRng::new(seed, trial, Stream::Oracle, which * 3 + i as u32);
        let mut wins = 0.0;
        let mut e = vec![0.0; m[i].len()];
        for _ in 0..ORACLE_DRAWS {
            for x in e.iter_mut() {
                *x = rng.normal();
            }
            let beaten = diffs
                .iter()
                .zip(&half)
                .any(|(d, h)| d.iter().zip(&e).map(|(a, b)| a * b).sum::<f64>() > *h);
            if !beaten {
                wins += 1.0 / ties;
            }
        }
        *ri = wins / f64::from(ORACLE_DRAWS);
    }
    recall
}

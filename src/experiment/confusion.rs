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

use crate::belief::BeliefTracker;
use crate::belief::modes::{Interaction, ModeLibrary};
use crate::episode::{Recorder, StepRecord, run_episode};
use crate::human::HumanType;
use crate::planner::{Planner, PlannerKind};
use crate::scenario::{Scenario, ScenarioKind};

/// Counts of (true type, most likely intent).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConfusionMatrix {
    pub scenario: String,
    /// `counts[true][predicted]`.
    pub counts: [[u32; 3]; 3],
    pub episodes_per_type: u32,
    pub after_seconds: f64,
}

impl ConfusionMatrix {
    /// The fraction of each true type identified correctly.
    pub fn recall(&self) -> [f64; 3] {
        std::array::from_fn(|i| {
            f64::from(self.counts[i][i]) / f64::from(self.counts[i].iter().sum::<u32>().max(1))
        })
    }

    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "{} · most likely intent after {:.1} s (rows: true type, {} episodes each; columns: belief)\n\n| true \\ belief | aggressive | neutral | cooperative | recall |\n|---|---:|---:|---:|---:|\n",
            self.scenario, self.after_seconds, self.episodes_per_type
        );
        for (i, t) in HumanType::ALL.iter().enumerate() {
            let c = self.counts[i];
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.0}% |\n",
                t.name(),
                c[0],
                c[1],
                c[2],
                100.0 * self.recall()[i]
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

/// Follows the interacting human's belief through an episode and takes its most likely intent
/// at each of the `after` times (at the episode's end for those it does not reach).
struct Watcher<'a> {
    follower: Follower<'a>,
    after: &'a [f64],
    verdicts: Vec<usize>,
}

impl Recorder for Watcher<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        if self.verdicts.len() == self.after.len() {
            return;
        }
        self.follower.observe(s);
        let tracker = &self.follower.tracker;
        while self.verdicts.len() < self.after.len()
            && s.t + 1e-9 >= self.after[self.verdicts.len()]
        {
            self.verdicts.push(tracker.belief.most_likely_intent());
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
    let verdicts: Vec<(HumanType, Vec<usize>)> = jobs
        .par_iter()
        .map(|&(ty, trial)| {
            let sc = &typed[ty.index()];
            let mut planner = make();
            let mut w = Watcher {
                follower: Follower::new(sc, library, gamma),
                after,
                verdicts: Vec::new(),
            };
            run_episode(sc, planner.as_mut(), seed, trial, &mut [&mut w]);
            while w.verdicts.len() < after.len() {
                w.verdicts
                    .push(w.follower.tracker.belief.most_likely_intent());
            }
            (ty, w.verdicts)
        })
        .collect();
    after
        .iter()
        .enumerate()
        .map(|(j, &a)| {
            let mut counts = [[0u32; 3]; 3];
            for (ty, v) in &verdicts {
                counts[ty.index()][v[j].min(2)] += 1;
            }
            ConfusionMatrix {
                scenario: kind.name().into(),
                counts,
                episodes_per_type: episodes,
                after_seconds: a,
            }
        })
        .collect()
}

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
use crate::planner::PlannerKind;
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

struct Probe<'a> {
    tracker: BeliefTracker,
    library: &'a ModeLibrary,
    interaction: Interaction,
    dt: f64,
    sensor_sd: f64,
    gamma: f64,
    after: f64,
    verdict: Option<usize>,
}

impl Recorder for Probe<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        if self.verdict.is_some() {
            return;
        }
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
        if s.t + 1e-9 >= self.after {
            self.verdict = Some(self.tracker.belief.most_likely_intent());
        }
    }
}

/// The scenario with every interacting human of type `ty`.
pub fn with_type(scenario: &Scenario, ty: HumanType) -> Scenario {
    let mut weights = [0.0; 3];
    weights[ty.index()] = 1.0;
    scenario.with_type_weights(weights)
}

/// The confusion matrix (module docs).
pub fn confusion_matrix(
    kind: ScenarioKind,
    library: &ModeLibrary,
    episodes: u32,
    after: f64,
    seed: u64,
    gamma: f64,
) -> ConfusionMatrix {
    let base = Scenario::builtin(kind);
    let mut counts = [[0u32; 3]; 3];
    for ty in HumanType::ALL {
        let sc = with_type(&base, ty);
        let mut planner = PlannerKind::Idm.build();
        for trial in 0..episodes {
            let mut probe = Probe {
                tracker: BeliefTracker::new(library),
                library,
                interaction: sc.interaction(),
                dt: sc.dt,
                sensor_sd: sc.common.sensor.velocity_std.max(1e-3),
                gamma,
                after,
                verdict: None,
            };
            run_episode(&sc, planner.as_mut(), seed, trial, &mut [&mut probe]);
            let predicted = probe
                .verdict
                .unwrap_or_else(|| probe.tracker.belief.most_likely_intent());
            counts[ty.index()][predicted.min(2)] += 1;
        }
    }
    ConfusionMatrix {
        scenario: kind.name().into(),
        counts,
        episodes_per_type: episodes,
        after_seconds: after,
    }
}

//! Where the planners' belief over the human's intent comes from (the planner file's `intents`
//! key).
//!
//! Every planner that carries a belief (`ours` and its ablations, `ap-ih`, `cc-mpc`, `ap-mp`)
//! runs the mode library's hierarchical tracker: its filters weight the modes within each
//! intent, and its Eq. 1-3 update weights the intents. With `intents = "policy"` (the default)
//! the intents' weights come instead from the policy belief ([`crate::belief::policy`]): shadow
//! CEI drivers at the identified settings of `experiments/policy.toml`, fed what the ego sees.
//! After each tracker update, [`IntentReader::observe`] feeds the same observation to the policy
//! belief and replaces the tracker's `pi` with its posterior
//! ([`HierarchicalBelief::set_intents`]); the modes' weights within each intent are the
//! tracker's, untouched. Everything downstream reads that one belief: the mode weights
//! `omega = pi w` of the mixture, the active modes, the entropy and its lookahead `E[H]` (whose
//! future updates are predicted with the mode library's responses, from the policy posterior as
//! the prior), the trace's `pi_<intent>` and the records' beliefs.
//!
//! Why: the mode library's Gaussian responses cannot carry when the driver replans, and behind
//! `ours` its intent posterior named the true type after 3 s in 23 to 80% of held-out episodes,
//! where the policy belief named it in 82 to 100% (the README's "The policy belief").
//! `intents = "modes"` keeps the mode library's own intent update (the behaviour before).
//!
//! **A scenario the library has no types for** (the symmetric `cei-merge`, a scenario written
//! outside the engine) runs on the mode library's own intent update, as with `intents =
//! "modes"`: the policy belief needs a type's identified settings, and a planner without them
//! still plans. The command line says so on standard error when it runs such a pair
//! ([`super::PlannerConfig::intents_note`]).
//!
//! **No persistence.** The policy belief's hypotheses are the driver's types, which do not change
//! within an episode, and its posterior is the softmax of the cumulative log-likelihoods: the
//! planner's `gamma` (the paper's intent persistence) is not applied to it. Applied, it cost
//! recall and changed no outcome measurably: behind the probing ego on the 100 held-out episodes
//! per type, the intersection's recall after 3 s fell from 94 / 83 / 84% to 94 / 81 / 78%
//! (aggressive / neutral / cooperative), and on 100 trials per scenario of the training seed 11,
//! `ours`, `ours-noprobe` and `cc-mpc` had the same outcomes within two episodes per type.

use super::Observation;
use crate::belief::HierarchicalBelief;
use crate::belief::policy::{PolicyBelief, PolicyLibrary, PolicyObservation};
use crate::scenario::Scenario;

/// The policy belief of one episode, with the scenario it simulates.
#[derive(Debug, Clone)]
struct Episode {
    scenario: Box<Scenario>,
    belief: Box<PolicyBelief>,
}

/// Feeds the policy belief and puts its posterior in charge of a tracker's intents (module
/// docs); with no policy library it does nothing and the mode library's own update stands.
#[derive(Debug, Clone, Default)]
pub struct IntentReader {
    library: Option<PolicyLibrary>,
    episode: Option<Episode>,
    others: Vec<(f64, f64)>,
}

impl IntentReader {
    /// A reader of `library`'s policy belief; `None`: the mode library's own intents.
    pub fn new(library: Option<PolicyLibrary>) -> Self {
        Self {
            library,
            episode: None,
            others: Vec::new(),
        }
    }

    /// Starts an episode of `scenario`. A scenario that the library has no types for runs on
    /// the mode library's own intent update (module docs).
    pub fn reset(&mut self, scenario: &Scenario) {
        self.episode = self.library.as_ref().and_then(|lib| {
            lib.belief(scenario.name()).ok().map(|b| Episode {
                scenario: Box::new(scenario.clone()),
                belief: Box::new(b),
            })
        });
    }

    /// Feeds the step's observation (the interacting human is `obs.others[0]`) to the policy
    /// belief and writes its posterior into `belief`'s intents. Call it after the tracker's own
    /// update of the step. Without a policy belief for the episode, or with a belief whose
    /// intents do not match the library's types (refused by the planner file's validation),
    /// `belief` is left as the tracker made it.
    pub fn observe(&mut self, obs: &Observation<'_>, belief: &mut HierarchicalBelief) {
        let Some(Episode {
            scenario,
            belief: policy,
        }) = self.episode.as_mut()
        else {
            return;
        };
        let Some(h) = obs.others.first() else {
            return;
        };
        self.others.clear();
        self.others
            .extend(obs.others[1..].iter().map(|o| (o.s, o.v)));
        policy.observe(
            scenario,
            &PolicyObservation {
                ego: &obs.ego,
                ego_path: &obs.ego_path,
                ego_last_command: obs.last_command.accel,
                lane: h.lane,
                human: (h.s, h.v),
                others: &self.others,
            },
        );
        let _ = belief.set_intents(&policy.posterior());
    }
}

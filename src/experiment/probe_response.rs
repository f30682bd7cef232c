//! Does the mode library answer the ego's probes as the simulated drivers do? The
//! probe-response diagnostic (`beliefsteer probe-response`).
//!
//! **Measured response.** From the same starts (seed, trials `0..episodes`, every type forced in
//! turn), the ego runs each probe of the fixed set [`ScriptedProbe`] (creep, brake, press) and the
//! reference probe *hold*: it holds its speed until `onset`, applies the probe for `duration`,
//! then holds again. The human's response to a probe at `tau` after the onset is the difference
//! of its true speed under the probe and under hold, `dv(tau) = v_probe(onset + tau) -
//! v_hold(onset + tau)`, averaged over the starts where both episodes last that long; its sign is
//! the sign of `d(a_human)/d(u_ego)` for that probe (for brake, whose `u_ego` is negative, a
//! positive `dv` means the human accelerates as the ego slows).
//!
//! **Predicted response.** For each mode, the same difference under the mode's noise-free model
//! `v' = v + dt (kv (v_ref + v*_post - v) + kp phi)`, `s' = s + v dt`, started at the onset from
//! the tracker's state (the filter's speed estimate and its posterior mean of `v*`, after the
//! observations up to the onset) and driven by each episode's recorded ego states (the last one
//! held, at its speed, past the episode's end). The intent's prediction is the modes' average
//! under their library weights.
//!
//! **Sign agreement** is counted over the (scenario, type, probe) cells at `tau` = 1 s: a cell
//! whose measured response exceeds the sensor's speed noise in size agrees when the intent's
//! prediction has its sign; a cell where the driver does not react (|dv| at most the noise)
//! agrees only if the prediction is that small too.
//!
//! **Confusion** ([`super::confusion::confusion_matrices`]): the belief's most likely intent
//! against the true type at 1 s and 3 s, behind a passive ego (`idm`) and behind a probing one
//! (the persistently exciting ego of [`super::identify`], whose probes are drawn anew in every
//! episode), on the same seed.

use super::confusion::{ConfusionMatrix, Follower, confusion_matrices, policy_confusion_matrices};
use super::identify::{ExcitingEgo, ProbeKind, ScriptedProbe, with_type};
use crate::belief::fit::{FitError, FitOptions, FitTrace, Sequence, fit};
use crate::belief::modes::Candidate;
use crate::belief::policy::PolicyLibrary;
use crate::belief::{BeliefTracker, ModeLibrary};
use crate::episode::{Recorder, StepRecord, run_episode};
use crate::human::HumanType;
use crate::planner::{Planner, PlannerKind};
use crate::scenario::{Interaction, Scenario, ScenarioKind};

/// The response times (s after the onset).
pub const HORIZONS: [f64; 3] = [0.5, 1.0, 2.0];
/// The horizon at which signs are compared.
pub const SIGN_HORIZON: usize = 1;
/// The probes compared with hold.
pub const PROBES: [ProbeKind; 3] = [ProbeKind::Creep, ProbeKind::Brake, ProbeKind::Press];

/// How the diagnostic runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeResponseOptions {
    pub episodes: u32,
    pub seed: u64,
    /// When the probe starts (s).
    pub onset: f64,
    /// How long it lasts (s).
    pub duration: f64,
    /// The belief's intent persistence.
    pub gamma: f64,
}

impl Default for ProbeResponseOptions {
    fn default() -> Self {
        Self {
            episodes: 100,
            seed: 12,
            onset: 1.0,
            duration: 2.0,
            gamma: 0.95,
        }
    }
}

/// One (scenario, type, probe) cell.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Cell {
    pub scenario: String,
    pub human_type: String,
    pub probe: String,
    /// Starts that lasted to each horizon in both episodes.
    pub episodes: [u32; 3],
    /// The mean measured `dv` at each horizon (m/s; NaN where no start lasted).
    pub measured: [f64; 3],
    /// Its standard error.
    pub measured_se: [f64; 3],
    /// The intent's predicted `dv` (weight average of its modes).
    pub predicted: [f64; 3],
    /// Each mode's predicted `dv`, with its name.
    pub modes: Vec<(String, [f64; 3])>,
    /// Whether the driver reacts at the sign horizon (|measured| above the noise).
    pub reacts: bool,
    pub agrees: bool,
}

/// The diagnostic's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProbeResponse {
    pub cells: Vec<Cell>,
    /// The sensor's speed noise (m/s), the threshold of a reaction.
    pub noise: f64,
    /// `(scenario, ego, matrices at 1 s and 3 s)`, ego `passive` or `probing`: the mode
    /// library's, then the policy belief's (each matrix's `belief` says which).
    pub confusion: Vec<(String, String, Vec<ConfusionMatrix>)>,
}

impl ProbeResponse {
    /// The fraction of cells that agree.
    pub fn sign_agreement(&self) -> f64 {
        let n = self.cells.len().max(1) as f64;
        self.cells.iter().filter(|c| c.agrees).count() as f64 / n
    }

    /// The confusion matrices of `belief` (`modes` or `policy`) behind `ego` (`passive` or
    /// `probing`), every scenario.
    pub fn matrices<'a>(
        &'a self,
        belief: &'a str,
        ego: &'a str,
    ) -> impl Iterator<Item = &'a ConfusionMatrix> {
        self.confusion
            .iter()
            .filter(move |(_, e, _)| e == ego)
            .flat_map(|(_, _, m)| m.iter())
            .filter(move |m| m.belief == belief)
    }

    /// The cells as a Markdown table.
    pub fn cells_markdown(&self) -> String {
        let mut s = format!(
            "Response to each probe: dv = v_human(probe) - v_human(hold), m/s, at 0.5 / 1 / 2 s after the onset (mean over starts; measured ± standard error, and the library's intent prediction). Sign agreement at 1 s, noise {:.2} m/s: {:.0}% of {} cells.\n\n| scenario | type | probe | measured | predicted | reacts | agrees |\n|---|---|---|---|---|---|---|\n",
            self.noise,
            100.0 * self.sign_agreement(),
            self.cells.len()
        );
        let f3 = |v: &[f64; 3]| format!("{:+.2} / {:+.2} / {:+.2}", v[0], v[1], v[2]);
        for c in &self.cells {
            s.push_str(&format!(
                "| {} | {} | {} | {} (±{:.2}) | {} | {} | {} |\n",
                c.scenario,
                c.human_type,
                c.probe,
                f3(&c.measured),
                c.measured_se[SIGN_HORIZON],
                f3(&c.predicted),
                if c.reacts { "yes" } else { "no" },
                if c.agrees { "yes" } else { "no" },
            ));
        }
        s
    }

    /// The cells as CSV (long: one row per source, `measured`, `intent` or `mode:<name>`).
    pub fn cells_csv(&self) -> String {
        let mut s = String::from(
            "scenario,human_type,probe,source,dv_0.5s,dv_1s,dv_2s,episodes_0.5s,episodes_1s,episodes_2s,reacts,agrees\n",
        );
        for c in &self.cells {
            let mut row = |src: &str, v: &[f64; 3]| {
                s.push_str(&format!(
                    "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                    c.scenario,
                    c.human_type,
                    c.probe,
                    src,
                    v[0],
                    v[1],
                    v[2],
                    c.episodes[0],
                    c.episodes[1],
                    c.episodes[2],
                    c.reacts,
                    c.agrees
                ));
            };
            row("measured", &c.measured);
            row("intent", &c.predicted);
            for (name, v) in &c.modes {
                row(&format!("mode:{name}"), v);
            }
        }
        s
    }

    /// The confusion matrices as CSV.
    pub fn confusion_csv(&self) -> String {
        let mut s =
            String::from("scenario,ego,after_s,belief_form,true_type,belief,count,oracle_recall\n");
        for (scenario, ego, ms) in &self.confusion {
            for m in ms {
                for (i, t) in HumanType::ALL.iter().enumerate() {
                    for (j, b) in HumanType::ALL.iter().enumerate() {
                        s.push_str(&format!(
                            "{scenario},{ego},{},{},{},{},{},{}\n",
                            m.after_seconds,
                            m.belief,
                            t.name(),
                            b.name(),
                            m.counts[i][j],
                            m.oracle[i]
                        ));
                    }
                }
            }
        }
        s
    }
}

/// What one scripted episode leaves: the ego's path states, the human's true speeds and the
/// tracker at the onset.
struct Run {
    ego: Vec<[f64; 4]>,
    human_v: Vec<f64>,
    at_onset: Option<(BeliefTracker, f64)>,
}

struct RunRecorder<'a> {
    follower: Follower<'a>,
    onset_step: usize,
    run: Run,
}

impl Recorder for RunRecorder<'_> {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        let x = s.ego_path;
        self.run.ego.push([x.s, x.s_dot, x.d, x.d_dot]);
        self.run.human_v.push(s.humans[0].v);
        self.follower.observe(s);
        if s.step as usize == self.onset_step {
            self.run.at_onset = Some((self.follower.tracker.clone(), s.observed[0].s));
        }
    }
}

fn scripted_run(
    sc: &Scenario,
    lib: &ModeLibrary,
    kind: ProbeKind,
    o: &ProbeResponseOptions,
    trial: u32,
) -> Run {
    let mut ego = ScriptedProbe::new(kind, o.onset, o.duration);
    let mut rec = RunRecorder {
        follower: Follower::new(sc, lib, o.gamma),
        onset_step: (o.onset / sc.dt).round() as usize,
        run: Run {
            ego: Vec::new(),
            human_v: Vec::new(),
            at_onset: None,
        },
    };
    run_episode(sc, &mut ego, o.seed, trial, &mut [&mut rec]);
    rec.run
}

/// Each mode's predicted human speed at the horizons, along `run`'s ego, from the onset.
fn predict(lib: &ModeLibrary, g: &Interaction, run: &Run, onset: usize, dt: f64) -> Vec<[f64; 3]> {
    let Some((tracker, s0)) = &run.at_onset else {
        return vec![[f64::NAN; 3]; lib.num_modes()];
    };
    let steps: Vec<usize> = HORIZONS.iter().map(|h| (h / dt).round() as usize).collect();
    let last = *steps.last().expect("horizons");
    lib.modes()
        .zip(&tracker.filters)
        .map(|(m, f)| {
            let (mut s, mut v) = (*s0, f.v);
            let mut out = [f64::NAN; 3];
            for k in 0..last {
                let t = onset + k;
                let ego = match run.ego.get(t) {
                    Some(e) => *e,
                    None => {
                        let e = *run.ego.last().expect("an episode has a step");
                        let extra = (t + 1 - run.ego.len()) as f64 * dt;
                        [e[0] + e[1] * extra, e[1], e[2], 0.0]
                    }
                };
                let phi: f64 = lib.features.pressure(g, &ego, s, v);
                let a = m.accel(f.vt, v, phi);
                s += v * dt;
                v = (v + a * dt).max(0.0);
                for (j, &st) in steps.iter().enumerate() {
                    if k + 1 == st {
                        out[j] = v;
                    }
                }
            }
            out
        })
        .collect()
}

fn mean_se(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = if x.len() > 1 {
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, (var / n).sqrt())
}

/// The cells of one scenario (module docs).
pub fn response_cells(
    kind: ScenarioKind,
    lib: &ModeLibrary,
    o: &ProbeResponseOptions,
) -> Vec<Cell> {
    use rayon::prelude::*;
    let base = Scenario::builtin(kind);
    let g = base.interaction();
    let dt = base.dt;
    let onset = (o.onset / dt).round() as usize;
    let noise = base.common.sensor.velocity_std;
    let steps: Vec<usize> = HORIZONS.iter().map(|h| (h / dt).round() as usize).collect();
    let weights: Vec<(usize, f64)> = lib
        .intents
        .iter()
        .enumerate()
        .flat_map(|(i, intent)| intent.modes.iter().map(move |m| (i, m.weight)))
        .collect();
    let names: Vec<String> = lib.modes().map(|m| m.name.clone()).collect();
    let mut cells = Vec::new();
    for ty in HumanType::ALL {
        let sc = with_type(&base, ty);
        // Per start: the hold run, then each probe's run, each with its modes' predictions.
        let runs: Vec<Vec<(Run, Vec<[f64; 3]>)>> = (0..o.episodes)
            .into_par_iter()
            .map(|trial| {
                std::iter::once(ProbeKind::Hold)
                    .chain(PROBES)
                    .map(|k| {
                        let run = scripted_run(&sc, lib, k, o, trial);
                        let predicted = predict(lib, &g, &run, onset, dt);
                        (run, predicted)
                    })
                    .collect()
            })
            .collect();
        for (p, probe) in PROBES.iter().enumerate() {
            let mut measured: [Vec<f64>; 3] = Default::default();
            let mut per_mode: Vec<[Vec<f64>; 3]> = vec![Default::default(); lib.num_modes()];
            for r in &runs {
                let ((hold, ph), (run, pp)) = (&r[0], &r[p + 1]);
                for (j, &st) in steps.iter().enumerate() {
                    let at = onset + st;
                    if let (Some(a), Some(b)) = (run.human_v.get(at), hold.human_v.get(at)) {
                        measured[j].push(a - b);
                        for (k, pm) in per_mode.iter_mut().enumerate() {
                            pm[j].push(pp[k][j] - ph[k][j]);
                        }
                    }
                }
            }
            let stats: Vec<(f64, f64)> = measured.iter().map(|x| mean_se(x)).collect();
            let mode_means: Vec<[f64; 3]> = per_mode
                .iter()
                .map(|pm| std::array::from_fn(|j| mean_se(&pm[j]).0))
                .collect();
            let intent = ty.index();
            let predicted: [f64; 3] = std::array::from_fn(|j| {
                weights
                    .iter()
                    .zip(&mode_means)
                    .filter(|((i, _), _)| *i == intent)
                    .map(|((_, w), m)| w * m[j])
                    .sum()
            });
            let m1 = stats[SIGN_HORIZON].0;
            let p1 = predicted[SIGN_HORIZON];
            let reacts = m1.abs() > noise;
            let agrees = if reacts {
                m1.signum() == p1.signum() && p1 != 0.0
            } else {
                p1.abs() <= noise
            };
            cells.push(Cell {
                scenario: kind.name().into(),
                human_type: ty.name().into(),
                probe: probe.name().into(),
                episodes: std::array::from_fn(|j| measured[j].len() as u32),
                measured: std::array::from_fn(|j| stats[j].0),
                measured_se: std::array::from_fn(|j| stats[j].1),
                predicted,
                modes: weights
                    .iter()
                    .zip(&mode_means)
                    .zip(&names)
                    .filter(|(((i, _), _), _)| *i == intent)
                    .map(|((_, m), n)| (n.clone(), *m))
                    .collect(),
                reacts,
                agrees,
            });
        }
    }
    cells
}

/// The fit from `start` and from `start` with its crossing scale's sign flipped, each scored on
/// the training seed by the sign agreement of its probe responses with the driver's
/// ([`response_cells`], `episodes` starts of `train_seed` per scenario
/// and type); the one that agrees best is kept, ties going to the higher training likelihood.
///
/// Why: the one-step likelihood has a local optimum on each side of the crossing scale's sign.
/// On the positive side the crossing pressure becomes a step on who arrives first (its time
/// scale at the range's floor), which predicts the speeds a step ahead slightly better but
/// answers no probe; on the negative side it is smooth and answers the probes with the
/// driver's sign. The likelihood weighs the few steps that follow a probe no more than any
/// other step, while the planner uses the library for exactly those: predicting the answer to
/// its own actions. The choice reads only the training seed, so the held-out checks stay held
/// out.
pub fn fit_both_signs(
    start: &ModeLibrary,
    train: &[Sequence],
    opts: &FitOptions,
    train_seed: u64,
    episodes: u32,
    mut progress: impl FnMut(&str),
) -> Result<(ModeLibrary, FitTrace, Vec<Candidate>), FitError> {
    let mut fits = Vec::new();
    for sign in [1.0, -1.0] {
        let mut s = start.clone();
        s.features.crossing_scale *= sign;
        let c0 = s.features.crossing_scale;
        let (lib, trace) = fit(&s, train, opts, |m| {
            progress(&format!("crossing scale from {c0:+.2}: {m}"))
        })?;
        progress(&format!(
            "crossing scale from {c0:+.2}: probe responses on the training seed"
        ));
        let o = ProbeResponseOptions {
            episodes,
            seed: train_seed,
            ..ProbeResponseOptions::default()
        };
        let cells: Vec<_> = crate::scenario::ScenarioKind::PAPER
            .iter()
            .flat_map(|&k| response_cells(k, &lib, &o))
            .collect();
        let agreement =
            cells.iter().filter(|c| c.agrees).count() as f64 / cells.len().max(1) as f64;
        let candidate = Candidate {
            start_crossing_scale: c0,
            crossing_scale: lib.features.crossing_scale,
            train_per_step: trace.train_per_step.last().copied().unwrap_or(f64::NAN),
            train_sign_agreement: agreement,
            selected: false,
        };
        fits.push((lib, trace, candidate));
    }
    let best = (0..fits.len())
        .max_by(|&a, &b| {
            let (x, y) = (&fits[a].2, &fits[b].2);
            x.train_sign_agreement
                .total_cmp(&y.train_sign_agreement)
                .then(x.train_per_step.total_cmp(&y.train_per_step))
        })
        .expect("two fits");
    fits[best].2.selected = true;
    let candidates = fits.iter().map(|f| f.2.clone()).collect();
    let (lib, trace, _) = fits.swap_remove(best);
    Ok((lib, trace, candidates))
}

/// The whole diagnostic over the paper's scenarios: the mode library `lib`'s responses and
/// confusion, and the policy belief's (`policy`) confusion from the same episodes; refused when
/// `policy` has no settings for a paper scenario.
pub fn probe_response(
    lib: &ModeLibrary,
    policy: &PolicyLibrary,
    o: &ProbeResponseOptions,
) -> Result<ProbeResponse, crate::config::FieldError> {
    let mut cells = Vec::new();
    let mut confusion = Vec::new();
    let mut noise = 0.0f64;
    for kind in ScenarioKind::PAPER {
        noise = noise.max(Scenario::builtin(kind).common.sensor.velocity_std);
        cells.extend(response_cells(kind, lib, o));
        let passive = || PlannerKind::Idm.build();
        let probing = || Box::new(ExcitingEgo::default()) as Box<dyn Planner>;
        for (ego, make) in [
            (
                "passive",
                &passive as &(dyn Fn() -> Box<dyn Planner> + Sync),
            ),
            ("probing", &probing),
        ] {
            let m = confusion_matrices(kind, lib, make, o.episodes, &[1.0, 3.0], o.seed, o.gamma);
            confusion.push((kind.name().to_string(), ego.to_string(), m));
            let m = policy_confusion_matrices(kind, policy, make, o.episodes, &[1.0, 3.0], o.seed)?;
            confusion.push((kind.name().to_string(), ego.to_string(), m));
        }
    }
    Ok(ProbeResponse {
        cells,
        noise,
        confusion,
    })
}

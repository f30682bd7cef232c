//! The identification episodes (every type of the CEI driver in both paper scenarios against
//! the persistently exciting ego, as `beliefsteer fit-modes` records them) as one CSV, with
//! what the ego sees *and* the driver's truth: its true position and speed, the acceleration it
//! applied, its perceived risk and whether it replanned. For studies of the mode library's form
//! outside the engine (`experiments/mode_form/study.py` reads it).
//!
//! ```sh
//! cargo run --release -p beliefsteer --example identification_csv -- 11 100 /tmp/train.csv
//! ```
//!
//! Arguments: the experiment seed, the trials per scenario and type, the output file.

use beliefsteer::episode::{Recorder, StepRecord, run_episode};
use beliefsteer::experiment::identify::{ExcitingEgo, with_type};
use beliefsteer::human::HumanType;
use beliefsteer::scenario::{Interaction, Scenario, ScenarioKind};
use std::io::Write;

/// One CSV row per step (from `t` on; the episode's columns are prepended by `main`).
struct Rows(Vec<String>);

impl Recorder for Rows {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        let x = s.ego_path;
        let d = s.decisions[0];
        self.0.push(format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t,
            x.s,
            x.s_dot,
            x.d,
            x.d_dot,
            s.observed[0].s,
            s.observed[0].v,
            s.humans[0].s,
            s.humans[0].v,
            d.accel,
            d.perceived_risk,
            u8::from(d.replanned)
        ));
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [seed, trials, out] = args.as_slice() else {
        anyhow::bail!("usage: identification_csv SEED TRIALS OUT.csv");
    };
    let seed: u64 = seed.parse()?;
    let trials: u32 = trials.parse()?;
    let mut text = String::from(
        "scenario,type,trial,g0,g1,g2,g3,t,es,ev,ed,edd,hs,hv,ths,thv,acc,risk,replan\n",
    );
    for kind in [ScenarioKind::MERGE, ScenarioKind::INTERSECTION] {
        let base = Scenario::builtin(kind);
        // The conflict's geometry: the merge's lane line and ramp end, or the crossing's zones.
        let g = match base.interaction() {
            Interaction::Merge { line_d, ramp_end } => [line_d, ramp_end, 0.0, 0.0],
            Interaction::Crossing {
                ego_zone,
                human_zone,
            } => [ego_zone.0, ego_zone.1, human_zone.0, human_zone.1],
        };
        for ty in HumanType::ALL {
            let sc = with_type(&base, ty);
            for trial in 0..trials {
                let mut ego = ExcitingEgo::default();
                let mut rows = Rows(Vec::new());
                run_episode(&sc, &mut ego, seed, trial, &mut [&mut rows]);
                for r in rows.0 {
                    text.push_str(&format!(
                        "{},{},{trial},{},{},{},{},{r}\n",
                        sc.name(),
                        ty.index(),
                        g[0],
                        g[1],
                        g[2],
                        g[3]
                    ));
                }
            }
        }
    }
    beliefsteer::output::write_atomic(std::path::Path::new(out), text.as_bytes())?;
    let mut stdout = std::io::stdout();
    writeln!(stdout, "wrote {out}")?;
    Ok(())
}

//! The behaviour pin: the records and traces of a fixed set of episodes (every planner, both
//! scenarios, five (seed, trial) pairs), on the CPU reference evaluator, hashed value by value.
//!
//! Refactors keep these hashes; a change that alters behaviour on purpose updates
//! `tests/pins/episodes.json` in a commit of its own that says which values moved and by how much.
//! The hash covers every record column but the timing ones (`planner_ms_*`) and every trace
//! column but the timing ones (names ending in `_ms`): values, not file bytes (f64 bit patterns,
//! with every NaN hashed alike).
//!
//! * `BELIEFSTEER_PIN_WRITE=1` rewrites the pin file from the current build.
//! * `BELIEFSTEER_PIN_DUMP=DIR` also writes every episode's values to `DIR` (one JSON file per
//!   episode), so that two builds can be compared value by value when the pin moves.

use beliefsteer::backend::Backend;
use beliefsteer::episode::{Recorder, TraceRecorder};
use beliefsteer::experiment::runner::{EpisodeRecord, Job, run_job};
use beliefsteer::planner::{PlannerConfig, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

const PLANNERS: [PlannerKind; 8] = [
    PlannerKind::Idm,
    PlannerKind::Ours,
    PlannerKind::OursNoprobe,
    PlannerKind::OursNocvar,
    PlannerKind::OursFlat,
    PlannerKind::ApIh,
    PlannerKind::CcMpc,
    PlannerKind::ApMp,
];

/// (seed, trial): the reproduction's seed, the tuning seed and two more.
const EPISODES: [(u64, u32); 5] = [(2026, 0), (2026, 1), (0, 1), (7, 3), (11, 5)];

/// One pinned episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Pin {
    scenario: String,
    planner: String,
    seed: u64,
    trial: u32,
    /// Readable headline values (checked too, so a failure says what changed).
    outcome: String,
    steps: u32,
    /// FNV-1a over the record's values (timing aside), as 16 hex digits.
    record: String,
    /// FNV-1a over the trace's values (timing columns aside), as 16 hex digits.
    trace: String,
}

#[derive(Default)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
    fn f64(&mut self, x: f64) {
        // Every NaN alike: a cell that does not apply, whatever its payload.
        let bits = if x.is_nan() {
            f64::NAN.to_bits()
        } else {
            x.to_bits()
        };
        self.bytes(&bits.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.bytes(&(s.len() as u64).to_le_bytes());
        self.bytes(s.as_bytes());
    }
    fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The record's values that are a function of the job: every column but the timing ones.
fn record_values(r: &EpisodeRecord) -> BTreeMap<String, serde_json::Value> {
    let mut v = serde_json::to_value(r).expect("a record serialises");
    let map = v.as_object_mut().expect("a record is an object");
    map.remove("planner_ms_mean");
    map.remove("planner_ms_max");
    map.clone().into_iter().collect()
}

fn hash_record(r: &EpisodeRecord) -> String {
    let mut h = Fnv::new();
    for s in [
        &r.scenario,
        &r.planner,
        &r.human_type,
        &r.outcome,
        &r.backend,
    ] {
        h.str(s);
    }
    h.bytes(&r.seed.to_le_bytes());
    h.bytes(&r.trial.to_le_bytes());
    h.bytes(&[u8::from(r.success)]);
    for n in [r.steps, r.fallback_steps, r.qp_failures] {
        h.bytes(&n.to_le_bytes());
    }
    for x in [r.time_to_complete, r.min_gap] {
        h.f64(x.unwrap_or(f64::NAN));
        h.bytes(&[u8::from(x.is_some())]);
    }
    for x in [
        r.mean_velocity,
        r.mean_abs_long_jerk,
        r.mean_abs_angular_jerk,
        r.duration,
        r.final_entropy,
    ] {
        h.f64(x);
    }
    for (name, x) in r.belief_intents.iter().zip(&r.final_belief) {
        h.str(name);
        h.f64(*x);
    }
    h.hex()
}

fn is_timing(column: &str) -> bool {
    column.ends_with("_ms")
}

fn run(
    kind: ScenarioKind,
    planner: PlannerKind,
    seed: u64,
    trial: u32,
) -> (Pin, serde_json::Value) {
    let scenario = Scenario::builtin(kind);
    let config = PlannerConfig::default();
    let job = Job {
        scenario: kind,
        planner,
        seed,
        trial,
        point: 0,
    };
    let mut tracer = TraceRecorder::default();
    let record = {
        let mut extra: Vec<&mut dyn Recorder> = vec![&mut tracer];
        run_job(&job, &scenario, &config, &Backend::Reference, &mut extra)
    };
    let cols = tracer.trace.columns();
    let mut h = Fnv::new();
    let mut dump = serde_json::Map::new();
    for (name, values) in &cols.numeric {
        if is_timing(name) {
            continue;
        }
        h.str(name);
        for &x in values {
            h.f64(x);
        }
        dump.insert(
            name.clone(),
            values
                .iter()
                .map(|&x| {
                    if x.is_finite() {
                        serde_json::json!(x)
                    } else {
                        serde_json::Value::Null
                    }
                })
                .collect(),
        );
    }
    for why in &cols.fallback {
        match why {
            Some(w) => h.str(w),
            None => h.bytes(&[0xff]),
        }
    }
    dump.insert("fallback".into(), serde_json::json!(cols.fallback));
    let values = serde_json::json!({ "record": record_values(&record), "trace": dump });
    let pin = Pin {
        scenario: record.scenario.clone(),
        planner: record.planner.clone(),
        seed,
        trial,
        outcome: record.outcome.clone(),
        steps: record.steps,
        record: hash_record(&record),
        trace: h.hex(),
    };
    (pin, values)
}

fn pin_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/pins/episodes.json")
}

#[test]
fn records_and_traces_match_the_pin() {
    let jobs: Vec<(ScenarioKind, PlannerKind, u64, u32)> = ScenarioKind::PAPER
        .into_iter()
        .flat_map(|k| {
            PLANNERS
                .into_iter()
                .flat_map(move |p| EPISODES.into_iter().map(move |(s, t)| (k, p, s, t)))
        })
        .collect();
    let got: Vec<(Pin, serde_json::Value)> = jobs
        .par_iter()
        .map(|&(k, p, s, t)| run(k, p, s, t))
        .collect();
    if let Ok(dir) = std::env::var("BELIEFSTEER_PIN_DUMP") {
        std::fs::create_dir_all(&dir).unwrap();
        for (pin, values) in &got {
            let name = format!(
                "{}-{}-s{}-t{}.json",
                pin.scenario, pin.planner, pin.seed, pin.trial
            );
            std::fs::write(
                PathBuf::from(&dir).join(name),
                serde_json::to_string(values).unwrap(),
            )
            .unwrap();
        }
    }
    let pins: Vec<Pin> = got.into_iter().map(|(p, _)| p).collect();
    if std::env::var_os("BELIEFSTEER_PIN_WRITE").is_some() {
        std::fs::create_dir_all(pin_path().parent().unwrap()).unwrap();
        let text = serde_json::to_string_pretty(&pins).unwrap() + "\n";
        std::fs::write(pin_path(), text).unwrap();
        return;
    }
    let text = std::fs::read_to_string(pin_path())
        .expect("tests/pins/episodes.json (write it with BELIEFSTEER_PIN_WRITE=1)");
    let want: Vec<Pin> = serde_json::from_str(&text).expect("the pin file parses");
    assert_eq!(want.len(), pins.len(), "the pin covers every episode");
    let moved: Vec<String> = want
        .iter()
        .zip(&pins)
        .filter(|(w, g)| w != g)
        .map(|(w, g)| format!("pinned {w:?}\n   now {g:?}"))
        .collect();
    assert!(
        moved.is_empty(),
        "{} of {} pinned episodes changed:\n{}",
        moved.len(),
        pins.len(),
        moved.join("\n")
    );
}

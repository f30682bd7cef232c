//! Determinism is a contract: the same seed and trial give the same episode, bit for bit, in any
//! thread, in any order; and the sensor noise depends only on (seed, trial, step).

use beliefsteer::episode::{Recorder, StepRecord, TraceRecorder, run_episode};
use beliefsteer::planner::{Observation, Plan, Planner, PlannerContext, PlannerKind};
use beliefsteer::scenario::{Scenario, ScenarioKind};

/// FNV-1a over the bits of every vehicle state of every row.
fn trace_hash(scenario: &Scenario, trial: u32) -> u64 {
    let mut planner = PlannerKind::Idm.build();
    let mut rec = TraceRecorder::default();
    run_episode(scenario, planner.as_mut(), 0, trial, &mut [&mut rec]);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f64| {
        for b in x.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x100_0000_01b3);
        }
    };
    for r in &rec.trace.rows {
        for x in [r.t, r.ego.x, r.ego.y, r.ego.heading, r.ego.v] {
            eat(x);
        }
        for s in &r.humans {
            eat(s.s);
            eat(s.v);
        }
    }
    h
}

#[test]
fn episodes_are_identical_in_any_thread_and_order() {
    for kind in ScenarioKind::PAPER {
        let sc = Scenario::builtin(kind);
        let serial: Vec<u64> = (0..16).map(|t| trace_hash(&sc, t)).collect();
        // Reverse order, four threads at once.
        let mut parallel = vec![0u64; 16];
        std::thread::scope(|s| {
            for (k, chunk) in parallel.chunks_mut(4).enumerate() {
                let sc = &sc;
                s.spawn(move || {
                    for (j, slot) in chunk.iter_mut().enumerate().rev() {
                        *slot = trace_hash(sc, (4 * k + j) as u32);
                    }
                });
            }
        });
        assert_eq!(serial, parallel, "{kind}");
        // Different trials are different episodes.
        let mut distinct = serial.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 16);
    }
}

/// A planner that brakes gently and records nothing: used to show that the noise the ego sees
/// does not depend on what the ego does.
struct Coast;
impl Planner for Coast {
    fn name(&self) -> &str {
        "coast"
    }
    fn reset(&mut self, _ctx: &PlannerContext<'_>) {}
    fn plan(&mut self, _obs: &Observation<'_>, _d: &mut [f64]) -> Plan {
        Plan::nominal(-0.5, 0.0)
    }
}

/// Collects observed-minus-true errors of the interacting human.
#[derive(Default)]
struct NoiseProbe {
    pos: Vec<f64>,
    vel: Vec<f64>,
}
impl Recorder for NoiseProbe {
    fn on_step(&mut self, s: &StepRecord<'_>) {
        self.pos.push(s.observed[0].s - s.humans[0].s);
        // Speeds near zero are clipped at zero; the episodes here never get there.
        self.vel.push(s.observed[0].v - s.humans[0].v);
    }
}

fn sd(xs: &[f64]) -> f64 {
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

#[test]
fn sensor_noise_has_the_configured_spread_and_ignores_the_planner() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let mut all = NoiseProbe::default();
    for trial in 0..40 {
        let mut a = NoiseProbe::default();
        let mut b = NoiseProbe::default();
        run_episode(&sc, &mut Coast, 0, trial, &mut [&mut a]);
        run_episode(
            &sc,
            PlannerKind::Idm.build().as_mut(),
            0,
            trial,
            &mut [&mut b],
        );
        // Step k's position noise is the same draw whatever the planner did.
        let n = a.pos.len().min(b.pos.len());
        for k in 0..n {
            assert!((a.pos[k] - b.pos[k]).abs() < 1e-9, "trial {trial} step {k}");
        }
        all.pos.extend(a.pos);
        all.vel.extend(a.vel);
    }
    let n = all.pos.len() as f64;
    // Configured 0.2 m and 0.1 m/s; the standard error of a sample sd is sd / sqrt(2n).
    let (sp, sv) = (sd(&all.pos), sd(&all.vel));
    assert!(
        (sp - 0.2).abs() < 4.0 * 0.2 / (2.0 * n).sqrt(),
        "position sd {sp} over {n}"
    );
    assert!(
        (sv - 0.1).abs() < 4.0 * 0.1 / (2.0 * n).sqrt(),
        "velocity sd {sv} over {n}"
    );
}

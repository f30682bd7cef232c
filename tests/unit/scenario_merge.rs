//! Tests of `beliefsteer::scenario::merge`.

use beliefsteer::scenario::config::Interval;
use beliefsteer::scenario::merge::*;
use beliefsteer::scenario::{Scenario, ScenarioKind};

/// The built-in file's merge model.
fn builtin() -> Merge {
    let mut t: toml::Table = TYPE.file.parse().unwrap();
    for k in beliefsteer::scenario::config::COMMON_KEYS {
        t.remove(k);
    }
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    Merge::new(
        beliefsteer::config::deserialize(toml::Value::Table(t)).unwrap(),
        &sc.common,
    )
}

#[test]
fn starts_are_in_range() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    super::scenario::check_starts(&sc);
    let m = builtin();
    let init = &m.config.initial;
    assert_eq!(init.ego_speed, Interval { lo: 7.0, hi: 10.0 });
    assert_eq!(init.human_speed, Interval { lo: 8.0, hi: 12.0 });
    for trial in 0..200 {
        let a = sc.initial_condition(42, trial);
        assert!(a.ego.v >= init.ego_speed.lo && a.ego.v <= init.ego_speed.hi);
        let h = &a.humans[0];
        assert!(h.state.v >= init.human_speed.lo && h.state.v <= init.human_speed.hi);
        // Arrival times at the merge point are within the configured ranges.
        let mp = m.config.road.merge_point;
        let t_e = (mp - a.ego.x) / a.ego.v;
        let t_h = (mp - h.state.s) / h.state.v;
        let (ta, off) = (init.ego_arrival_time, init.arrival_offset);
        assert!(t_e >= ta.lo - 1e-9 && t_e <= ta.hi + 1e-9);
        assert!(t_h - t_e >= off.lo - 1e-9 && t_h - t_e <= off.hi + 1e-9);
        assert_eq!(a.humans.len(), 1 + m.config.traffic.count as usize);
    }
}

/// The start of seed 7, trial 3 is pinned: a change to the streams or the draw order shows
/// up here.
#[test]
fn pinned_initial_condition() {
    let sc = Scenario::builtin(ScenarioKind::MERGE);
    let a = sc.initial_condition(7, 3);
    let got = format!(
        "{:.6} {:.6} {:.6} {:.6} {:?}",
        a.ego.x, a.ego.v, a.humans[0].state.s, a.humans[0].state.v, a.human_type
    );
    assert_eq!(got, "-17.725680 7.467875 -28.728508 11.054512 Aggressive");
}

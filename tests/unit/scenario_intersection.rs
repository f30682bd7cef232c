//! Tests of `beliefsteer::scenario::intersection`.

use beliefsteer::scenario::intersection::*;
use beliefsteer::scenario::{Scenario, ScenarioKind};

#[test]
fn starts_are_in_range() {
    let sc = Scenario::builtin(ScenarioKind::INTERSECTION);
    super::scenario::check_starts(&sc);
    let mut t: toml::Table = TYPE.file.parse().unwrap();
    for k in beliefsteer::scenario::config::COMMON_KEYS {
        t.remove(k);
    }
    let config: IntersectionConfig =
        beliefsteer::config::deserialize(toml::Value::Table(t)).unwrap();
    let init = config.initial.clone();
    let w = config.road.lane_width;
    assert_eq!(sc.dt, 0.1);
    for trial in 0..200 {
        let a = sc.initial_condition(42, trial);
        assert!(a.ego.v >= init.ego_speed.lo && a.ego.v <= init.ego_speed.hi);
        let h = &a.humans[0];
        assert!(h.state.v >= init.human_speed.lo && h.state.v <= init.human_speed.hi);
        // Arrival times at the centre of the square are within the configured ranges.
        let t_e = (-0.5 * w - a.ego.y) / a.ego.v;
        let t_h = (0.5 * w - h.state.s) / h.state.v;
        let (ta, off) = (init.ego_arrival_time, init.arrival_offset);
        assert!(t_e >= ta.lo - 1e-9 && t_e <= ta.hi + 1e-9);
        assert!(t_h - t_e >= off.lo - 1e-9 && t_h - t_e <= off.hi + 1e-9);
    }
}

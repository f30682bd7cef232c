//! `idm`: a passive reference ego. It follows its lane with the intelligent driver model and
//! merges (or crosses) by a gap-acceptance rule; it never tries to influence the human, and it
//! holds no belief about the human's type.
//!
//! **Merge.** On the ramp it drives the IDM toward its desired speed, with the end of the ramp as
//! a standing obstacle and the nearest main-lane vehicle ahead as a (softened) leader, so that it
//! slots in behind traffic it cannot pass. From the observed main-lane vehicles it takes the lead
//! (nearest ahead of its centre) and lag (nearest behind) and accepts the gap between them when
//!
//! ```text
//! lead gap >= s0 + tau_lead v_ego + tau_close max(0, v_ego - v_lead)
//! lag gap  >= s0 + tau_lag  v_lag + tau_close max(0, v_lag - v_ego)
//! ```
//!
//! When the gap is rejected because of the lag vehicle, it gives that gap up and drops back to
//! slot in behind the lag vehicle. Once accepted it steers into the lane with a critically damped PD law on the lateral offset
//! (`a_d = k_p (d* - d) - k_d d_dot`, clipped), and follows the main-lane lead with the IDM. It
//! aborts back to the ramp centre if, before its centre crosses the lane line, either gap drops
//! below `abort_fraction` of its threshold.
//!
//! **Intersection.** It predicts, at constant speed, when the human enters and leaves the
//! conflict zone, and when it itself would leave it accelerating at `accel_go`. It goes if it
//! clears the zone `safety_time` before the human enters, or if the human clears it
//! `safety_time` before the ego enters; otherwise it stops at a line `stop_margin` before the
//! zone (IDM with a standing virtual leader). Once its front has passed the stop line it commits.

use super::{Observation, Plan, Planner, PlannerContext};
use crate::human::idm::{IdmParams, Leader};
use crate::scenario::Interaction;
use crate::vehicle::{EgoLimits, Footprint};
use serde::{Deserialize, Serialize};

/// Parameters of the `idm` planner (defaults in [`Default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdmPlannerParams {
    /// Desired speed above the initial speed (m/s). Default 1.0.
    pub speed_gain: f64,
    /// IDM time headway (s). Default 1.2.
    pub time_headway: f64,
    /// IDM acceleration (m/s^2). Default 1.5.
    pub accel_max: f64,
    /// IDM comfortable deceleration (m/s^2). Default 2.0.
    pub decel_comfort: f64,
    /// IDM standstill gap and the gap-acceptance s0 (m). Default 2.0.
    pub min_gap: f64,
    /// Strongest braking it accepts to slot in behind a main-lane vehicle (m/s^2). Default 3.0.
    pub slot_decel_max: f64,
    /// Critical lead headway (s). Default 0.6.
    pub tau_lead: f64,
    /// Critical lag headway (s). Default 0.8.
    pub tau_lag: f64,
    /// Extra gap per m/s of closing speed (s). Default 1.5.
    pub tau_close: f64,
    /// Fraction of the thresholds below which a merge is aborted. Default 0.5.
    pub abort_fraction: f64,
    /// Lateral PD gains and the lateral acceleration bound. Defaults 2.0 s^-2, 2.6 s^-1, 2.5 m/s^2.
    pub lateral_kp: f64,
    pub lateral_kd: f64,
    pub lateral_accel_max: f64,
    /// Intersection: required time margin (s). Default 1.5.
    pub safety_time: f64,
    /// Intersection: acceleration assumed when it goes (m/s^2). Default 1.5.
    pub accel_go: f64,
    /// Intersection: stop line distance before the conflict zone (m). Default 1.0.
    pub stop_margin: f64,
}

impl Default for IdmPlannerParams {
    fn default() -> Self {
        Self {
            speed_gain: 1.0,
            time_headway: 1.2,
            accel_max: 1.5,
            decel_comfort: 2.0,
            min_gap: 2.0,
            slot_decel_max: 3.0,
            tau_lead: 0.6,
            tau_lag: 0.8,
            tau_close: 1.5,
            abort_fraction: 0.5,
            lateral_kp: 2.0,
            lateral_kd: 2.6,
            lateral_accel_max: 2.5,
            safety_time: 1.5,
            accel_go: 1.5,
            stop_margin: 1.0,
        }
    }
}

/// The `idm` planner.
#[derive(Debug, Clone)]
pub struct IdmPlanner {
    params: IdmPlannerParams,
    interaction: Option<Interaction>,
    footprint: Footprint,
    limits: EgoLimits,
    idm: IdmParams,
    committed: bool,
}

const DIAGNOSTICS: &[&str] = &["idm_committed", "idm_lead_gap", "idm_lag_gap"];

impl IdmPlanner {
    pub fn new(params: IdmPlannerParams) -> Self {
        Self {
            params,
            interaction: None,
            footprint: Footprint {
                length: 4.5,
                width: 1.8,
            },
            limits: EgoLimits {
                accel_min: -6.0,
                accel_max: 3.0,
                yaw_rate_max: 0.6,
                speed_max: 20.0,
            },
            idm: IdmParams {
                desired_speed: 10.0,
                time_headway: params.time_headway,
                accel_max: params.accel_max,
                decel_comfort: params.decel_comfort,
                min_gap: params.min_gap,
            },
            committed: false,
        }
    }

    fn lateral(&self, d: f64, d_dot: f64, target: f64) -> f64 {
        let p = &self.params;
        (p.lateral_kp * (target - d) - p.lateral_kd * d_dot)
            .clamp(-p.lateral_accel_max, p.lateral_accel_max)
    }

    /// The merge: `line_d` the lane line, `ramp_end` the end of the ego's lane.
    fn plan_merge(
        &mut self,
        line_d: f64,
        ramp_end: f64,
        obs: &Observation<'_>,
        diag: &mut [f64],
    ) -> Plan {
        let p = self.params;
        let len = self.footprint.length;
        let xi = obs.ego_path;
        let (x, v) = (xi.s, xi.s_dot);
        let mut lead: Option<(f64, f64)> = None;
        let mut lag: Option<(f64, f64)> = None;
        for o in obs.others {
            if o.s > x {
                if lead.is_none_or(|l| o.s < l.0) {
                    lead = Some((o.s, o.v));
                }
            } else if lag.is_none_or(|l| o.s > l.0) {
                lag = Some((o.s, o.v));
            }
        }
        let lead_gap = lead.map(|(s, _)| s - x - len);
        let lag_gap = lag.map(|(s, _)| x - s - len);
        let need_lead =
            lead.map(|(_, vl)| p.min_gap + p.tau_lead * v + p.tau_close * (v - vl).max(0.0));
        let need_lag =
            lag.map(|(_, vg)| p.min_gap + p.tau_lag * vg + p.tau_close * (vg - v).max(0.0));
        let ok = |gap: Option<f64>, need: Option<f64>, frac: f64| match (gap, need) {
            (Some(g), Some(n)) => g >= frac * n,
            _ => true,
        };
        let in_lane = xi.d > line_d;
        if !self.committed {
            self.committed = ok(lead_gap, need_lead, 1.0) && ok(lag_gap, need_lag, 1.0);
        } else {
            let still_safe = ok(lead_gap, need_lead, p.abort_fraction)
                && ok(lag_gap, need_lag, p.abort_fraction);
            if !in_lane && !still_safe {
                self.committed = false;
            }
        }
        // Longitudinal: IDM toward the desired speed behind the main-lane lead. On the ramp the
        // lead is a softened leader (it eases in behind it rather than braking as for a car
        // ahead in its own lane) and the ramp's end is a standing obstacle.
        // A rejected gap whose lag vehicle is the problem is given up: the ego drops back to
        // slot in behind that vehicle instead.
        let slot = if !self.committed && !in_lane && !ok(lag_gap, need_lag, 1.0) {
            lag
        } else {
            lead
        };
        let slot_leader = slot.map(|(s, vl)| Leader {
            gap: (s - x - len).max(0.5),
            speed: vl,
        });
        let mut a = self.idm.accel(v, slot_leader);
        if !in_lane {
            a = a.max(-p.slot_decel_max);
            let ramp_gap = ramp_end - x - 0.5 * len;
            a = a.min(self.idm.accel(
                v,
                Some(Leader {
                    gap: ramp_gap,
                    speed: 0.0,
                }),
            ));
        }
        let target = if self.committed { 2.0 * line_d } else { 0.0 };
        let a_d = self.lateral(xi.d, xi.d_dot, target);
        diag[0] = f64::from(u8::from(self.committed));
        diag[1] = lead_gap.unwrap_or(f64::NAN);
        diag[2] = lag_gap.unwrap_or(f64::NAN);
        Plan::nominal(a.clamp(self.limits.accel_min, self.limits.accel_max), a_d)
    }

    fn plan_intersection(
        &mut self,
        ego_zone: (f64, f64),
        human_zone: (f64, f64),
        obs: &Observation<'_>,
        diag: &mut [f64],
    ) -> Plan {
        let p = self.params;
        let xi = obs.ego_path;
        let (s, v) = (xi.s, xi.s_dot.max(0.0));
        let stop_line = ego_zone.0 - p.stop_margin;
        let h = obs.others[0];
        let vh = h.v.max(0.1);
        let human_cleared = h.s >= human_zone.1;
        let t_h_in = ((human_zone.0 - h.s) / vh).max(0.0);
        let t_h_out = ((human_zone.1 - h.s) / vh).max(0.0);
        // Time to cover `dist` from speed v accelerating at accel_go (capped at the desired speed
        // is ignored: conservative for short distances).
        let time_to = |dist: f64| {
            if dist <= 0.0 {
                0.0
            } else {
                let a = p.accel_go;
                (-v + (v * v + 2.0 * a * dist).sqrt()) / a
            }
        };
        let t_e_in = time_to(ego_zone.0 - s);
        let t_e_out = time_to(ego_zone.1 - s);
        let go =
            human_cleared || t_e_out + p.safety_time <= t_h_in || t_h_out + p.safety_time <= t_e_in;
        if s + 0.5 * self.footprint.length >= stop_line && v > 0.5 && (go || self.committed) {
            self.committed = true;
        }
        let mut a = self.idm.accel(v, None);
        if !(go || self.committed) {
            let gap = stop_line - (s + 0.5 * self.footprint.length);
            a = a.min(self.idm.accel(
                v,
                Some(Leader {
                    gap: gap.max(0.0),
                    speed: 0.0,
                }),
            ));
        }
        diag[0] = f64::from(u8::from(self.committed || go));
        diag[1] = t_h_in;
        diag[2] = t_e_out;
        Plan::nominal(
            a.clamp(self.limits.accel_min, self.limits.accel_max),
            self.lateral(xi.d, xi.d_dot, 0.0),
        )
    }
}

impl Planner for IdmPlanner {
    fn name(&self) -> &str {
        "idm"
    }

    fn diagnostic_names(&self) -> Vec<String> {
        DIAGNOSTICS.iter().map(|s| s.to_string()).collect()
    }

    fn reset(&mut self, ctx: &PlannerContext<'_>) {
        let sc = ctx.scenario;
        self.interaction = Some(sc.interaction());
        self.footprint = sc.footprint;
        self.limits = sc.limits;
        self.committed = false;
    }

    fn plan(&mut self, obs: &Observation<'_>, diag: &mut [f64]) -> Plan {
        if obs.step == 0 {
            self.idm.desired_speed =
                (obs.ego.v + self.params.speed_gain).min(self.limits.speed_max);
        }
        match self.interaction {
            Some(Interaction::Merge { line_d, ramp_end }) => {
                self.plan_merge(line_d, ramp_end, obs, diag)
            }
            Some(Interaction::Crossing {
                ego_zone,
                human_zone,
            }) => self.plan_intersection(ego_zone, human_zone, obs, diag),
            None => Plan {
                control: crate::vehicle::PathControl {
                    a_s: self.limits.accel_min,
                    a_d: 0.0,
                },
                status: super::PlanStatus::Fallback("planner used before reset".into()),
            },
        }
    }
}

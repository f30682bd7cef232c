//! Vehicle models.
//!
//! **Ego.** Simulated as a kinematic unicycle with state `(x, y, theta, v)` and controls
//! `(a, omega)` (longitudinal acceleration, yaw rate), integrated exactly for controls held over
//! one step. Planners plan with a linear model in the ego's path frame,
//! `xi = (s, s_dot, d, d_dot)`, `nu = (a_s, a_d)`:
//!
//! ```text
//! xi[k+1] = A xi[k] + B nu[k],   A = [1 dt 0 0; 0 1 0 0; 0 0 1 dt; 0 0 0 1],
//!                                 B = [dt^2/2 0; dt 0; 0 dt^2/2; 0 dt]
//! ```
//!
//! the exact zero-order-hold discretisation of two double integrators. [`command_from_path_control`]
//! turns a planned `nu` into the unicycle command that reaches the planned path-frame velocity
//! `(s_dot + a_s dt, d_dot + a_d dt)` after one step, within the acceleration and yaw-rate bounds,
//! so heading, yaw rate and angular jerk are real quantities and the bounds really bind.
//!
//! **Humans.** One-dimensional along their lane, state `(s, v)`, acceleration held over a step,
//! speed never negative.

use crate::geometry::{OrientedRect, Vec2, wrap_angle};
use nalgebra::{Matrix4, Matrix4x2, Vector2, Vector4};
use serde::{Deserialize, Serialize};

/// The ego's pose and speed in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EgoState {
    /// m
    pub x: f64,
    /// m
    pub y: f64,
    /// rad, from the world x axis
    pub heading: f64,
    /// m/s, never negative
    pub v: f64,
}

/// A unicycle command held over one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UnicycleCommand {
    /// Longitudinal acceleration (m/s^2).
    pub accel: f64,
    /// Yaw rate (rad/s).
    pub yaw_rate: f64,
}

/// The ego's actuator limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EgoLimits {
    /// Strongest braking (m/s^2, negative).
    pub accel_min: f64,
    /// Strongest acceleration (m/s^2).
    pub accel_max: f64,
    /// Largest yaw rate magnitude (rad/s).
    pub yaw_rate_max: f64,
    /// Top speed (m/s).
    pub speed_max: f64,
}

/// A reference path: the frame in which `s` runs along `heading` from `origin` and `d` is the
/// signed lateral offset (positive to the left). With a [`Bend`] the path turns once, at `s =
/// bend.at`, onto `bend.heading` (a polyline of two straights); without one it is straight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathFrame {
    pub origin: Vec2,
    pub heading: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bend: Option<Bend>,
}

/// Where a path or a lane turns: at `at` metres along it, onto `heading`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bend {
    pub at: f64,
    pub heading: f64,
}

impl Bend {
    /// Which straight of a bent polyline from `origin` along `heading` the point `p` belongs to,
    /// and its `(s, d)` there: the second once it is past the corner along the second straight.
    fn locate(&self, origin: Vec2, heading: f64, p: Vec2) -> (f64, f64, f64) {
        let corner = origin + Vec2::from_heading(heading) * self.at;
        let t2 = Vec2::from_heading(self.heading);
        let rel2 = p - corner;
        if rel2.dot(t2) >= 0.0 {
            (self.at + rel2.dot(t2), rel2.dot(t2.perp()), self.heading)
        } else {
            let t1 = Vec2::from_heading(heading);
            let rel = p - origin;
            (rel.dot(t1), rel.dot(t1.perp()), heading)
        }
    }
}

/// The ego's planning state `xi = (s, s_dot, d, d_dot)` in its path frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PathState {
    pub s: f64,
    pub s_dot: f64,
    pub d: f64,
    pub d_dot: f64,
}

/// The planning control `nu = (a_s, a_d)` (m/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PathControl {
    pub a_s: f64,
    pub a_d: f64,
}

impl PathFrame {
    /// A straight path.
    pub fn straight(origin: Vec2, heading: f64) -> Self {
        Self {
            origin,
            heading,
            bend: None,
        }
    }

    /// The tangent of the path's first straight.
    pub fn tangent(&self) -> Vec2 {
        Vec2::from_heading(self.heading)
    }

    /// The path's heading at `s`.
    pub fn heading_at(&self, s: f64) -> f64 {
        match self.bend {
            Some(b) if s > b.at => b.heading,
            _ => self.heading,
        }
    }

    /// World point at path coordinates `(s, d)`.
    pub fn to_world(&self, s: f64, d: f64) -> Vec2 {
        match self.bend {
            Some(b) if s > b.at => {
                let corner = self.origin + self.tangent() * b.at;
                let t2 = Vec2::from_heading(b.heading);
                corner + t2 * (s - b.at) + t2.perp() * d
            }
            _ => self.origin + self.tangent() * s + self.tangent().perp() * d,
        }
    }

    /// The ego's planning state in this frame.
    pub fn path_state(&self, ego: &EgoState) -> PathState {
        let p = Vec2::new(ego.x, ego.y);
        let (s, d, heading) = match self.bend {
            None => {
                let rel = p - self.origin;
                (
                    rel.dot(self.tangent()),
                    rel.dot(self.tangent().perp()),
                    self.heading,
                )
            }
            Some(b) => b.locate(self.origin, self.heading, p),
        };
        let psi = ego.heading - heading;
        PathState {
            s,
            s_dot: ego.v * psi.cos(),
            d,
            d_dot: ego.v * psi.sin(),
        }
    }

    /// The ego state with path-frame state `xi` (heading along the path-frame velocity).
    pub fn ego_state(&self, xi: &PathState) -> EgoState {
        let p = self.to_world(xi.s, xi.d);
        let v = xi.s_dot.hypot(xi.d_dot);
        let psi = if v > 0.0 {
            xi.d_dot.atan2(xi.s_dot)
        } else {
            0.0
        };
        EgoState {
            x: p.x,
            y: p.y,
            heading: self.heading_at(xi.s) + psi,
            v,
        }
    }
}

/// The linear planning model `xi[k+1] = A xi[k] + B nu[k]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearPathModel {
    pub dt: f64,
    pub a: Matrix4<f64>,
    pub b: Matrix4x2<f64>,
}

impl LinearPathModel {
    /// The exact zero-order-hold discretisation of two decoupled double integrators.
    pub fn exact(dt: f64) -> Self {
        #[rustfmt::skip]
        let a = Matrix4::new(
            1.0, dt, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, dt,
            0.0, 0.0, 0.0, 1.0,
        );
        let h = 0.5 * dt * dt;
        #[rustfmt::skip]
        let b = Matrix4x2::new(
            h, 0.0,
            dt, 0.0,
            0.0, h,
            0.0, dt,
        );
        Self { dt, a, b }
    }

    /// One step of the model.
    pub fn step(&self, xi: &PathState, nu: &PathControl) -> PathState {
        let x = Vector4::new(xi.s, xi.s_dot, xi.d, xi.d_dot);
        let y = self.a * x + self.b * Vector2::new(nu.a_s, nu.a_d);
        PathState {
            s: y[0],
            s_dot: y[1],
            d: y[2],
            d_dot: y[3],
        }
    }
}

/// The unicycle command that realises the path-frame control `nu` over one step of `dt`.
///
/// The target path-frame velocity `(s_dot + a_s dt, d_dot + a_d dt)` (with `s_dot` not allowed
/// to go negative: the ego never reverses) gives a target speed and heading; the command is the
/// acceleration and yaw rate that reach them in one step, clipped to `limits` and so that the
/// speed stays in `[0, speed_max]`.
pub fn command_from_path_control(
    ego: &EgoState,
    frame: &PathFrame,
    nu: &PathControl,
    dt: f64,
    limits: &EgoLimits,
) -> UnicycleCommand {
    let xi = frame.path_state(ego);
    let s_dot = (xi.s_dot + nu.a_s * dt).max(0.0);
    let d_dot = xi.d_dot + nu.a_d * dt;
    let v_target = s_dot.hypot(d_dot).min(limits.speed_max);
    let psi = wrap_angle(ego.heading - frame.heading);
    let psi_target = if v_target > 1e-3 {
        d_dot.atan2(s_dot)
    } else {
        psi
    };
    let accel_lo = limits.accel_min.max(-ego.v / dt);
    let accel_hi = limits.accel_max.min((limits.speed_max - ego.v) / dt);
    let accel = ((v_target - ego.v) / dt).clamp(accel_lo, accel_hi.max(accel_lo));
    let yaw_rate =
        (wrap_angle(psi_target - psi) / dt).clamp(-limits.yaw_rate_max, limits.yaw_rate_max);
    UnicycleCommand { accel, yaw_rate }
}

/// The unicycle after holding `cmd` for `dt`, integrated exactly.
///
/// With `phi(t) = theta + omega t` and `v(t) = v + a t`, the position is
/// `p + Re/Im of F(dt) - F(0)` with `F(t) = e^{i phi(t)} (a / omega^2 - i v(t) / omega)`;
/// for `|omega dt| < 1e-9` the straight-line limit is used.
pub fn step_unicycle(ego: &EgoState, cmd: &UnicycleCommand, dt: f64) -> EgoState {
    let (v0, th0, a, w) = (ego.v, ego.heading, cmd.accel, cmd.yaw_rate);
    let v1 = (v0 + a * dt).max(0.0);
    let th1 = th0 + w * dt;
    let (dx, dy) = if (w * dt).abs() < 1e-9 {
        let dist = v0 * dt + 0.5 * a * dt * dt;
        let th = th0 + 0.5 * w * dt;
        (dist * th.cos(), dist * th.sin())
    } else {
        // F(t) = e^{i phi} (c - i v(t)/w), c = a / w^2; Re and Im of the increment.
        let f = |v: f64, th: f64| {
            let (s, c) = th.sin_cos();
            let re_k = a / (w * w);
            let im_k = -v / w;
            (c * re_k - s * im_k, s * re_k + c * im_k)
        };
        let (x1, y1) = f(v1, th1);
        let (x0, y0) = f(v0, th0);
        (x1 - x0, y1 - y0)
    };
    EgoState {
        x: ego.x + dx,
        y: ego.y + dy,
        heading: wrap_angle(th1),
        v: v1,
    }
}

/// A lane that a human drives along: straight from `origin` along `heading`, turning once onto
/// `bend.heading` at `bend.at` metres when it has a [`Bend`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lane {
    pub origin: Vec2,
    pub heading: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bend: Option<Bend>,
}

impl Lane {
    /// A straight lane.
    pub fn straight(origin: Vec2, heading: f64) -> Self {
        Self {
            origin,
            heading,
            bend: None,
        }
    }

    /// World position of the point `s` metres along the lane.
    pub fn point(&self, s: f64) -> Vec2 {
        match self.bend {
            Some(b) if s > b.at => {
                self.origin
                    + Vec2::from_heading(self.heading) * b.at
                    + Vec2::from_heading(b.heading) * (s - b.at)
            }
            _ => self.origin + Vec2::from_heading(self.heading) * s,
        }
    }

    /// The lane's heading at `s`.
    pub fn heading_at(&self, s: f64) -> f64 {
        match self.bend {
            Some(b) if s > b.at => b.heading,
            _ => self.heading,
        }
    }
}

/// A human vehicle's state along its lane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HumanState {
    /// m along the lane
    pub s: f64,
    /// m/s, never negative
    pub v: f64,
}

impl HumanState {
    /// The state after holding `accel` for `dt`; a vehicle that would reverse stops instead.
    pub fn step(&self, accel: f64, dt: f64) -> Self {
        let v1 = self.v + accel * dt;
        if v1 >= 0.0 {
            Self {
                s: self.s + self.v * dt + 0.5 * accel * dt * dt,
                v: v1,
            }
        } else {
            // Stops part-way: distance v^2 / (2 |a|).
            Self {
                s: self.s + self.v * self.v / (-2.0 * accel),
                v: 0.0,
            }
        }
    }
}

/// Footprint dimensions (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    pub length: f64,
    pub width: f64,
}

impl Footprint {
    pub fn rect(&self, center: Vec2, heading: f64) -> OrientedRect {
        OrientedRect::new(center, heading, self.length, self.width)
    }
}

//! The conflict kinds: the shapes of interaction between the ego and the interacting human that
//! the ego's side of the engine is written for.
//!
//! A scenario says which kind its conflict is and where it lies ([`super::ScenarioModel::
//! interaction`]); everything that predicts or plans reads the conflict through this value, never
//! the scenario's geometry:
//!
//! * the mode library's pressure feature `phi` (`crate::belief::modes`);
//! * the evaluator's step cost on the CPU (`crate::risk`) and, on the GPU, the WGSL functions of
//!   the kind ([`Interaction::wgsl`]), which the pipelines compile into their module when they
//!   are created for it (one pipeline per kind, no run-time flag);
//! * the planners' targets, clearance rows and fallback lane (`crate::planner`).
//!
//! Both kinds are written in the ego's path coordinates `(s, s_dot, d, d_dot)` and the human's
//! lane coordinate `s_h`, so a scenario with new roads, starts, rules, drivers or metrics needs
//! no code outside its own module as long as its conflict is one of these kinds. A scenario
//! whose conflict is neither (a third shape) adds a variant here and its arms in the places
//! listed above; the compiler finds every one of them (the matches are exhaustive).

/// The interaction geometry the pressure feature, the cost and the planners need, in the ego's
/// path coordinate and the human's lane coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interaction {
    /// A shared longitudinal axis (the human's lane coordinate measures the same distance as
    /// the ego's path coordinate) and a lateral entry: the ego's path frame has the lane line at
    /// lateral `line_d` and the target lane's centre at `2 line_d`; its own lane ends at path
    /// coordinate `ramp_end`.
    Merge { line_d: f64, ramp_end: f64 },
    /// Crossing paths: zone intervals (entry, exit) on the ego's path and the human's lane, in
    /// which each car's footprint overlaps the shared conflict area.
    Crossing {
        ego_zone: (f64, f64),
        human_zone: (f64, f64),
    },
}

/// The WGSL of the shared-lane kind (`pressure`, `pressure_value`, `step_cost`, `cost_grad`,
/// `dpressure`).
const WGSL_MERGE: &str = include_str!("../../shaders/conflict_merge.wgsl");
/// The WGSL of the crossing kind (the same functions).
const WGSL_CROSSING: &str = include_str!("../../shaders/conflict_crossing.wgsl");

impl Interaction {
    /// Whether the order of the two cars at the conflict is decided at this state: in the merge,
    /// once the ego's centre is over the lane line (it is then in the slot ahead of or behind the
    /// human); at a crossing, once either car's front has entered its zone (the first to enter
    /// goes first). The records' *decision time* is the first step at which this holds.
    pub fn committed(&self, ego: &crate::vehicle::PathState, human_s: f64) -> bool {
        match *self {
            Self::Merge { line_d, .. } => ego.d > line_d,
            Self::Crossing {
                ego_zone,
                human_zone,
            } => ego.s > ego_zone.0 || human_s > human_zone.0,
        }
    }

    /// The kind's name (`merge`, `crossing`): it names the GPU pipelines compiled for it.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Merge { .. } => "merge",
            Self::Crossing { .. } => "crossing",
        }
    }

    /// The WGSL functions of this kind: the pressure with its gradient (`pressure`), its value
    /// (`pressure_value`), the step cost (`step_cost`) and its gradient (`cost_grad`), and the
    /// pressure over dual numbers (`dpressure`), each reading the kind's constants from the
    /// parameter block's `geom` vector ([`Self::gpu_geometry`]).
    pub fn wgsl(&self) -> &'static str {
        match self {
            Self::Merge { .. } => WGSL_MERGE,
            Self::Crossing { .. } => WGSL_CROSSING,
        }
    }

    /// The kind's constants as the shaders read them (`params.geom`): merge `(line_d, 0, 0, 0)`;
    /// crossing the zones relative to their entries, `(0, ego exit - entry, 0, human exit -
    /// entry)`.
    pub fn gpu_geometry(&self) -> [f32; 4] {
        match *self {
            Self::Merge { line_d, .. } => [line_d as f32, 0.0, 0.0, 0.0],
            Self::Crossing {
                ego_zone,
                human_zone,
            } => [
                0.0,
                (ego_zone.1 - ego_zone.0) as f32,
                0.0,
                (human_zone.1 - human_zone.0) as f32,
            ],
        }
    }

    /// Where the shaders' coordinates start (ego, human), so that f32 keeps positions precise:
    /// merge, both at the human's position at the snapshot (every function depends on the cars'
    /// difference only); crossing, each at its own zone entry.
    pub fn gpu_origins(&self, human_s: f64) -> (f64, f64) {
        match *self {
            Self::Merge { .. } => (human_s, human_s),
            Self::Crossing {
                ego_zone,
                human_zone,
            } => (ego_zone.0, human_zone.0),
        }
    }

    /// Whether the ego moves laterally in this conflict (the merge's lane change); in a crossing
    /// it keeps its lane.
    pub fn lateral(&self) -> bool {
        matches!(self, Self::Merge { .. })
    }

    /// The lane the ego keeps when it falls back at lateral `d`: the target lane's centre once
    /// its centre is over the lane line, else its own (0).
    pub fn fallback_lane(&self, d: f64) -> f64 {
        match *self {
            Self::Merge { line_d, .. } if d > line_d => 2.0 * line_d,
            _ => 0.0,
        }
    }
}

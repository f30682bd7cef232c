//! The fast CPU evaluator (`--backend cpu`): the reference's model in f32, eight samples at a
//! time in SIMD lanes, with the instruction set chosen at run time.
//!
//! **What it computes** is what the reference ([`super::CpuEvaluator`], `--backend reference`)
//! computes, by the same formulas in f32 (as the shaders do):
//! * every sample's cost from its forward rollout, eight samples per lane group, two groups side
//!   by side in sixteen lanes (`kernel::costs_pair`); the Philox words are the reference's (the
//!   same counters and key), two steps' at a time in sixteen lanes, turned into normals by f32
//!   Box-Muller with the vectorised `ln`, `sqrt` and `cos`/`sin` of [`lanes`];
//! * the tail (the `m` largest costs, ties to the lower sample index), CVaR, VaR and the mean in
//!   f64 from the f32 costs, summed in sample order;
//! * the CVaR gradient by the adjoint recursion through the tail's samples, eight per group, in
//!   f32 lanes with dual numbers for the pressure's and the cost's derivatives;
//! * `E[H]` and its gradient by the lookahead of Algorithm 1, eight lookahead samples per group,
//!   dual numbers in f32 lanes for the derivatives, the filters' gains computed once per step in
//!   f64 (they depend on neither the sample nor the plan). The belief update scales the
//!   likelihoods per intent rather than by the overall largest (`kernel::update_lanes`), which
//!   keeps it exact in f32 where the reference falls back on logarithms. The lookahead's ego
//!   follows the plan without noise, so its path and the pressure's factors that read only the
//!   ego are computed once per request (`kernel::ego_lookahead`), and where the pressure reads no
//!   lateral state (a crossing) the gradient has one derivative slot per block instead of two.
//!   Both give the bits that computing everything per lane with two slots per block gives (a
//!   slot's derivatives are computed from the same slot alone).
//!
//! **Draws kept.** A request's draws depend on its key, the stream (rollouts or lookahead) and
//! the sizes only, and the planner evaluates each key once per SCP iteration within a step: the
//! evaluator keeps the f32 normals of its most recent keys in lane order (about 4 MiB), as the
//! reference keeps its f64 ones. A table the cache drops is drawn over by the next one built (at
//! most 1 MiB of such buffers kept), so requests with fresh keys neither allocate nor zero
//! their tables.
//!
//! A request whose belief has fewer filters than the library has modes (before the first
//! observation, or a caller without a belief) has its `E[H]` computed by the reference: its
//! lookahead carries likelihoods from sample to sample, in order, which no lane grouping keeps.
//!
//! **Instruction sets** ([`Isa`]): on x86-64 with AVX2 (and FMA, which the kernels do not use:
//! see below) the kernels run in 256-bit registers, eight lanes per instruction; elsewhere in the
//! target's baseline (SSE2 on any x86-64, NEON on aarch64, scalar code on other targets). The
//! choice is made once per evaluator, at run time, so that one binary runs anywhere.
//!
//! **Determinism.** Every lane is computed by correctly rounded IEEE-754 operations only (no
//! fused multiply-add, no approximate reciprocals, no library calls: [`lanes`]), each sample
//! alone in its lane, and every reduction over samples runs in f64 in sample order. Results are
//! therefore the same bits for any thread count, batch split and request order, and on every
//! instruction set: AVX2, SSE2, NEON and scalar code agree bit for bit (a test holds the AVX2
//! path to the baseline's bits). They are not the reference's bits: f32 against f64, within the
//! tolerances the shaders are held to ([`crate::experiment::parity::F32_TOLERANCES`]).

pub mod kernel;
pub mod lanes;

use super::{CpuEvaluator, Entropy, Evaluation, Evaluator, Request, RequestKey};
use crate::belief::modes::Interaction;
use crate::vehicle::PathControl;
use kernel::{Feedback, Geometry, Lookahead, Model, Prepared, Response, Truth};
use lanes::{D8, F8, U8, W};
use rayon::prelude::*;

/// The instruction set the kernels run in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Isa {
    /// x86-64 with AVX2 and FMA: eight lanes per 256-bit instruction.
    Avx2,
    /// The target's baseline: SSE2 on x86-64 (two 4-lane instructions per operation), NEON on
    /// aarch64, scalar code elsewhere.
    Baseline,
}

impl Isa {
    /// The best the running processor has.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }

    /// Every instruction set this processor can run (the best first).
    pub fn available() -> Vec<Self> {
        match Self::detect() {
            Self::Avx2 => vec![Self::Avx2, Self::Baseline],
            Self::Baseline => vec![Self::Baseline],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Avx2 => "avx2",
            Self::Baseline => {
                if cfg!(target_arch = "x86_64") {
                    "sse2"
                } else if cfg!(target_arch = "aarch64") {
                    "neon"
                } else {
                    "scalar"
                }
            }
        }
    }
}

/// The kernels' entry points, each compiled for the baseline and (on x86-64) with AVX2.
mod dispatch {
    use super::Isa;
    use super::kernel::{
        self, EgoPressure, Feedback, GradientScratch, Lookahead, LookaheadScratch, Model, Prepared,
        Response, Truth,
    };
    use super::lanes::{D8, F8, U8, W};

    macro_rules! entry {
        ($name:ident $(<$n:ident>)? ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
            #[inline(never)]
            pub(crate) fn $name$(<const $n: usize>)?(isa: Isa, $($arg: $ty),*) -> $ret {
                #[cfg(target_arch = "x86_64")]
                {
                    #[target_feature(enable = "avx2,fma")]
                    fn avx2$(<const $n: usize>)?($($arg: $ty),*) -> $ret {
                        kernel::$name$(::<$n>)?($($arg),*)
                    }
                    if isa == Isa::Avx2 {
                        // SAFETY: `Isa::Avx2` is only ever detected (`Isa::detect`) on a
                        // processor with AVX2 and FMA.
                        return unsafe { avx2$(::<$n>)?($($arg),*) };
                    }
                }
                let _ = isa;
                kernel::$name$(::<$n>)?($($arg),*)
            }
        };
    }

    entry!(draw(
        p: &Prepared,
        samples: U8,
        steps: usize,
        z: &mut Vec<[F8; 3]>,
        paired: bool
    ) -> F8);
    entry!(draw_entropy(
        p: &Prepared,
        samples: U8,
        steps: usize,
        z: &mut Vec<[F8; 3]>,
        paired: bool
    ) -> F8);
    entry!(costs(
        m: &Model,
        p: &Prepared,
        r: &Response,
        fb: Option<&Feedback<'_>>,
        target: F8,
        z: &[[F8; 3]]
    ) -> F8);
    entry!(costs_pair(
        m: &Model,
        p: &Prepared,
        r: &Response,
        fb: Option<&Feedback<'_>>,
        target: [F8; 2],
        z: [&[[F8; 3]]; 2]
    ) -> [F8; 2]);
    entry!(gradient(
        m: &Model,
        p: &Prepared,
        r: &Response,
        fb: Option<&Feedback<'_>>,
        target: F8,
        z: &[[F8; 3]],
        grad: &mut Vec<[F8; 2]>,
        scratch: &mut GradientScratch
    ) -> ());
    entry!(lookahead_entropy<N>(
        m: &Model,
        p: &Prepared,
        la: &Lookahead,
        truth: &Truth,
        z: &[[F8; 3]],
        ego: &[EgoPressure<W, N>],
        scratch: &mut LookaheadScratch<N>
    ) -> D8<N>);
    entry!(ego_lookahead<N>(m: &Model, p: &Prepared, la: &Lookahead) -> Vec<EgoPressure<W, N>>);
}

/// The fast CPU evaluator of a model (the reference's fields: [`CpuEvaluator`]).
#[derive(Debug, Clone)]
pub struct FastEvaluator {
    reference: CpuEvaluator,
    model: Model,
    feedback_gains: Option<Vec<[[f32; 4]; 2]>>,
    isa: Isa,
    /// Two groups' rollouts and two steps' draws side by side (the default; see
    /// [`Self::one_group_at_a_time`]).
    paired: bool,
}

impl FastEvaluator {
    /// The evaluator of `model` on the best instruction set present.
    pub fn new(model: CpuEvaluator) -> Self {
        Self::with_isa(model, Isa::detect())
    }

    /// The evaluator of `model` on `isa`, or on the baseline where the processor lacks it.
    pub fn with_isa(model: CpuEvaluator, isa: Isa) -> Self {
        let isa = if Isa::available().contains(&isa) {
            isa
        } else {
            Isa::Baseline
        };
        let f = &model.library.features;
        let c = &model.params.cost;
        let geometry = match model.interaction {
            Interaction::Merge { line_d, .. } => Geometry::Merge {
                line_d: line_d as f32,
            },
            Interaction::Crossing {
                ego_zone,
                human_zone,
            } => Geometry::Crossing {
                ego_zone: (ego_zone.0 as f32, ego_zone.1 as f32),
                human_zone: (human_zone.0 as f32, human_zone.1 as f32),
            },
        };
        let pn = model.params.process_noise;
        let m = Model {
            geometry,
            dt: model.dt as f32,
            lateral_lookahead: f.lateral_lookahead as f32,
            inv_lateral_scale: (1.0 / f.lateral_scale) as f32,
            inv_longitudinal_scale: (1.0 / f.longitudinal_scale) as f32,
            inv_time_scale: (1.0 / f.time_scale) as f32,
            near_time: f.near_time as f32,
            inv_near_scale: (1.0 / f.near_scale) as f32,
            speed_floor2: (f.speed_floor * f.speed_floor) as f32,
            crossing_scale: f.crossing_scale as f32,
            safe_gap: c.safe_gap as f32,
            inv_cost_scale: (1.0 / c.scale) as f32,
            smoothing2: (c.smoothing * c.smoothing) as f32,
            inv_cost_lateral_scale: (1.0 / c.lateral_scale) as f32,
            length: model.footprint.length as f32,
            width: model.footprint.width as f32,
            process_noise: pn.map(|x| x as f32),
            sensor_velocity_sd: model.sensor_velocity_sd as f32,
            gamma: model.gamma as f32,
        };
        let feedback_gains = model.feedback.as_ref().map(|g| {
            g.iter()
                .map(|k| k.map(|row| row.map(|x| x as f32)))
                .collect()
        });
        Self {
            reference: model,
            model: m,
            feedback_gains,
            isa,
            paired: true,
        }
    }

    /// The same evaluator with its kernels one group of samples and one step's draws at a time
    /// instead of in pairs (sixteen lanes): the same numbers bit for bit, which
    /// `tests/fast_cpu.rs` holds them to; slower.
    #[doc(hidden)]
    pub fn one_group_at_a_time(mut self) -> Self {
        self.paired = false;
        self
    }

    /// The instruction set it runs on.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The model it evaluates (the reference evaluator of the same model).
    pub fn reference(&self) -> &CpuEvaluator {
        &self.reference
    }

    fn prepare(&self, r: &Request<'_>) -> Prepared {
        let s = r.snapshot;
        Prepared {
            x0: [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot].map(|x| x as f32),
            sh0: s.human_s as f32,
            vh0: s.human_v as f32,
            controls: r
                .controls
                .iter()
                .map(|u| [u.a_s as f32, u.a_d as f32])
                .collect(),
            key: crate::rng::key_from_seed(r.key.seed),
            counter: [r.key.trial, r.key.step, r.key.request],
        }
    }

    /// The noise-free mean path under the plan (in f64, then f32), for the feedback term.
    fn feedback(&self, r: &Request<'_>) -> Option<Feedback<'_>> {
        let gains = self.feedback_gains.as_ref()?;
        if gains.is_empty() {
            return None;
        }
        let s = r.snapshot;
        let dt = self.reference.dt;
        let h = 0.5 * dt * dt;
        let mut mu = [s.ego.s, s.ego.s_dot, s.ego.d, s.ego.d_dot];
        let mut mean = Vec::with_capacity(r.controls.len());
        for u in r.controls {
            mean.push(mu.map(|x| x as f32));
            mu = [
                mu[0] + mu[1] * dt + u.a_s * h,
                mu[1] + u.a_s * dt,
                mu[2] + mu[3] * dt + u.a_d * h,
                mu[3] + u.a_d * dt,
            ];
        }
        Some(Feedback { gains, mean })
    }

    fn response(&self, r: &Request<'_>) -> Response {
        let mode = self
            .reference
            .library
            .modes()
            .nth(r.mode)
            .expect("request mode index within the library");
        let (mean, sd) = r.snapshot.target_posterior(&self.reference.library, r.mode);
        Response {
            kv: mode.speed_gain as f32,
            kp: mode.pressure_gain as f32,
            sa: mode.accel_sd as f32,
            target: (mean as f32, sd as f32),
        }
    }

    /// Every sample's cost, in sample order, from the request's table of draws (`None`: drawn
    /// group by group). Groups go through the rollouts in pairs ([`kernel::costs_pair`], the
    /// same numbers as one at a time), the last alone when their number is odd.
    fn costs(
        &self,
        table: Option<&LaneTable>,
        p: &Prepared,
        resp: &Response,
        fb: Option<&Feedback<'_>>,
        split: bool,
    ) -> Vec<f64> {
        let samples = self.reference.params.samples;
        let steps = p.controls.len();
        let mut costs = vec![0.0; samples];
        let per = if self.paired { 2 } else { 1 };
        let pair = |(k, out): (usize, &mut [f64])| {
            let (g, groups) = (per * k, out.len().div_ceil(W));
            // Without a table (a request too large to keep), the groups are drawn here.
            let mut drawn = [vec![], vec![]];
            let mut target = [F8::zero(); 2];
            if table.is_none() {
                for (h, zh) in drawn.iter_mut().enumerate().take(groups) {
                    let lanes = group_lanes((g + h) * W, samples);
                    target[h] = dispatch::draw(self.isa, p, lanes, steps, zh, self.paired);
                }
            }
            let mut z: [&[[F8; 3]]; 2] = [&drawn[0], &drawn[1]];
            if let Some(t) = table {
                for h in 0..groups {
                    (target[h], z[h]) = t.group(g + h);
                }
            }
            let c = if groups == 2 {
                dispatch::costs_pair(self.isa, &self.model, p, resp, fb, target, z)
            } else {
                let c = dispatch::costs(self.isa, &self.model, p, resp, fb, target[0], z[0]);
                [c, F8::zero()]
            };
            for (o, &c) in out.iter_mut().zip(c[0].0.iter().chain(&c[1].0)) {
                *o = f64::from(c);
            }
        };
        if split && samples > 4 * W {
            costs.par_chunks_mut(per * W).enumerate().for_each(pair);
        } else {
            costs.chunks_mut(per * W).enumerate().for_each(pair);
        }
        costs
    }

    fn evaluate_cvar(&self, r: &Request<'_>, split: bool) -> Evaluation {
        let p = self.prepare(r);
        let resp = self.response(r);
        let fb = self.feedback(r);
        let (samples, steps) = (self.reference.params.samples, p.controls.len());
        // One table of draws for the costs and the tail's gradient.
        let table = self.lane_table(Stream::Rollout, r, &p, samples, steps, split);
        let costs = self.costs(table.as_deref(), &p, &resp, fb.as_ref(), split);
        let super::rollout::Tail {
            worst,
            mean,
            cvar,
            var,
        } = super::rollout::Tail::of(&costs, self.reference.params.alpha);
        if r.cvar != super::Cvar::Gradient {
            return Evaluation::tail_values(mean, var, cvar);
        }
        let m = worst.len();
        let n = r.controls.len();
        let mut grad = vec![PathControl::default(); n];
        let mut g = Vec::new();
        let mut scratch = kernel::GradientScratch::default();
        // The tail's draws from the table the costs were rolled out from (the same numbers as
        // drawing them again: a lane's draws depend on its sample alone).
        let mut z = Vec::with_capacity(steps);
        for chunk in worst.chunks(W) {
            let mut lanes = U8::splat(chunk[chunk.len() - 1] as u32);
            for (l, &k) in chunk.iter().enumerate() {
                lanes.0[l] = k as u32;
            }
            let target = match &table {
                Some(t) => t.gather(lanes, &mut z),
                None => {
                    z.clear();
                    dispatch::draw(self.isa, &p, lanes, steps, &mut z, self.paired)
                }
            };
            dispatch::gradient(
                self.isa,
                &self.model,
                &p,
                &resp,
                fb.as_ref(),
                target,
                &z,
                &mut g,
                &mut scratch,
            );
            // Summed in the tail's order, as the reference.
            for l in 0..chunk.len() {
                for (a, b) in grad.iter_mut().zip(&g) {
                    a.a_s += f64::from(b[0].0[l]) / m as f64;
                    a.a_d += f64::from(b[1].0[l]) / m as f64;
                }
            }
        }
        Evaluation {
            mean,
            var,
            cvar,
            cvar_grad: grad,
            expected_entropy: f64::NAN,
            entropy_grad: Vec::new(),
        }
    }

    fn expected_entropy(&self, r: &Request<'_>, split: bool) -> (f64, Vec<PathControl>) {
        let ev = &self.reference;
        if r.snapshot.filters.len() < ev.library.num_modes() {
            return super::entropy::expected_entropy(ev, r);
        }
        let lookahead = ev.params.entropy_lookahead.min(r.controls.len());
        let block = ev.params.entropy_block.max(1);
        if r.entropy == Entropy::Value {
            return (
                self.entropy_n::<0>(r, lookahead, block, split).0,
                Vec::new(),
            );
        }
        // Two slots per block (a_s, a_d), or one (a_s) where the lookahead does not read the
        // lateral controls.
        let blocks = lookahead.div_ceil(block);
        let slots = if self.model.pressure_reads_lateral() {
            2 * blocks
        } else {
            blocks
        };
        match slots.div_ceil(2) {
            0 | 1 => self.entropy_n::<2>(r, lookahead, block, split),
            2 => self.entropy_n::<4>(r, lookahead, block, split),
            3 => self.entropy_n::<6>(r, lookahead, block, split),
            4 => self.entropy_n::<8>(r, lookahead, block, split),
            5 => self.entropy_n::<10>(r, lookahead, block, split),
            6 => self.entropy_n::<12>(r, lookahead, block, split),
            7 => self.entropy_n::<14>(r, lookahead, block, split),
            _ => self.entropy_n::<{ 2 * super::MAX_ENTROPY_BLOCKS }>(r, lookahead, block, split),
        }
    }

    /// `E[H]` with `N` derivative slots, at least two per block of the lookahead, or one where
    /// it does not read the lateral controls (as the reference's `expected_entropy_n`, which has
    /// two per block always).
    fn entropy_n<const N: usize>(
        &self,
        r: &Request<'_>,
        lookahead: usize,
        block: usize,
        split: bool,
    ) -> (f64, Vec<PathControl>) {
        let ev = &self.reference;
        let snap = r.snapshot;
        let shape = ev.library.shape();
        let modes: Vec<_> = ev.library.modes().collect();
        let nm = modes.len();
        let strata = super::entropy::Strata::of(snap, &shape);
        let dt = ev.dt;
        let r2 = ev.sensor_velocity_sd * ev.sensor_velocity_sd;
        let mut gains = Vec::with_capacity(lookahead * nm);
        let mut cov = snap.filters.clone();
        for _ in 0..lookahead {
            for (m, f) in modes.iter().zip(cov.iter_mut()) {
                let g = m.filter_gain(f, dt, r2);
                gains.push([
                    (1.0 / g.s2) as f32,
                    g.log_norm as f32,
                    g.k0 as f32,
                    g.k1 as f32,
                ]);
                (f.p00, f.p01, f.p11) = (g.p00, g.p01, g.p11);
            }
        }
        let la = Lookahead {
            shape: shape.clone(),
            pi0: snap.pi.iter().map(|&x| x as f32).collect(),
            w0: snap.w.iter().map(|&x| x as f32).collect(),
            filters: snap.filters[..nm]
                .iter()
                .map(|f| [f.v as f32, f.vt as f32])
                .collect(),
            transition: modes
                .iter()
                .map(|m| {
                    [
                        (1.0 - m.speed_gain * dt) as f32,
                        (m.speed_gain * dt) as f32,
                        (m.pressure_gain * dt) as f32,
                    ]
                })
                .collect(),
            gains,
            steps: lookahead,
            block,
            lateral: self.model.pressure_reads_lateral(),
        };
        let p = self.prepare(r);
        let samples = ev.params.entropy_samples;
        let posterior: Vec<(f64, f64)> = (0..nm)
            .map(|m| snap.target_posterior(&ev.library, m))
            .collect();
        let table = self.lane_table(Stream::Entropy, r, &p, samples, lookahead, split);
        let ego = dispatch::ego_lookahead::<N>(self.isa, &self.model, &p, &la);
        let group = |scratch: &mut kernel::LookaheadScratch<N>, g: usize| -> D8<N> {
            let lanes = group_lanes(g * W, samples);
            let mut truth = Truth {
                kv: F8::zero(),
                kp: F8::zero(),
                sa: F8::zero(),
                mean: F8::zero(),
                sd: F8::zero(),
            };
            for l in 0..W {
                let m = strata.mode(lanes.0[l] as usize, samples);
                truth.kv.0[l] = modes[m].speed_gain as f32;
                truth.kp.0[l] = modes[m].pressure_gain as f32;
                truth.sa.0[l] = modes[m].accel_sd as f32;
                truth.mean.0[l] = posterior[m].0 as f32;
                truth.sd.0[l] = posterior[m].1 as f32;
            }
            // The group's draws, from the cached table or drawn here.
            let drawn;
            let z: &[[F8; 3]] = match &table {
                Some(t) => t.group(g).1,
                None => {
                    let mut z = Vec::with_capacity(lookahead);
                    dispatch::draw_entropy(self.isa, &p, lanes, lookahead, &mut z, self.paired);
                    drawn = z;
                    &drawn
                }
            };
            dispatch::lookahead_entropy::<N>(
                self.isa,
                &self.model,
                &p,
                &la,
                &truth,
                z,
                &ego,
                scratch,
            )
        };
        let groups = samples.div_ceil(W);
        let per_group: Vec<D8<N>> = if split && groups > 1 {
            (0..groups)
                .into_par_iter()
                .map_init(kernel::LookaheadScratch::default, group)
                .collect()
        } else {
            let mut scratch = kernel::LookaheadScratch::default();
            (0..groups).map(|g| group(&mut scratch, g)).collect()
        };
        // Summed in sample order, in f64.
        let mut total = 0.0;
        let mut dtotal = [0.0f64; N];
        for (g, h) in per_group.iter().enumerate() {
            for l in 0..W.min(samples - g * W) {
                total += f64::from(h.v.0[l]);
                for (d, hd) in dtotal.iter_mut().zip(&h.d) {
                    *d += f64::from(hd.0[l]);
                }
            }
        }
        let n = samples as f64;
        if N == 0 {
            return (total / n, Vec::new());
        }
        let d = dtotal.map(|x| x / n);
        // In the two-slot layout of every other evaluator (the lateral slots 0).
        let two_slot: Vec<f64>;
        let d: &[f64] = if la.lateral {
            &d
        } else {
            two_slot = d[..lookahead.div_ceil(block)]
                .iter()
                .flat_map(|&g| [g, 0.0])
                .collect();
            &two_slot
        };
        (
            total / n,
            super::entropy::spread_gradient(d, r.controls.len(), lookahead, block),
        )
    }

    /// The cached (or a newly built and cached) table of a request's draws of `stream` in this
    /// evaluator's instruction set and pairing, or `None` when the request is too large to
    /// cache.
    fn lane_table(
        &self,
        stream: Stream,
        r: &Request<'_>,
        p: &Prepared,
        samples: usize,
        steps: usize,
        split: bool,
    ) -> Option<std::sync::Arc<LaneTable>> {
        if lane_table_size(samples, steps) > LANE_CACHE_MAX_TABLE {
            return None;
        }
        let id = TableId {
            isa: self.isa,
            paired: self.paired,
            stream,
            key: r.key,
            samples,
            steps,
        };
        let lock = || LANE_CACHE.lock().unwrap_or_else(|e| e.into_inner());
        let buffers = {
            let mut cache = lock();
            if let Some(t) = cache.find(&id) {
                return Some(t);
            }
            cache.take_spare(samples.div_ceil(W), steps)
        };
        // Built outside the lock (a table another thread built meanwhile holds the same
        // numbers).
        let table = std::sync::Arc::new(LaneTable::build(id, p, split, buffers));
        lock().insert(&table);
        Some(table)
    }

    /// Evaluates one request (the unit of work; results do not depend on batching).
    pub fn evaluate_one(&self, r: &Request<'_>) -> Evaluation {
        self.evaluate_split(r, super::rollout::parallel())
    }

    /// Evaluates one request, its samples split over the pool's threads or not (the same
    /// numbers either way).
    fn evaluate_split(&self, r: &Request<'_>, split: bool) -> Evaluation {
        super::assemble(
            r,
            || self.evaluate_cvar(r, split),
            || self.expected_entropy(r, split),
        )
    }
}

/// A request's draws of one stream in lane groups (as the reference's noise table, in f32 and by
/// groups of [`W`] samples): per group, the target speeds' normals (rollouts only) and per step
/// the three normals each step uses. The draws depend on the request's key, the stream and the
/// sizes only, so one table serves every request with the same key: the planner evaluates each
/// mode's request (its rollouts and its entropy lookahead) once per SCP iteration within a step,
/// with the same key.
struct LaneTable {
    id: TableId,
    target: Vec<F8>,
    /// Per (group, t), group-major.
    z: Vec<[F8; 3]>,
}

/// What a table's draws are a function of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct TableId {
    /// The instruction set that drew it (the same bits on every one; kept apart so that a
    /// test comparing instruction sets compares their draws too), and whether in pairs of
    /// steps (the same bits too, kept apart for the same reason).
    isa: Isa,
    paired: bool,
    stream: Stream,
    key: RequestKey,
    samples: usize,
    steps: usize,
}

impl LaneTable {
    /// The table of `id` drawn into `buffers` (emptied first: the buffers of a table the
    /// cache dropped, or new ones).
    fn build(id: TableId, p: &Prepared, split: bool, buffers: Buffers) -> Self {
        let TableId {
            isa,
            paired,
            stream,
            samples,
            steps,
            ..
        } = id;
        let groups = samples.div_ceil(W);
        let (mut target, mut z) = buffers;
        target.clear();
        z.clear();
        let draw = |g: usize, zg: &mut Vec<[F8; 3]>| {
            let lanes = group_lanes(g * W, samples);
            match stream {
                Stream::Rollout => dispatch::draw(isa, p, lanes, steps, zg, paired),
                Stream::Entropy => dispatch::draw_entropy(isa, p, lanes, steps, zg, paired),
            }
        };
        if split && groups > 4 {
            let drawn: Vec<(F8, Vec<[F8; 3]>)> = (0..groups)
                .into_par_iter()
                .map(|g| {
                    let mut zg = Vec::with_capacity(steps);
                    (draw(g, &mut zg), zg)
                })
                .collect();
            z.reserve(groups * steps);
            for (tg, zg) in drawn {
                target.push(tg);
                z.extend_from_slice(&zg);
            }
        } else {
            // Drawn straight into the table, group after group.
            target.reserve(groups);
            z.reserve(groups * steps);
            for g in 0..groups {
                target.push(draw(g, &mut z));
            }
        }
        Self { id, target, z }
    }

    /// The draws of arbitrary samples, one per lane, into `z` (per step); returns their target
    /// speeds' normals.
    fn gather(&self, lanes: U8, z: &mut Vec<[F8; 3]>) -> F8 {
        z.resize(self.id.steps, [F8::zero(); 3]);
        let mut target = F8::zero();
        for (l, &k) in lanes.0.iter().enumerate() {
            let (g, i) = (k as usize / W, k as usize % W);
            let (group_target, group_z) = self.group(g);
            target.0[l] = group_target.0[i];
            for (zt, src) in z.iter_mut().zip(group_z) {
                for c in 0..3 {
                    zt[c].0[l] = src[c].0[i];
                }
            }
        }
        target
    }

    fn group(&self, g: usize) -> (F8, &[[F8; 3]]) {
        let n = self.id.steps;
        (self.target[g], &self.z[g * n..(g + 1) * n])
    }

    /// The memory it holds, in lane vectors: its buffers' capacities, which a table drawn into
    /// a dropped table's larger buffers exceeds its own size by.
    fn footprint(&self) -> usize {
        footprint(self.target.capacity(), self.z.capacity())
    }
}

/// The memory of buffers of these capacities (targets', steps'), in lane vectors (32 bytes
/// each).
fn footprint(target: usize, z: usize) -> usize {
    target.saturating_add(z.saturating_mul(3)).saturating_add(1)
}

/// The memory of a dropped table's buffers ([`footprint`]).
fn spare_footprint((target, z): &Buffers) -> usize {
    footprint(target.capacity(), z.capacity())
}

/// Which of a request's random streams a lane table holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    /// The rollouts' ([`kernel::draw`]): per step three normals, and the target speed's.
    Rollout,
    /// The entropy lookahead's ([`kernel::draw_entropy`]): per lookahead step three normals.
    Entropy,
}

/// A table's size in lane vectors (32 bytes each), drawn into buffers of its own size (a
/// table of no steps counted as of one).
fn lane_table_size(samples: usize, steps: usize) -> usize {
    let groups = samples.div_ceil(W);
    footprint(groups, groups.saturating_mul(steps.max(1)))
}

/// What the lane-table cache may hold (in lane vectors: 4 MiB, counted by the tables' buffers'
/// capacities) and the largest table it takes (larger requests draw each group as it is rolled
/// out).
const LANE_CACHE_BUDGET: usize = 1 << 17;
const LANE_CACHE_MAX_TABLE: usize = LANE_CACHE_BUDGET / 4;

/// The most dropped tables' buffers the cache keeps for reuse.
const LANE_CACHE_MAX_SPARE: usize = 64;

/// A batch of fewer requests than this many per thread has each request's samples split over
/// the threads too ([`FastEvaluator::evaluate`]).
const SPLIT_BELOW: usize = 2;

/// A table's two buffers (its targets' normals and its steps').
type Buffers = (Vec<F8>, Vec<[F8; 3]>);

/// The most recently used lane tables, and the buffers of tables it dropped that no one else
/// held, which the next tables are drawn into: with fresh keys (the planner's first evaluation
/// of a step, every batch of `bench evaluator --draws fresh`) every request builds a table and
/// the cache drops one, and reusing the memory saves allocating, zeroing and freeing it.
struct LaneCache {
    /// Newest last, each with its id and footprint (kept beside the table so that a lookup
    /// reads one contiguous array, not every table's memory).
    tables: Vec<(TableId, usize, std::sync::Arc<LaneTable>)>,
    /// The sum of the tables' footprints ([`LaneTable::footprint`]).
    total: usize,
    /// Dropped tables' buffers, at most [`LANE_CACHE_MAX_TABLE`] lane vectors of capacity in
    /// all (a table of that size, or many small ones).
    spare: Vec<Buffers>,
}

impl LaneCache {
    /// The cached table of `id`, made the newest.
    fn find(&mut self, id: &TableId) -> Option<std::sync::Arc<LaneTable>> {
        // Newest first: a step's requests find the tables its earlier batches drew.
        let i = self.tables.iter().rposition(|(t, ..)| t == id)?;
        let entry = self.tables.remove(i);
        let table = entry.2.clone();
        self.tables.push(entry);
        Some(table)
    }

    /// Caches `table` (unless a table of its id is cached already: another thread built the
    /// same numbers meanwhile), dropping the oldest tables beyond the budget.
    fn insert(&mut self, table: &std::sync::Arc<LaneTable>) {
        if self.tables.iter().rev().any(|(t, ..)| *t == table.id) {
            return;
        }
        let size = table.footprint();
        self.tables.push((table.id, size, table.clone()));
        self.total += size;
        while self.total > LANE_CACHE_BUDGET {
            let (_, size, old) = self.tables.remove(0);
            self.total -= size;
            if let Ok(old) = std::sync::Arc::try_unwrap(old) {
                let kept: usize = self.spare.iter().map(spare_footprint).sum();
                let buffers = (old.target, old.z);
                if kept + spare_footprint(&buffers) <= LANE_CACHE_MAX_TABLE
                    && self.spare.len() < LANE_CACHE_MAX_SPARE
                {
                    self.spare.push(buffers);
                }
            }
        }
    }

    /// Dropped buffers for a table of `groups` groups of `steps` steps: the smallest that holds
    /// it, else the newest (which it grows), else new ones.
    fn take_spare(&mut self, groups: usize, steps: usize) -> Buffers {
        let need = groups.saturating_mul(steps);
        let fits = (0..self.spare.len())
            .filter(|&i| self.spare[i].1.capacity() >= need && self.spare[i].0.capacity() >= groups)
            .min_by_key(|&i| self.spare[i].1.capacity());
        match fits.or(self.spare.len().checked_sub(1)) {
            Some(i) => self.spare.swap_remove(i),
            None => Buffers::default(),
        }
    }
}

/// The lane tables of every evaluator. A table is a pure function of its id, so sharing it
/// between evaluators, threads and batches cannot change a result.
static LANE_CACHE: std::sync::Mutex<LaneCache> = std::sync::Mutex::new(LaneCache {
    tables: Vec::new(),
    total: 0,
    spare: Vec::new(),
});

/// The memory the fast evaluator's cache of draws holds, in bytes: its tables' buffers and the
/// dropped ones it keeps for reuse, by capacity (at most 5 MiB and a little: the tests hold it
/// to that).
#[doc(hidden)]
pub fn lane_cache_bytes() -> usize {
    let cache = LANE_CACHE.lock().unwrap_or_else(|e| e.into_inner());
    let tables: usize = cache.tables.iter().map(|(_, size, _)| size).sum();
    let spare: usize = cache.spare.iter().map(spare_footprint).sum();
    (tables + spare) * std::mem::size_of::<F8>()
}

/// The lanes of the group of samples from `k0` (the last group padded with repeats of the last
/// sample, whose results are dropped).
fn group_lanes(k0: usize, samples: usize) -> U8 {
    let mut lanes = U8::splat(0);
    for (l, x) in lanes.0.iter_mut().enumerate() {
        *x = (k0 + l).min(samples - 1) as u32;
    }
    lanes
}

impl Evaluator for FastEvaluator {
    fn name(&self) -> &str {
        "cpu"
    }

    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        out.clear();
        // A batch with requests enough to keep every thread busy gains nothing from splitting
        // each request's samples too, and pays for the tasks.
        let threads = rayon::current_num_threads();
        let split = threads > 1 && requests.len() < SPLIT_BELOW * threads;
        requests
            .par_iter()
            .map(|r| self.evaluate_split(r, split))
            .collect_into_vec(out);
    }
}

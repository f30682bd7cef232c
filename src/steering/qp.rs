//! The per-mode steering QP of Eqs. 7-12, solved with clarabel.
//!
//! For mode (i, k), with the ego's open-loop Gaussian `N(mu_t, Sigma_t)` over the horizon
//! (Eqs. 9-10: `mu_{t+1} = A mu_t + B u_t`, `Sigma_{t+1} = A Sigma_t A^T + B W B^T`, which does not
//! depend on u) and the mode's ego target `N(mu*_ik, Sigma*_ik)`, one sequential-convex
//! iteration around the nominal plan `u_bar` solves
//!
//! ```text
//! min_{u, sigma}  1/2 (mu_N(u) - mu*)^T Sigma*^-1 (mu_N(u) - mu*)          J_influence (Eq. 8), up to constants
//!               + rho_u/2 |u|^2 + rho_du/2 sum_t |u_t - u_{t-1}|^2          regularisation (ours)
//!               + lambda_H grad E[H](u_bar)^T (u - u_bar)                   J_probe (Eq. 5), linearised
//!               + beta sigma
//! s.t.  CVaR(u_bar) + grad CVaR(u_bar)^T (u - u_bar) <= J_bar + sigma,  sigma >= 0      Eq. 11, linearised, with slack
//!       u_min <= u_t <= u_max,  |u - u_bar|_inf <= Delta                  bounds and the trust region
//! ```
//!
//! with `mu_N(u) = A^N xi_0 + sum_t A^{N-1-t} B u_t`. The KL divergence of Eq. 8 between the
//! terminal Gaussians is
//! `1/2 [tr(Sigma*^-1 Sigma_N) + (mu* - mu_N)^T Sigma*^-1 (mu* - mu_N) - n + ln(det Sigma* / det Sigma_N)]`;
//! with the open-loop covariance only the quadratic term depends
//! on u, which is why the problem is a QP. Our readings: `beta` penalises the
//! CVaR slack (the paper lists beta = 5 without defining it); the regularisation terms are ours,
//! small, and keep the plan smooth where the paper's objective does not determine it.
//!
//! **Solvers** ([`QpSolver`]). The default is our dense interior-point solver
//! ([`crate::steering::dense`]): the problem is small (21 variables at the defaults) and its
//! bounds are simple, which a sparse conic solver cannot exploit. *A departure:* the design
//! solves these QPs with clarabel; at the defaults clarabel took about half of `ours`' MPC step
//! and nearly all of `cc-mpc`'s, the dense solver a fifth of that and less (`beliefsteer bench
//! planner --qp-solver dense,clarabel`). `clarabel` stays selectable
//! (the planner files' `qp_solver = "clarabel"`) and is the reference the dense solver is
//! tested against. Both solve the same data to the same tolerances (clarabel's defaults, 1e-8):
//! the QP's structure (P, the sparsity of A) is built once per mode, each iteration writes q,
//! the CVaR row of A and b in place, and the dense solver reads its bounds and general rows from
//! them. For clarabel the data are updated in the solver (presolve and zero-dropping off so the
//! structure stays fixed; its equilibration is the one of its first solve); the dense solver
//! keeps no state between solves, so a solve depends on its own data only. The dense solver
//! leaves out general rows that cannot bind (zero coefficients on the controls and a
//! right-hand side `>= 0`, implied by `sigma >= 0`: the CVaR row without the constraint, unused
//! extra rows). A failed solve is a [`QpStatus`], never a panic.
//!
//! **Extra rows** (for the baselines, [`crate::planner::baseline`]): a QP built with
//! [`SteeringQp::with_rows`] holds a fixed number of further soft linear inequalities
//! `sum_t c_t . u_t <= b + sigma` ([`LinearRow`], sharing the slack sigma), given per solve to
//! [`SteeringQp::solve_with_rows`]; unused ones are zero rows with a loose bound. A QP built with
//! [`SteeringQp::new`] has none, and its matrices and solves are exactly those described above.

use crate::steering::dense::{DenseProblem, DenseQp, DenseStatus};
use crate::vehicle::{PathControl, PathState};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// The solver of the steering QPs (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpSolver {
    /// The dense interior-point solver ([`crate::steering::dense`]).
    #[default]
    Dense,
    /// clarabel, the sparse conic solver (the reference).
    Clarabel,
}

impl QpSolver {
    /// The name used in planner files and records.
    pub fn name(self) -> &'static str {
        match self {
            Self::Dense => "dense",
            Self::Clarabel => "clarabel",
        }
    }
}

impl crate::config::Choice for QpSolver {
    const CHOICES: &'static [Self] = &[Self::Dense, Self::Clarabel];

    fn name(self) -> &'static str {
        QpSolver::name(self)
    }

    fn about(self) -> &'static str {
        match self {
            Self::Dense => "Our dense interior-point solver (the default)",
            Self::Clarabel => "clarabel, the sparse conic solver (the reference)",
        }
    }
}

impl std::fmt::Display for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Weights of the QP that do not change between steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpWeights {
    /// `Sigma*^-1` diagonal over (s, s_dot, d, d_dot).
    pub target_precision: [f64; 4],
    pub rho_u: f64,
    pub rho_du: f64,
    pub beta: f64,
}

/// The data of one solve.
#[derive(Debug, Clone, Copy)]
pub struct QpData<'a> {
    pub xi0: PathState,
    /// `mu*` over (s, s_dot, d, d_dot).
    pub target: [f64; 4],
    /// The control applied at the previous step (for the first difference).
    pub u_prev: PathControl,
    /// The linearisation point.
    pub nominal: &'a [PathControl],
    /// `(CVaR(u_bar), grad)`, or `None` for no CVaR constraint.
    pub cvar: Option<(f64, &'a [PathControl])>,
    pub cvar_limit: f64,
    /// `lambda_H grad E[H]`, or `None` for no probing.
    pub probe_grad: Option<&'a [PathControl]>,
    /// `(a_s min, a_s max, a_d max)`.
    pub bounds: (f64, f64, f64),
    pub trust_region: f64,
}

/// How a solve ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum QpStatus {
    Solved,
    /// Solved to reduced accuracy (accepted).
    AlmostSolved,
    /// Anything else clarabel reported (infeasible, iteration limit, numerical error...).
    Failed(String),
}

impl QpStatus {
    pub fn is_ok(&self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }
}

/// A solve's result.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub status: QpStatus,
    pub u: Vec<PathControl>,
    /// The CVaR slack sigma.
    pub slack: f64,
    pub iterations: u32,
}

/// A mode's QP, structure built once.
///
/// The plan is parametrised by move blocking: the controls are held over blocks of `block`
/// steps (the last block may be shorter), so the QP has `2 ceil(N / block) + 1` variables
/// while the model, the targets and the gradients stay per step.
pub struct SteeringQp {
    n: usize,
    block: usize,
    nb: usize,
    dt: f64,
    weights: QpWeights,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// Extra linear inequality rows ([`LinearRow`]) the structure holds (0 for [`SteeringQp::new`]).
    extra: usize,
    kind: QpSolver,
    dense: DenseQp,
    /// The dense solver's data: bounds, general rows and their right-hand sides.
    lower: Vec<f64>,
    upper: Vec<f64>,
    rows: Vec<f64>,
    rhs: Vec<f64>,
}

/// An extra linear inequality of the QP over the per-step controls, soft through the shared
/// slack `sigma` (the one the CVaR row uses, penalised by `beta`):
/// `sum_t coeffs_t . u_t <= bound + sigma` (with `coeffs_t . u_t = coeffs_t.a_s u_t.a_s +
/// coeffs_t.a_d u_t.a_d`; the coefficients are summed over each move-blocking block like the
/// CVaR gradient). The baselines use them for linearised clearance and risk constraints
/// ([`crate::planner::baseline`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRow {
    /// Per-step coefficients, t = 0..N-1 (missing steps count as zero).
    pub coeffs: Vec<PathControl>,
    pub bound: f64,
}

/// The bound of an unused extra row (its coefficients are zero, so it never binds).
const INACTIVE_ROW_BOUND: f64 = 1e3;

/// Interior-point iterations per solve, for either solver.
const MAX_ITER: u32 = 100;

impl std::fmt::Debug for SteeringQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SteeringQp")
            .field("n", &self.n)
            .field("weights", &self.weights)
            .field("solver", &self.kind)
            .finish()
    }
}

impl SteeringQp {
    /// The QP for a horizon of `n` steps of `dt`, controls held over blocks of `block` steps.
    pub fn new(n: usize, dt: f64, weights: QpWeights, block: usize) -> Self {
        Self::with_rows(n, dt, weights, block, 0)
    }

    /// [`SteeringQp::new`] with room for `extra` soft linear inequality rows ([`LinearRow`],
    /// given to [`SteeringQp::solve_with_rows`]); rows not given in a solve are inactive. With
    /// `extra = 0` this is exactly [`SteeringQp::new`].
    pub fn with_rows(n: usize, dt: f64, weights: QpWeights, block: usize, extra: usize) -> Self {
        let block = block.clamp(1, n.max(1));
        let nb = n.div_ceil(block);
        let nu = 2 * n;
        // P (upper triangle, column-major): Gamma^T Q Gamma + rho_u I + rho_du D^T D over u.
        let gamma_pos = |t: usize| dt * dt * ((n - 1 - t) as f64 + 0.5);
        let gamma_vel = dt;
        let mut dense = vec![0.0; nu * nu];
        let [qs, qv, qd, qdd] = weights.target_precision;
        for axis in 0..2 {
            let (qp, qvv) = if axis == 0 { (qs, qv) } else { (qd, qdd) };
            for t1 in 0..n {
                for t2 in 0..n {
                    let v = qp * gamma_pos(t1) * gamma_pos(t2) + qvv * gamma_vel * gamma_vel;
                    dense[(2 * t1 + axis) * nu + 2 * t2 + axis] += v;
                }
                let diag = weights.rho_u + weights.rho_du * if t1 + 1 < n { 2.0 } else { 1.0 };
                dense[(2 * t1 + axis) * nu + 2 * t1 + axis] += diag;
                if t1 + 1 < n {
                    dense[(2 * t1 + axis) * nu + 2 * (t1 + 1) + axis] -= weights.rho_du;
                    dense[(2 * (t1 + 1) + axis) * nu + 2 * t1 + axis] -= weights.rho_du;
                }
            }
        }
        // Reduce to the blocked variables: P_v = M^T P_u M.
        let nv = 2 * nb + 1;
        let mut pv = vec![0.0; nv * nv];
        for r in 0..nu {
            for c in 0..nu {
                let (br, bc) = (2 * ((r / 2) / block) + r % 2, 2 * ((c / 2) / block) + c % 2);
                pv[br * nv + bc] += dense[r * nu + c];
            }
        }
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..nv {
            if c < 2 * nb {
                for r in 0..=c {
                    if r % 2 == c % 2 {
                        rowval.push(r);
                        nzval.push(pv[r * nv + c]);
                    }
                }
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(nv, nv, colptr, rowval, nzval);
        // The dense solver's Hessian: the same P, full.
        let mut p_full = vec![0.0; nv * nv];
        for c in 0..2 * nb {
            for r in 0..2 * nb {
                if r % 2 == c % 2 {
                    p_full[r * nv + c] = pv[r.min(c) * nv + r.max(c)];
                }
            }
        }
        // A: row 0 the CVaR row, row 1 -sigma <= 0, then +u_j <= hi_j and -u_j <= -lo_j, then
        // the extra rows (dense over the controls, -sigma).
        let m = 2 + 4 * nb + extra;
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for j in 0..2 * nb {
            rowval.extend([0, 2 + 2 * j, 3 + 2 * j]);
            nzval.extend([0.0, 1.0, -1.0]);
            for r in 0..extra {
                rowval.push(2 + 4 * nb + r);
                nzval.push(0.0);
            }
            colptr.push(rowval.len());
        }
        rowval.extend([0, 1]);
        nzval.extend([-1.0, -1.0]);
        for r in 0..extra {
            rowval.push(2 + 4 * nb + r);
            nzval.push(-1.0);
        }
        colptr.push(rowval.len());
        let a = CscMatrix::new(m, nv, colptr, rowval, nzval);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(MAX_ITER)
            .build()
            .expect("valid clarabel settings");
        Self {
            n,
            block,
            nb,
            dt,
            weights,
            p,
            a,
            cones: vec![SupportedConeT::NonnegativeConeT(m)],
            settings,
            solver: None,
            q: vec![0.0; nv],
            b: vec![0.0; m],
            extra,
            kind: QpSolver::default(),
            dense: DenseQp::new(nv, p_full, MAX_ITER),
            lower: vec![0.0; nv],
            upper: vec![0.0; nv],
            rows: Vec::new(),
            rhs: Vec::new(),
        }
    }

    /// The same QP solved by `solver`.
    pub fn with_solver(mut self, solver: QpSolver) -> Self {
        self.kind = solver;
        self
    }

    /// How many extra rows the structure holds.
    pub fn extra_rows(&self) -> usize {
        self.extra
    }

    /// The terminal mean `mu_N(u)` of the linear model from `xi0`.
    pub fn terminal_mean(&self, xi0: &PathState, u: &[PathControl]) -> [f64; 4] {
        let (n, dt) = (self.n, self.dt);
        let mut m = [
            xi0.s + n as f64 * dt * xi0.s_dot,
            xi0.s_dot,
            xi0.d + n as f64 * dt * xi0.d_dot,
            xi0.d_dot,
        ];
        for (t, c) in u.iter().enumerate() {
            let g = dt * dt * ((n - 1 - t) as f64 + 0.5);
            m[0] += g * c.a_s;
            m[1] += dt * c.a_s;
            m[2] += g * c.a_d;
            m[3] += dt * c.a_d;
        }
        m
    }

    /// The quadratic part of J_influence plus the regularisation at `u` (the QP's objective
    /// without the linearised terms).
    pub fn influence_cost(
        &self,
        xi0: &PathState,
        target: &[f64; 4],
        u_prev: &PathControl,
        u: &[PathControl],
    ) -> f64 {
        let m = self.terminal_mean(xi0, u);
        let w = &self.weights;
        let mut j = 0.0;
        for k in 0..4 {
            j += 0.5 * w.target_precision[k] * (m[k] - target[k]).powi(2);
        }
        let mut prev = *u_prev;
        for c in u {
            j += 0.5 * w.rho_u * (c.a_s * c.a_s + c.a_d * c.a_d);
            j += 0.5 * w.rho_du * ((c.a_s - prev.a_s).powi(2) + (c.a_d - prev.a_d).powi(2));
            prev = *c;
        }
        j
    }

    /// Solves one iteration (module docs).
    pub fn solve(&mut self, d: &QpData<'_>) -> QpSolution {
        self.solve_with_rows(d, &[])
    }

    /// [`SteeringQp::solve`] with extra soft linear rows (at most [`SteeringQp::extra_rows`];
    /// more is a failed status, never a panic).
    pub fn solve_with_rows(&mut self, d: &QpData<'_>, rows: &[LinearRow]) -> QpSolution {
        if rows.len() > self.extra {
            return QpSolution {
                status: QpStatus::Failed(format!(
                    "{} extra rows given, the structure holds {}",
                    rows.len(),
                    self.extra
                )),
                u: d.nominal.to_vec(),
                slack: 0.0,
                iterations: 0,
            };
        }
        let (n, nb, block) = (self.n, self.nb, self.block);
        let dt = self.dt;
        let w = self.weights;
        let blk = |t: usize| t / block;
        // q_u = Gamma^T Q (c - mu*) - rho_du [u_prev, 0...] + lambda_H g, reduced to blocks;
        // q_sigma = beta.
        let c = self.terminal_mean(&d.xi0, &[]);
        let r = [
            c[0] - d.target[0],
            c[1] - d.target[1],
            c[2] - d.target[2],
            c[3] - d.target[3],
        ];
        self.q.fill(0.0);
        for t in 0..n {
            let g = dt * dt * ((n - 1 - t) as f64 + 0.5);
            let mut qs = w.target_precision[0] * r[0] * g + w.target_precision[1] * r[1] * dt;
            let mut qd = w.target_precision[2] * r[2] * g + w.target_precision[3] * r[3] * dt;
            if let Some(pg) = d.probe_grad {
                qs += pg[t].a_s;
                qd += pg[t].a_d;
            }
            if t == 0 {
                qs -= w.rho_du * d.u_prev.a_s;
                qd -= w.rho_du * d.u_prev.a_d;
            }
            self.q[2 * blk(t)] += qs;
            self.q[2 * blk(t) + 1] += qd;
        }
        self.q[2 * nb] = w.beta;
        // The CVaR row (block sums of the per-step gradient) and the bounds around the block
        // means of the nominal plan.
        let (lo_s, hi_s, ad_max) = d.bounds;
        let mut grad_dot_nominal = 0.0;
        let mut gb = vec![(0.0, 0.0); nb];
        let mut mean = vec![(0.0, 0.0, 0usize); nb];
        for t in 0..n {
            if let Some((_, g)) = d.cvar {
                gb[blk(t)].0 += g[t].a_s;
                gb[blk(t)].1 += g[t].a_d;
                grad_dot_nominal += g[t].a_s * d.nominal[t].a_s + g[t].a_d * d.nominal[t].a_d;
            }
            let e = &mut mean[blk(t)];
            e.0 += d.nominal[t].a_s;
            e.1 += d.nominal[t].a_d;
            e.2 += 1;
        }
        let stride = 3 + self.extra;
        for b in 0..nb {
            self.a.nzval[stride * (2 * b)] = gb[b].0;
            self.a.nzval[stride * (2 * b + 1)] = gb[b].1;
            let (u0s, u0d) = (mean[b].0 / mean[b].2 as f64, mean[b].1 / mean[b].2 as f64);
            let tr = d.trust_region;
            let (s_hi, d_hi) = (hi_s.min(u0s + tr), ad_max.min(u0d + tr));
            self.b[2 + 4 * b] = s_hi;
            self.b[3 + 4 * b] = -(lo_s.max(u0s - tr)).min(s_hi);
            self.b[4 + 4 * b] = d_hi;
            self.b[5 + 4 * b] = -((-ad_max).max(u0d - tr)).min(d_hi);
        }
        self.b[0] = match d.cvar {
            Some((v, _)) => d.cvar_limit - v + grad_dot_nominal,
            None => 1.0,
        };
        self.b[1] = 0.0;
        // The extra rows: block sums of the coefficients (zero and a loose bound when unused).
        for r in 0..self.extra {
            let mut cb = vec![(0.0, 0.0); nb];
            let bound = match rows.get(r) {
                Some(row) => {
                    for (t, c) in row.coeffs.iter().enumerate().take(n) {
                        cb[blk(t)].0 += c.a_s;
                        cb[blk(t)].1 += c.a_d;
                    }
                    row.bound
                }
                None => INACTIVE_ROW_BOUND,
            };
            for (b, c) in cb.iter().enumerate() {
                self.a.nzval[stride * (2 * b) + 3 + r] = c.0;
                self.a.nzval[stride * (2 * b + 1) + 3 + r] = c.1;
            }
            self.b[2 + 4 * nb + r] = if bound.is_finite() {
                bound
            } else {
                INACTIVE_ROW_BOUND
            };
        }
        let (status, x, iterations) = match self.kind {
            QpSolver::Clarabel => match self.solve_clarabel(d, rows) {
                Ok(r) => r,
                Err(sol) => return sol,
            },
            QpSolver::Dense => self.solve_dense(),
        };
        let ok = status.is_ok() && x.iter().all(|x| x.is_finite());
        let u = if ok {
            (0..n)
                .map(|t| PathControl {
                    a_s: x[2 * blk(t)],
                    a_d: x[2 * blk(t) + 1],
                })
                .collect()
        } else {
            d.nominal.to_vec()
        };
        QpSolution {
            status: if ok || !status.is_ok() {
                status
            } else {
                QpStatus::Failed("non-finite solution".into())
            },
            u,
            slack: if ok { x[2 * nb].max(0.0) } else { 0.0 },
            iterations,
        }
    }

    /// The dense solver on the data written by [`SteeringQp::solve_with_rows`]: the bounds are
    /// the box rows of `b`, the general rows the CVaR row and the extra rows of `A` (those that
    /// cannot bind left out).
    fn solve_dense(&mut self) -> (QpStatus, Vec<f64>, u32) {
        let nb = self.nb;
        let nv = 2 * nb + 1;
        let stride = 3 + self.extra;
        for j in 0..2 * nb {
            self.upper[j] = self.b[2 + 2 * j];
            self.lower[j] = -self.b[3 + 2 * j];
        }
        self.lower[2 * nb] = -self.b[1];
        self.upper[2 * nb] = f64::INFINITY;
        self.rows.clear();
        self.rhs.clear();
        // Row 0 (CVaR) at offset 0 of each column, extra row r at offset 3 + r.
        for (offset, rhs) in std::iter::once((0, self.b[0]))
            .chain((0..self.extra).map(|r| (3 + r, self.b[2 + 4 * nb + r])))
        {
            let coeff = |j: usize| self.a.nzval[stride * j + offset];
            if rhs >= 0.0 && (0..2 * nb).all(|j| coeff(j) == 0.0) {
                continue;
            }
            self.rows.extend((0..2 * nb).map(coeff));
            self.rows.push(-1.0);
            self.rhs.push(rhs);
        }
        debug_assert_eq!(self.rows.len(), self.rhs.len() * nv);
        let st = self.dense.solve(&DenseProblem {
            q: &self.q,
            lower: &self.lower,
            upper: &self.upper,
            rows: &self.rows,
            rhs: &self.rhs,
        });
        let status = match st {
            DenseStatus::Solved => QpStatus::Solved,
            DenseStatus::AlmostSolved => QpStatus::AlmostSolved,
            other => QpStatus::Failed(format!("{other:?}")),
        };
        (
            status,
            self.dense.solution().to_vec(),
            self.dense.iterations(),
        )
    }

    /// clarabel on the data written by [`SteeringQp::solve_with_rows`] (updated in place after
    /// the first solve); `Err` is a setup failure's result.
    fn solve_clarabel(
        &mut self,
        d: &QpData<'_>,
        rows: &[LinearRow],
    ) -> Result<(QpStatus, Vec<f64>, u32), QpSolution> {
        let solver = match &mut self.solver {
            Some(s) => {
                let ok = s.update_q(&self.q).is_ok()
                    && s.update_b(&self.b).is_ok()
                    && s.update_A(&self.a.nzval).is_ok();
                if !ok {
                    self.solver = None;
                    return Err(self.solve_with_rows(d, rows));
                }
                s
            }
            None => match DefaultSolver::new(
                &self.p,
                &self.q,
                &self.a,
                &self.b,
                &self.cones,
                self.settings.clone(),
            ) {
                Ok(s) => self.solver.insert(s),
                Err(e) => {
                    return Err(QpSolution {
                        status: QpStatus::Failed(format!("setup: {e}")),
                        u: d.nominal.to_vec(),
                        slack: 0.0,
                        iterations: 0,
                    });
                }
            },
        };
        solver.solve();
        let sol = &solver.solution;
        let status = match sol.status {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            other => QpStatus::Failed(format!("{other:?}")),
        };
        Ok((status, sol.x.clone(), sol.iterations))
    }
}

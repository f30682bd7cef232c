//! A dense primal-dual interior-point solver for the planners' small QPs.
//!
//! The steering QP of a mode ([`crate::steering::qp`]) has 2 ceil(N / block) + 1 variables (21 at
//! the defaults), a bound on every variable and a handful of general rows (the CVaR row; the
//! baselines' clearance and risk rows). A general-purpose sparse conic solver spends most of its
//! time on that generality at this size; this one works on dense matrices and treats bounds as
//! what they are.
//!
//! ```text
//! min_x  1/2 x^T P x + q^T x
//! s.t.   a_k^T x <= b_k             (general rows, k = 0..m_g)
//!        l_i <= x_i <= u_i          (either side may be infinite)
//! ```
//!
//! **Method.** Mehrotra's predictor-corrector on the inequality form `G x + s = h`, `s, z >= 0`
//! (the general rows, then the finite upper bounds as `x_i <= u_i`, then the finite lower ones as
//! `-x_i <= -l_i`). Every iteration factors the normal matrix `P + G^T diag(z / s) G` by Cholesky
//! once and solves with it twice (the affine and the corrected direction); the bounds add to its
//! diagonal only, each general row a rank-one term. Starting point: the solution of the KKT system
//! with unit scaling, shifted into the interior (the standard heuristic of Vandenberghe's conic
//! QP solver); step 0.99 of the way to the boundary.
//!
//! **Termination** (clarabel's tests, the same tolerances as its defaults): solved when the
//! primal residual `|G x + s - h|_inf <= 1e-8 (1 + max(|h|, |G x|, |s|))`, the dual residual
//! `|P x + q + G^T z|_inf <= 1e-8 (1 + max(|q|, |P x|, |G^T z|))` and the duality gap
//! `s^T z <= 1e-8` or `<= 1e-8 min(|p|, |d|)` (`p = 1/2 x^T P x + q^T x`,
//! `d = -1/2 x^T P x - h^T z`). The gap is the complementarity `s^T z` rather than clarabel's
//! `|p - d|`, which in exact arithmetic is `s^T z` plus residual terms: in the normal equations
//! the residuals' rounding (`x^T r_d`) grows as the scaling `z / s` of the active bounds does and
//! can hold `|p - d|` above 1e-8 while every other test has passed. When the iterations run out or the step stalls, the point is
//! *almost solved* if it passes the same tests at clarabel's reduced tolerances (1e-4 for the
//! residuals, 5e-5 for the gap); otherwise the solve fails. A normal matrix that is not positive
//! definite, or non-finite data, fails the solve (never a panic).
//!
//! It does not detect infeasibility: the planners' QPs are feasible by construction (the bounds
//! are ordered, and every general row shares the CVaR slack sigma, which has no upper bound), and
//! an infeasible problem ends as a failed solve when the iterations run out.

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DenseStatus {
    Solved,
    /// Passed the reduced tolerances only (the iterations ran out or the step stalled).
    AlmostSolved,
    /// The iterations ran out without reaching even the reduced tolerances.
    MaxIterations,
    /// The normal matrix was not positive definite or an iterate was not finite.
    Numerical,
    /// The data were not finite or the bounds were crossed (`l_i > u_i`).
    BadData,
}

impl DenseStatus {
    /// Solved, to full or reduced accuracy.
    pub fn is_ok(self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }
}

/// One problem's data (the Hessian is the solver's own, [`DenseQp::new`]).
#[derive(Debug, Clone, Copy)]
pub struct DenseProblem<'a> {
    /// The linear cost, length n.
    pub q: &'a [f64],
    /// Lower bounds, length n (`-inf` for none).
    pub lower: &'a [f64],
    /// Upper bounds, length n (`+inf` for none).
    pub upper: &'a [f64],
    /// The general rows `a_k`, row-major, `m_g x n`.
    pub rows: &'a [f64],
    /// Their right-hand sides `b_k`, length `m_g`.
    pub rhs: &'a [f64],
}

/// Full tolerances (clarabel's defaults).
const TOL_FEAS: f64 = 1e-8;
const TOL_GAP: f64 = 1e-8;
/// Reduced tolerances (clarabel's defaults).
const REDUCED_TOL_FEAS: f64 = 1e-4;
const REDUCED_TOL_GAP: f64 = 5e-5;
/// The fraction of the step to the boundary taken.
const STEP_FRACTION: f64 = 0.99;
/// A step shorter than this is a stall.
const MIN_STEP: f64 = 1e-10;

/// Which inequality a row of `G` is.
#[derive(Debug, Clone, Copy)]
enum Row {
    /// General row k.
    General(usize),
    /// `x_i <= u_i`.
    Upper(usize),
    /// `-x_i <= -l_i`.
    Lower(usize),
}

/// The solver: the Hessian, built once, and scratch reused across solves.
#[derive(Debug, Clone)]
pub struct DenseQp {
    n: usize,
    /// `P`, full and symmetric, row-major.
    p: Vec<f64>,
    max_iter: u32,
    /// The solution of the last solve (its last iterate when it failed).
    x: Vec<f64>,
    iterations: u32,
    rows: Vec<Row>,
    h: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    /// The normal matrix and its Cholesky factor (lower triangle, row-major).
    k: Vec<f64>,
    scratch: Scratch,
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    rd: Vec<f64>,
    rp: Vec<f64>,
    w: Vec<f64>,
    rhs: Vec<f64>,
    dx: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    ds_aff: Vec<f64>,
    dz_aff: Vec<f64>,
    rc: Vec<f64>,
    gx: Vec<f64>,
    px: Vec<f64>,
    gtz: Vec<f64>,
    v: Vec<f64>,
}

impl DenseQp {
    /// A solver for `n` variables with Hessian `p` (row-major `n x n`; symmetric, positive
    /// semidefinite, and positive definite on the directions the constraints leave free) and at
    /// most `max_iter` iterations per solve.
    pub fn new(n: usize, p: Vec<f64>, max_iter: u32) -> Self {
        assert_eq!(p.len(), n * n, "the Hessian must be n x n");
        Self {
            n,
            p,
            max_iter,
            x: vec![0.0; n],
            iterations: 0,
            rows: Vec::new(),
            h: Vec::new(),
            s: Vec::new(),
            z: Vec::new(),
            k: vec![0.0; n * n],
            scratch: Scratch::default(),
        }
    }

    /// The last solve's solution (its last iterate when it failed).
    pub fn solution(&self) -> &[f64] {
        &self.x
    }

    /// The last solve's iterations.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// Solves one problem (module docs).
    pub fn solve(&mut self, d: &DenseProblem<'_>) -> DenseStatus {
        self.iterations = 0;
        let n = self.n;
        let mg = d.rhs.len();
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if d.q.len() != n
            || d.lower.len() != n
            || d.upper.len() != n
            || d.rows.len() != mg * n
            || !finite(d.q)
            || !finite(d.rows)
            || !finite(d.rhs)
            || d.lower.iter().any(|l| l.is_nan() || *l == f64::INFINITY)
            || d.upper
                .iter()
                .any(|u| u.is_nan() || *u == f64::NEG_INFINITY)
            || d.lower.iter().zip(d.upper).any(|(l, u)| l > u)
        {
            return DenseStatus::BadData;
        }
        self.rows.clear();
        self.h.clear();
        for (k, b) in d.rhs.iter().enumerate() {
            self.rows.push(Row::General(k));
            self.h.push(*b);
        }
        for (i, u) in d.upper.iter().enumerate() {
            if u.is_finite() {
                self.rows.push(Row::Upper(i));
                self.h.push(*u);
            }
        }
        for (i, l) in d.lower.iter().enumerate() {
            if l.is_finite() {
                self.rows.push(Row::Lower(i));
                self.h.push(-*l);
            }
        }
        let m = self.rows.len();
        let sc = &mut self.scratch;
        for v in [
            &mut sc.rp,
            &mut sc.w,
            &mut sc.ds,
            &mut sc.dz,
            &mut sc.ds_aff,
            &mut sc.dz_aff,
            &mut sc.rc,
            &mut sc.gx,
            &mut sc.v,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        for v in [&mut sc.rd, &mut sc.rhs, &mut sc.dx, &mut sc.px, &mut sc.gtz] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.s.clear();
        self.s.resize(m, 0.0);
        self.z.clear();
        self.z.resize(m, 0.0);
        if m == 0 {
            // Unconstrained: P x = -q.
            self.k.copy_from_slice(&self.p);
            if !cholesky(&mut self.k, n) {
                return DenseStatus::Numerical;
            }
            for (x, q) in self.x.iter_mut().zip(d.q) {
                *x = -q;
            }
            cholesky_solve(&self.k, n, &mut self.x);
            return if finite(&self.x) {
                DenseStatus::Solved
            } else {
                DenseStatus::Numerical
            };
        }
        if !self.start(d) {
            return DenseStatus::Numerical;
        }
        let mut last_ok = None;
        for it in 0..self.max_iter {
            self.iterations = it;
            let check = self.residuals(d);
            if check.passes(TOL_FEAS, TOL_GAP) {
                return DenseStatus::Solved;
            }
            if check.passes(REDUCED_TOL_FEAS, REDUCED_TOL_GAP) {
                last_ok = Some(self.x.clone());
            }
            match self.iterate(d) {
                Some(alpha) if alpha >= MIN_STEP => {}
                _ => return self.give_up(d, last_ok),
            }
        }
        self.iterations = self.max_iter;
        if self.residuals(d).passes(TOL_FEAS, TOL_GAP) {
            return DenseStatus::Solved;
        }
        self.give_up(d, last_ok)
    }

    /// Ends a solve that did not converge: almost solved if the current point (or, failing that,
    /// the last point that did) passes the reduced tolerances.
    fn give_up(&mut self, d: &DenseProblem<'_>, last_ok: Option<Vec<f64>>) -> DenseStatus {
        let finite = self
            .x
            .iter()
            .chain(&self.s)
            .chain(&self.z)
            .all(|v| v.is_finite());
        if finite && self.residuals(d).passes(REDUCED_TOL_FEAS, REDUCED_TOL_GAP) {
            return DenseStatus::AlmostSolved;
        }
        if let Some(x) = last_ok {
            self.x = x;
            return DenseStatus::AlmostSolved;
        }
        if finite {
            DenseStatus::MaxIterations
        } else {
            DenseStatus::Numerical
        }
    }

    /// `out = G x` (length m).
    fn g_times(&self, d: &DenseProblem<'_>, x: &[f64], out: &mut [f64]) {
        let n = self.n;
        for (o, r) in out.iter_mut().zip(&self.rows) {
            *o = match *r {
                Row::General(k) => dot(&d.rows[k * n..(k + 1) * n], x),
                Row::Upper(i) => x[i],
                Row::Lower(i) => -x[i],
            };
        }
    }

    /// `out += sign G^T v` (length n).
    fn gt_times_add(&self, d: &DenseProblem<'_>, v: &[f64], sign: f64, out: &mut [f64]) {
        let n = self.n;
        for (vi, r) in v.iter().zip(&self.rows) {
            let vi = sign * vi;
            match *r {
                Row::General(k) => {
                    for (o, a) in out.iter_mut().zip(&d.rows[k * n..(k + 1) * n]) {
                        *o += vi * a;
                    }
                }
                Row::Upper(i) => out[i] += vi,
                Row::Lower(i) => out[i] -= vi,
            }
        }
    }

    /// Factors `P + G^T diag(w) G` into `self.k`; false if it is not positive definite.
    fn factor(&mut self, d: &DenseProblem<'_>, w: &[f64]) -> bool {
        let n = self.n;
        self.k.copy_from_slice(&self.p);
        for (wi, r) in w.iter().zip(&self.rows) {
            match *r {
                Row::General(k) => {
                    let a = &d.rows[k * n..(k + 1) * n];
                    for (i, ai) in a.iter().enumerate() {
                        if *ai == 0.0 {
                            continue;
                        }
                        let f = wi * ai;
                        // The lower triangle only (the factorisation reads no more).
                        for (kj, aj) in self.k[i * n..i * n + i + 1].iter_mut().zip(a) {
                            *kj += f * aj;
                        }
                    }
                }
                Row::Upper(i) | Row::Lower(i) => self.k[i * n + i] += wi,
            }
        }
        cholesky(&mut self.k, n)
    }

    /// The starting point: `[P G^T; G -I] [x; z] = [-q; h]` (through `(P + G^T G) x = -q +
    /// G^T h`, `z = G x - h`), `s = -z`, both shifted into the interior.
    fn start(&mut self, d: &DenseProblem<'_>) -> bool {
        let m = self.rows.len();
        let ones = vec![1.0; m];
        if !self.factor(d, &ones) {
            return false;
        }
        let mut rhs: Vec<f64> = d.q.iter().map(|q| -q).collect();
        self.gt_times_add(d, &self.h, 1.0, &mut rhs);
        cholesky_solve(&self.k, self.n, &mut rhs);
        self.x.copy_from_slice(&rhs);
        let mut gx = vec![0.0; m];
        self.g_times(d, &self.x, &mut gx);
        for ((z, s), (g, h)) in self
            .z
            .iter_mut()
            .zip(&mut self.s)
            .zip(gx.iter().zip(&self.h))
        {
            *z = g - h;
            *s = -*z;
        }
        shift_into_interior(&mut self.s);
        shift_into_interior(&mut self.z);
        self.x.iter().all(|v| v.is_finite())
    }

    /// The residuals and objectives at the current point.
    fn residuals(&mut self, d: &DenseProblem<'_>) -> Check {
        let n = self.n;
        let mut sc = std::mem::take(&mut self.scratch);
        // P x, four rows at a time (each row summed in order, as `dot`: the same bits).
        let mut i = 0;
        while i + 4 <= n {
            let row = |r: usize| &self.p[(i + r) * n..(i + r + 1) * n];
            let px = dot4([row(0), row(1), row(2), row(3)], &self.x);
            sc.px[i..i + 4].copy_from_slice(&px);
            i += 4;
        }
        for i in i..n {
            sc.px[i] = dot(&self.p[i * n..(i + 1) * n], &self.x);
        }
        self.g_times(d, &self.x, &mut sc.gx);
        sc.gtz.fill(0.0);
        self.gt_times_add(d, &self.z, 1.0, &mut sc.gtz);
        for i in 0..n {
            sc.rd[i] = sc.px[i] + d.q[i] + sc.gtz[i];
        }
        for i in 0..self.rows.len() {
            sc.rp[i] = sc.gx[i] + self.s[i] - self.h[i];
        }
        let xpx = dot(&self.x, &sc.px);
        let pobj = 0.5 * xpx + dot(d.q, &self.x);
        let dobj = -0.5 * xpx - dot(&self.h, &self.z);
        let check = Check {
            primal: norm_inf(&sc.rp),
            primal_scale: 1.0
                + norm_inf(&self.h)
                    .max(norm_inf(&sc.gx))
                    .max(norm_inf(&self.s)),
            dual: norm_inf(&sc.rd),
            dual_scale: 1.0 + norm_inf(d.q).max(norm_inf(&sc.px)).max(norm_inf(&sc.gtz)),
            gap: dot(&self.s, &self.z),
            gap_scale: pobj.abs().min(dobj.abs()),
        };
        self.scratch = sc;
        check
    }

    /// One predictor-corrector iteration from the residuals [`DenseQp::residuals`] left in the
    /// scratch; returns the step length taken (`None` on numerical failure).
    fn iterate(&mut self, d: &DenseProblem<'_>) -> Option<f64> {
        let m = self.rows.len();
        let mut sc = std::mem::take(&mut self.scratch);
        let mu = dot(&self.s, &self.z) / m as f64;
        for i in 0..m {
            sc.w[i] = self.z[i] / self.s[i];
        }
        if !self.factor(d, &sc.w) {
            self.scratch = sc;
            return None;
        }
        // Affine direction: r_c = -s z.
        for i in 0..m {
            sc.rc[i] = -self.s[i] * self.z[i];
        }
        self.direction(d, &mut sc);
        let a_aff = step_to_boundary(&self.s, &sc.ds).min(step_to_boundary(&self.z, &sc.dz));
        let mut mu_aff = 0.0;
        for i in 0..m {
            mu_aff += (self.s[i] + a_aff * sc.ds[i]) * (self.z[i] + a_aff * sc.dz[i]);
        }
        mu_aff /= m as f64;
        let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
        // Corrected direction: r_c = -s z - ds_aff dz_aff + sigma mu.
        sc.ds_aff.copy_from_slice(&sc.ds);
        sc.dz_aff.copy_from_slice(&sc.dz);
        for i in 0..m {
            sc.rc[i] = -self.s[i] * self.z[i] - sc.ds_aff[i] * sc.dz_aff[i] + sigma * mu;
        }
        self.direction(d, &mut sc);
        let alpha = (STEP_FRACTION
            * step_to_boundary(&self.s, &sc.ds).min(step_to_boundary(&self.z, &sc.dz)))
        .min(1.0);
        for (x, dx) in self.x.iter_mut().zip(&sc.dx) {
            *x += alpha * dx;
        }
        for i in 0..m {
            self.s[i] += alpha * sc.ds[i];
            self.z[i] += alpha * sc.dz[i];
        }
        let finite = self
            .x
            .iter()
            .chain(&self.s)
            .chain(&self.z)
            .all(|v| v.is_finite());
        self.scratch = sc;
        finite.then_some(alpha)
    }

    /// The Newton direction for the complementarity right-hand side `sc.rc`, with the factor of
    /// `P + G^T W G` in `self.k`:
    /// `(P + G^T W G) dx = -r_d - G^T (W r_p + r_c / s)`, `dz = W (G dx + r_p) + r_c / s`,
    /// `ds = -r_p - G dx`.
    fn direction(&self, d: &DenseProblem<'_>, sc: &mut Scratch) {
        let m = self.rows.len();
        for i in 0..m {
            sc.v[i] = sc.w[i] * sc.rp[i] + sc.rc[i] / self.s[i];
        }
        for (r, rd) in sc.rhs.iter_mut().zip(&sc.rd) {
            *r = -rd;
        }
        self.gt_times_add(d, &sc.v, -1.0, &mut sc.rhs);
        cholesky_solve(&self.k, self.n, &mut sc.rhs);
        sc.dx.copy_from_slice(&sc.rhs);
        self.g_times(d, &sc.dx, &mut sc.ds);
        for i in 0..m {
            let gdx = sc.ds[i];
            sc.dz[i] = sc.w[i] * (gdx + sc.rp[i]) + sc.rc[i] / self.s[i];
            sc.ds[i] = -sc.rp[i] - gdx;
        }
    }
}

/// The convergence tests' quantities.
struct Check {
    primal: f64,
    primal_scale: f64,
    dual: f64,
    dual_scale: f64,
    gap: f64,
    gap_scale: f64,
}

impl Check {
    fn passes(&self, feas: f64, gap: f64) -> bool {
        self.primal <= feas * self.primal_scale
            && self.dual <= feas * self.dual_scale
            && (self.gap <= gap || self.gap <= gap * self.gap_scale)
    }
}

#[doc(hidden)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Shifts `v` into the interior: when its minimum is not safely positive (below `1e-8` of its
/// scale), by `1 - min`.
fn shift_into_interior(v: &mut [f64]) {
    let min = v.iter().fold(f64::INFINITY, |m, x| m.min(*x));
    if min < 1e-8 * norm_inf(v).max(1.0) {
        for x in v.iter_mut() {
            *x += 1.0 - min;
        }
    }
}

/// The largest `a` in (0, inf) with `v + a dv >= 0` (infinite if `dv >= 0`).
fn step_to_boundary(v: &[f64], dv: &[f64]) -> f64 {
    v.iter()
        .zip(dv)
        .filter(|(_, d)| **d < 0.0)
        .map(|(x, d)| -x / d)
        .fold(f64::INFINITY, f64::min)
}

/// In-place Cholesky of the lower triangle of the row-major `n x n` matrix `a` (the upper
/// triangle is not read); false if it is not positive definite.
#[doc(hidden)]
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let row_j = &mut a[j * n..(j + 1) * n];
        let mut diag = row_j[j];
        for v in &row_j[..j] {
            diag -= v * v;
        }
        if !positive_finite(diag) {
            return false;
        }
        let diag = diag.sqrt();
        row_j[j] = diag;
        // The rows below, four at a time: their dot products with row j are independent, and
        // run side by side they overlap the additions' latency. Each is still summed in its own
        // order, as `dot`, so the factor has the same bits as one row at a time.
        let (upper, lower) = a.split_at_mut((j + 1) * n);
        let lj = &upper[j * n..j * n + j];
        let mut groups = lower.chunks_exact_mut(4 * n);
        for g in groups.by_ref() {
            let (r0, rest) = g.split_at_mut(n);
            let (r1, rest) = rest.split_at_mut(n);
            let (r2, r3) = rest.split_at_mut(n);
            let acc = dot4([&r0[..j], &r1[..j], &r2[..j], &r3[..j]], lj);
            for (li, acc) in [r0, r1, r2, r3].into_iter().zip(acc) {
                li[j] = (li[j] - acc) / diag;
            }
        }
        for li in groups.into_remainder().chunks_exact_mut(n) {
            li[j] = (li[j] - dot(&li[..j], lj)) / diag;
        }
    }
    true
}

/// Four dot products with one vector, each summed in order from `-0.0` (as [`dot`]).
#[inline(always)]
fn dot4(rows: [&[f64]; 4], b: &[f64]) -> [f64; 4] {
    let [r0, r1, r2, r3] = rows;
    let (r0, r1, r2, r3) = (
        &r0[..b.len()],
        &r1[..b.len()],
        &r2[..b.len()],
        &r3[..b.len()],
    );
    let mut acc = [-0.0f64; 4];
    for (k, &bk) in b.iter().enumerate() {
        acc[0] += r0[k] * bk;
        acc[1] += r1[k] * bk;
        acc[2] += r2[k] * bk;
        acc[3] += r3[k] * bk;
    }
    acc
}

/// `v > 0` and finite (false for NaN).
fn positive_finite(v: f64) -> bool {
    v > 0.0 && v.is_finite()
}

/// Solves `L L^T x = b` in place with the factor of [`cholesky`].
#[doc(hidden)]
pub fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    // Forward, four rows at a time: their dot products with `b[..i]` run side by side, then
    // each row takes the terms of the rows solved before it within the four. Every row sums
    // its terms in the same order as one row at a time (`dot`), so the same bits.
    let mut i = 0;
    while i + 4 <= n {
        let row = |r: usize| &l[(i + r) * n..(i + r) * n + i + r];
        let mut acc = dot4(
            [&row(0)[..i], &row(1)[..i], &row(2)[..i], &row(3)[..i]],
            &b[..i],
        );
        for r in 0..4 {
            for (q, &lq) in row(r)[i..].iter().enumerate() {
                acc[r] += lq * b[i + q];
            }
            b[i + r] = (b[i + r] - acc[r]) / l[(i + r) * n + i + r];
        }
        i += 4;
    }
    for i in i..n {
        let v = b[i] - dot(&l[i * n..i * n + i], &b[..i]);
        b[i] = v / l[i * n + i];
    }
    back_substitute(l, n, b);
}

/// Solves `L^T x = b` in place (the second half of [`cholesky_solve`]), one row at a time: each
/// row's subtractions depend on the row solved just before it, in this order.
#[doc(hidden)]
pub fn back_substitute(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let mut v = b[i];
        for j in i + 1..n {
            v -= l[j * n + i] * b[j];
        }
        b[i] = v / l[i * n + i];
    }
}

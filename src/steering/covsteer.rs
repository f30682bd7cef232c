//! Feedback covariance steering of a discrete-time linear Gaussian system, solved as the lossless
//! convex SDP.
//!
//! # Problem
//!
//! The system is `x_{k+1} = A x_k + B u_k + D w_k` with `x_k` in R^n, `u_k` in R^m and
//! `w_k ~ N(0, I_p)` independent of everything else, so the process noise covariance is
//! `W = D D^T`. The initial state is `x_0 ~ N(mu0, Sigma0)`. The policy is affine state feedback
//! about the mean,
//!
//! ```text
//! u_k = K_k (x_k - mu_k) + v_k,        k = 0, ..., N-1,
//! ```
//!
//! so the state stays Gaussian, `x_k ~ N(mu_k, Sigma_k)`, with
//!
//! ```text
//! mu_{k+1}    = A mu_k + B v_k,                                   mu_0    = mu0,
//! Sigma_{k+1} = (A + B K_k) Sigma_k (A + B K_k)^T + W,            Sigma_0 = Sigma0.
//! ```
//!
//! The terminal conditions are `mu_N = mu_n` and either `Sigma_N = sigma_n`
//! ([`Terminal::Equal`]) or `Sigma_N <= sigma_n` in the Loewner order ([`Terminal::Bound`]).
//! The cost is the expected quadratic cost of the first N steps,
//!
//! ```text
//! J = sum_{k=0}^{N-1} E[x_k^T Q x_k + u_k^T R u_k]
//!   = sum_{k=0}^{N-1} (mu_k^T Q mu_k + v_k^T R v_k)                    (cost_mean)
//!   + sum_{k=0}^{N-1} (tr(Q Sigma_k) + tr(R K_k Sigma_k K_k^T))        (cost_covariance)
//! ```
//!
//! (`Sigma_N` carries no cost; it is only constrained). The two parts decouple: the mean part is
//! an equality-constrained QP in `(mu_1..mu_N, v_0..v_{N-1})`, the covariance part is
//! nonconvex in `K_k`.
//!
//! # The lossless convex relaxation
//!
//! Following Okamoto, Goldshtein and Tsiotras, "Optimal covariance control for stochastic
//! systems under chance constraints", IEEE Control Systems Letters 2(2), 2018, and Liu,
//! Rapakoulias and Tsiotras, "Optimal covariance steering for discrete-time linear stochastic
//! systems" (arXiv:2211.00618, 2022), substitute `U_k = K_k Sigma_k` and relax
//! `Y_k = U_k Sigma_k^{-1} U_k^T` (= `K_k Sigma_k K_k^T`) to `Y_k >= U_k Sigma_k^{-1} U_k^T`,
//! which by the Schur complement is the LMI
//!
//! ```text
//! [ Y_k    U_k     ]
//! [ U_k^T  Sigma_k ]  >= 0        (PSD, size m + n).
//! ```
//!
//! The covariance dynamics become linear,
//! `Sigma_{k+1} = A Sigma_k A^T + B U_k A^T + A U_k^T B^T + B Y_k B^T + W`, and the covariance
//! part is the SDP
//!
//! ```text
//! minimise   sum_{k=0}^{N-1} tr(Q Sigma_k) + tr(R Y_k)
//! over       Sigma_1..Sigma_N (symmetric), U_0..U_{N-1} (m x n), Y_0..Y_{N-1} (symmetric)
//! subject to the linear dynamics above, the N LMIs, and
//!            Sigma_N = sigma_n  (equal)   or   sigma_n - Sigma_N >= 0  (bound).
//! ```
//!
//! Liu, Rapakoulias and Tsiotras show that with `R > 0` the relaxation is lossless (under their
//! assumptions, notably `A` invertible for the equality terminal): at the optimum
//! `Y_k = U_k Sigma_k^{-1} U_k^T`, so `K_k = U_k Sigma_k^{-1}` is optimal for the original
//! problem and the closed-loop recursion reproduces the SDP's `Sigma_k`. Every solve reports the
//! measured gap ([`CovSteerSolution::lossless_gap`]) rather than assuming it.
//!
//! # Numerics
//!
//! Both parts are solved with clarabel, at tolerances of 1e-10 on the duality gap and the
//! residuals (falling back to clarabel's defaults, 1e-8, when those stall): the mean QP with a
//! zero cone, the SDP with `PSDTriangleConeT` cones (a symmetric `M` enters as its upper triangle column by
//! column, off-diagonal entries scaled by sqrt 2). Symmetric matrix variables are stored as
//! their unscaled upper triangle in the same order. An infeasible or failed solve is reported in
//! [`CovSteerSolution::status`], never as an error or a panic; only invalid input is an `Err`.
//! The cross-check against an independent cvxpy formulation lives in `analysis/reference/` and
//! `tests/covsteer.rs`.
//!
//! # Problem files
//!
//! TOML with exactly these keys (matrices as arrays of rows, vectors as arrays):
//!
//! ```toml
//! A = [[1.0, 0.1], [0.0, 1.0]]        # n x n
//! B = [[0.005], [0.1]]                # n x m
//! D = [[0.0], [0.05]]                 # n x p, W = D D^T
//! sigma0 = [[1.0, 0.0], [0.0, 0.5]]   # n x n, symmetric positive definite
//! sigma_n = [[0.05, 0.0], [0.0, 0.05]]
//! mu0 = [1.0, 0.0]                    # length n
//! mu_n = [0.0, 0.0]
//! Q = [[1.0, 0.0], [0.0, 0.0]]        # n x n, symmetric positive semidefinite
//! R = [[1.0]]                         # m x m, symmetric positive definite
//! horizon = 20                        # N >= 1
//! terminal = "equal"                  # or "bound"
//! ```

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::fmt::Write as _;

/// Why a covariance-steering problem was rejected: the configuration loader's one error type.
/// Solve failures are not errors: they are a status in [`CovSteerSolution`].
pub use crate::config::ConfigError as CovSteerError;
use crate::config::{ConfigFile, FieldError, Source};

/// The terminal covariance condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Terminal {
    /// `Sigma_N = sigma_n`.
    Equal,
    /// `Sigma_N <= sigma_n` (Loewner order: `sigma_n - Sigma_N` positive semidefinite).
    Bound,
}

impl Terminal {
    pub fn name(self) -> &'static str {
        match self {
            Self::Equal => "equal",
            Self::Bound => "bound",
        }
    }
}

/// A covariance-steering problem; see the module docs for the math. Field names follow the
/// problem file's keys (`a` is `A`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct CovSteerProblem {
    /// State matrix, n x n.
    pub a: DMatrix<f64>,
    /// Input matrix, n x m.
    pub b: DMatrix<f64>,
    /// Noise matrix, n x p; `W = D D^T`.
    pub d: DMatrix<f64>,
    /// Initial covariance, n x n, symmetric positive definite.
    pub sigma0: DMatrix<f64>,
    /// Terminal covariance target (equal) or bound, n x n, symmetric positive definite.
    pub sigma_n: DMatrix<f64>,
    /// Initial mean, length n.
    pub mu0: DVector<f64>,
    /// Terminal mean (an equality), length n.
    pub mu_n: DVector<f64>,
    /// State cost weight, n x n, symmetric positive semidefinite.
    pub q: DMatrix<f64>,
    /// Input cost weight, m x m, symmetric positive definite.
    pub r: DMatrix<f64>,
    /// Number of steps N (controls u_0..u_{N-1}), at least 1.
    pub horizon: usize,
    pub terminal: Terminal,
}

/// The file form of [`CovSteerProblem`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProblem {
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    b: Vec<Vec<f64>>,
    #[serde(rename = "D")]
    d: Vec<Vec<f64>>,
    sigma0: Vec<Vec<f64>>,
    sigma_n: Vec<Vec<f64>>,
    mu0: Vec<f64>,
    mu_n: Vec<f64>,
    #[serde(rename = "Q")]
    q: Vec<Vec<f64>>,
    #[serde(rename = "R")]
    r: Vec<Vec<f64>>,
    horizon: usize,
    terminal: Terminal,
}

impl ConfigFile for CovSteerProblem {
    type Raw = RawProblem;

    fn validate(raw: RawProblem, _source: &Source) -> Result<Self, FieldError> {
        let problem = Self {
            a: matrix_from_rows("A", &raw.a)?,
            b: matrix_from_rows("B", &raw.b)?,
            d: matrix_from_rows("D", &raw.d)?,
            sigma0: matrix_from_rows("sigma0", &raw.sigma0)?,
            sigma_n: matrix_from_rows("sigma_n", &raw.sigma_n)?,
            mu0: DVector::from_vec(raw.mu0),
            mu_n: DVector::from_vec(raw.mu_n),
            q: matrix_from_rows("Q", &raw.q)?,
            r: matrix_from_rows("R", &raw.r)?,
            horizon: raw.horizon,
            terminal: raw.terminal,
        };
        problem.check()?;
        Ok(problem)
    }
}

impl CovSteerProblem {
    /// State dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }

    /// Input dimension m.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }

    /// Process noise covariance `W = D D^T`.
    pub fn w(&self) -> DMatrix<f64> {
        &self.d * self.d.transpose()
    }

    /// Reads and validates a problem file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, CovSteerError> {
        crate::config::read(path)
    }

    /// Parses and validates problem text (format in the module docs); `source_name` names it in
    /// errors. Unknown keys are rejected; every error is one line and names the key.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self, CovSteerError> {
        crate::config::parse_named(text, source_name)
    }

    /// Checks dimensions and definiteness: `A` square (n >= 1), `B` n x m (m >= 1), `D` n x p
    /// (p >= 1), `mu0`, `mu_n` of length n, `sigma0`, `sigma_n` n x n symmetric positive
    /// definite, `Q` n x n symmetric positive semidefinite, `R` m x m symmetric positive
    /// definite, `horizon` >= 1, every entry finite. Symmetry is checked to a relative 1e-9;
    /// definiteness on the eigenvalues of the symmetric part (positive definite: the smallest
    /// eigenvalue exceeds 1e-12 times the largest; semidefinite: it is above -1e-12 times it).
    pub fn validate(&self) -> Result<(), CovSteerError> {
        self.check().map_err(|e| e.in_file(""))
    }

    fn check(&self) -> Result<(), FieldError> {
        let invalid =
            |field: &str, value: String, allowed: String| FieldError::new(field, value, allowed);
        let n = self.a.nrows();
        if n == 0 || self.a.ncols() != n {
            return Err(invalid(
                "A",
                shape(&self.a),
                "must be a square n x n matrix with n >= 1 (n is the state dimension)".into(),
            ));
        }
        let mats: [(&str, &DMatrix<f64>); 7] = [
            ("A", &self.a),
            ("B", &self.b),
            ("D", &self.d),
            ("sigma0", &self.sigma0),
            ("sigma_n", &self.sigma_n),
            ("Q", &self.q),
            ("R", &self.r),
        ];
        for (field, m) in mats {
            if let Some(x) = m.iter().find(|x| !x.is_finite()) {
                return Err(invalid(
                    field,
                    format_matrix(m),
                    format!("every entry must be a finite number (found {x})"),
                ));
            }
        }
        for (field, v) in [("mu0", &self.mu0), ("mu_n", &self.mu_n)] {
            if v.len() != n {
                return Err(invalid(
                    field,
                    format_vector(v),
                    format!(
                        "must have n = {n} entries (the state dimension, from A), not {}",
                        v.len()
                    ),
                ));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(invalid(
                    field,
                    format_vector(v),
                    format!("every entry must be a finite number (found {x})"),
                ));
            }
        }
        if self.b.nrows() != n || self.b.ncols() == 0 {
            return Err(invalid(
                "B",
                shape(&self.b),
                format!(
                    "must be n x m with n = {n} rows (the state dimension, from A) and m >= 1 columns"
                ),
            ));
        }
        let m = self.b.ncols();
        if self.d.nrows() != n || self.d.ncols() == 0 {
            return Err(invalid(
                "D",
                shape(&self.d),
                format!(
                    "must be n x p with n = {n} rows (the state dimension, from A) and p >= 1 columns (use a zero column for no noise)"
                ),
            ));
        }
        let square = |field: &str, mat: &DMatrix<f64>, size: usize, what: &str| {
            if mat.nrows() != size || mat.ncols() != size {
                Err(invalid(
                    field,
                    shape(mat),
                    format!("must be {size} x {size} ({what})"),
                ))
            } else {
                Ok(())
            }
        };
        let definite = |field: &str, mat: &DMatrix<f64>, strict: bool| {
            let kind = if strict {
                "positive definite"
            } else {
                "positive semidefinite"
            };
            let scale = mat.amax().max(1.0);
            let asym = (mat - mat.transpose()).amax();
            if asym > 1e-9 * scale {
                return Err(invalid(
                    field,
                    format_matrix(mat),
                    format!(
                        "must be symmetric {kind} (it is not symmetric: |M - M^T| reaches {asym:.4e})"
                    ),
                ));
            }
            let eig = symmetric_part(mat).symmetric_eigenvalues();
            let (lo, hi) = (eig.min(), eig.amax());
            let ok = if strict {
                lo > 1e-12 * hi && hi > 0.0
            } else {
                lo >= -1e-12 * hi.max(1.0)
            };
            if ok {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format_matrix(mat),
                    format!("must be symmetric {kind} (its smallest eigenvalue is {lo:.4e})"),
                ))
            }
        };
        square("sigma0", &self.sigma0, n, "n x n, n from A")?;
        definite("sigma0", &self.sigma0, true)?;
        square("sigma_n", &self.sigma_n, n, "n x n, n from A")?;
        definite("sigma_n", &self.sigma_n, true)?;
        square("Q", &self.q, n, "n x n, n from A")?;
        definite("Q", &self.q, false)?;
        square("R", &self.r, m, "m x m, m the number of columns of B")?;
        definite("R", &self.r, true)?;
        if self.horizon == 0 {
            return Err(invalid(
                "horizon",
                "0".into(),
                "must be at least 1 (the number of control steps N)".into(),
            ));
        }
        Ok(())
    }
}

fn matrix_from_rows(key: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, FieldError> {
    let err = |message: String| FieldError::message(key, message);
    let Some(first) = rows.first() else {
        return Err(err(
            "empty: a matrix is a non-empty array of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]".into(),
        ));
    };
    let cols = first.len();
    if cols == 0 {
        return Err(err(
            "row 1 is empty: rows must have at least one entry".into()
        ));
    }
    if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
        return Err(err(format!(
            "row {} has {} entries but row 1 has {cols}: a matrix is an array of rows of equal length",
            i + 1,
            row.len()
        )));
    }
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    Ok(DMatrix::from_row_slice(rows.len(), cols, &flat))
}

fn shape(m: &DMatrix<f64>) -> String {
    format!("a {}x{} matrix", m.nrows(), m.ncols())
}

fn format_vector(v: &DVector<f64>) -> String {
    let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", items.join(", "))
}

fn format_matrix(m: &DMatrix<f64>) -> String {
    let mut s = String::from("[");
    for i in 0..m.nrows() {
        if i > 0 {
            s.push_str(", ");
        }
        let row: Vec<String> = m.row(i).iter().map(|x| x.to_string()).collect();
        let _ = write!(s, "[{}]", row.join(", "));
    }
    s.push(']');
    s
}

fn symmetric_part(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// The optimal policy and the resulting mean and covariance trajectories.
///
/// When a part is not solved (`status_mean` or `status_covariance` other than `Solved` or
/// `AlmostSolved`), its outputs are empty and its cost is NaN (`null` in JSON).
#[derive(Debug, Clone)]
pub struct CovSteerSolution {
    /// The overall clarabel status: `Solved` when both parts are; otherwise the first of the
    /// covariance and mean statuses that is neither `Solved` nor `AlmostSolved`; otherwise
    /// `AlmostSolved`.
    pub status: String,
    /// clarabel's status for the mean QP.
    pub status_mean: String,
    /// clarabel's status for the covariance SDP.
    pub status_covariance: String,
    /// `cost_mean + cost_covariance`.
    pub cost: f64,
    /// `sum_{k<N} mu_k^T Q mu_k + v_k^T R v_k`.
    pub cost_mean: f64,
    /// `sum_{k<N} tr(Q Sigma_k) + tr(R Y_k)` at the SDP optimum.
    pub cost_covariance: f64,
    /// `K_0..K_{N-1}` (m x n), `K_k = U_k Sigma_k^{-1}`.
    pub gains: Vec<DMatrix<f64>>,
    /// `v_0..v_{N-1}`.
    pub feedforward: Vec<DVector<f64>>,
    /// `mu_0..mu_N`, propagated from `mu0` with the feedforward.
    pub means: Vec<DVector<f64>>,
    /// `Sigma_0..Sigma_N` as the SDP returned them.
    pub covariances: Vec<DMatrix<f64>>,
    /// `U_0..U_{N-1}` (m x n): `E[(u_k - v_k)(x_k - mu_k)^T] = K_k Sigma_k`.
    pub cross_covariances: Vec<DMatrix<f64>>,
    /// `Y_0..Y_{N-1}` (m x m): the covariance of the feedback input, `K_k Sigma_k K_k^T` when
    /// the relaxation is tight.
    pub input_covariances: Vec<DMatrix<f64>>,
    /// `max_k ||Y_k - U_k Sigma_k^{-1} U_k^T||_2 / max(max_k ||Y_k||_2, 1e-12)` (spectral norms):
    /// how far the optimum is from lossless. NaN when the SDP was not solved.
    pub lossless_gap: f64,
}

impl CovSteerSolution {
    /// Whether both parts were solved (to full or reduced accuracy).
    pub fn is_solved(&self) -> bool {
        is_ok_status(&self.status)
    }

    /// The solution as JSON: `status`, `status_mean`, `status_covariance`, `cost`,
    /// `cost_mean`, `cost_covariance`, `lossless_gap`, `gains` (matrices as arrays of rows),
    /// `feedforward`, `means` and `covariances`. NaN costs are `null`.
    pub fn to_json(&self) -> serde_json::Value {
        let mats = |v: &[DMatrix<f64>]| -> Vec<Vec<Vec<f64>>> { v.iter().map(rows).collect() };
        let vecs = |v: &[DVector<f64>]| -> Vec<Vec<f64>> {
            v.iter().map(|x| x.iter().copied().collect()).collect()
        };
        serde_json::json!({
            "status": self.status,
            "status_mean": self.status_mean,
            "status_covariance": self.status_covariance,
            "cost": self.cost,
            "cost_mean": self.cost_mean,
            "cost_covariance": self.cost_covariance,
            "lossless_gap": self.lossless_gap,
            "gains": mats(&self.gains),
            "feedforward": vecs(&self.feedforward),
            "means": vecs(&self.means),
            "covariances": mats(&self.covariances),
        })
    }
}

impl CovSteerSolution {
    /// [`Self::to_json`] as text for people and diffs: the keys in a fixed order (statuses and
    /// costs first), one per line, and every matrix or vector of a trajectory on a line of its
    /// own.
    pub fn to_json_string(&self) -> String {
        let doc = self.to_json();
        let keys = [
            "status",
            "status_mean",
            "status_covariance",
            "cost",
            "cost_mean",
            "cost_covariance",
            "lossless_gap",
            "gains",
            "feedforward",
            "means",
            "covariances",
        ];
        let mut s = String::from("{\n");
        for (i, key) in keys.iter().enumerate() {
            let value = &doc[*key];
            let _ = write!(s, "  \"{key}\": ");
            match value.as_array() {
                Some(items) if !items.is_empty() => {
                    s.push_str("[\n");
                    for (j, item) in items.iter().enumerate() {
                        let sep = if j + 1 < items.len() { "," } else { "" };
                        let _ = writeln!(s, "    {item}{sep}");
                    }
                    s.push_str("  ]");
                }
                _ => s.push_str(&value.to_string()),
            }
            s.push_str(if i + 1 < keys.len() { ",\n" } else { "\n" });
        }
        s.push('}');
        s
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn is_ok_status(s: &str) -> bool {
    s == "Solved" || s == "AlmostSolved"
}

/// Solves the mean QP and the covariance SDP. Invalid input is an `Err`; an infeasible or
/// failed solve is `Ok` with the clarabel status in [`CovSteerSolution::status`].
pub fn solve(problem: &CovSteerProblem) -> Result<CovSteerSolution, CovSteerError> {
    problem.validate()?;
    let mean = solve_mean(problem);
    let cov = solve_covariance(problem);
    let (sm, sc) = (mean.status.to_string(), cov.status.to_string());
    let status = if sm == "Solved" && sc == "Solved" {
        "Solved".to_string()
    } else if !is_ok_status(&sc) {
        sc.clone()
    } else if !is_ok_status(&sm) {
        sm.clone()
    } else {
        "AlmostSolved".to_string()
    };
    Ok(CovSteerSolution {
        status,
        status_mean: sm,
        status_covariance: sc,
        cost: mean.cost + cov.cost,
        cost_mean: mean.cost,
        cost_covariance: cov.cost,
        gains: cov.gains,
        feedforward: mean.feedforward,
        means: mean.means,
        covariances: cov.covariances,
        cross_covariances: cov.cross,
        input_covariances: cov.inputs,
        lossless_gap: cov.lossless_gap,
    })
}

/// Re-propagates the mean and covariance in closed loop under `u_k = K_k (x_k - mu_k) + v_k`:
/// `mu_{k+1} = A mu_k + B v_k`, `Sigma_{k+1} = (A + B K_k) Sigma_k (A + B K_k)^T + W`, from
/// `mu0` and `sigma0`, for as many steps as there are gains. Returns `mu_0..mu_N` and
/// `Sigma_0..Sigma_N`.
///
/// # Panics
/// If `gains` and `feedforward` differ in length or their shapes do not fit the problem.
pub fn propagate(
    problem: &CovSteerProblem,
    gains: &[DMatrix<f64>],
    feedforward: &[DVector<f64>],
) -> (Vec<DVector<f64>>, Vec<DMatrix<f64>>) {
    assert_eq!(
        gains.len(),
        feedforward.len(),
        "one feedforward term per gain"
    );
    let w = problem.w();
    let mut mu = problem.mu0.clone();
    let mut sigma = symmetric_part(&problem.sigma0);
    let mut means = vec![mu.clone()];
    let mut covs = vec![sigma.clone()];
    for (k, v) in gains.iter().zip(feedforward) {
        mu = &problem.a * &mu + &problem.b * v;
        let acl = &problem.a + &problem.b * k;
        sigma = symmetric_part(&(&acl * &sigma * acl.transpose() + &w));
        means.push(mu.clone());
        covs.push(sigma.clone());
    }
    (means, covs)
}

/// Solves `min 1/2 x^T P x + q^T x` s.t. `b - A x` in `cones` with clarabel, first at tight
/// tolerances (1e-10 on the gap and feasibility: the gains `K_k = U_k Sigma_k^{-1}` amplify the
/// SDP's residuals, and 1e-8 left closed-loop covariances off by 1e-5 relative on a badly
/// conditioned problem), and, when that does not end `Solved` or with an infeasibility
/// certificate, again at clarabel's defaults (1e-8). Returns the status and `x`.
fn solve_conic(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> (SolverStatus, Vec<f64>) {
    let run = |settings: DefaultSettings<f64>| match DefaultSolver::new(p, q, a, b, cones, settings)
    {
        Ok(mut solver) => {
            solver.solve();
            (solver.solution.status, solver.solution.x.clone())
        }
        Err(_) => (SolverStatus::NumericalError, Vec::new()),
    };
    let defaults = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let tight = DefaultSettings {
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        ..defaults.clone()
    };
    let first = run(tight);
    if matches!(
        first.0,
        SolverStatus::Solved | SolverStatus::PrimalInfeasible | SolverStatus::DualInfeasible
    ) {
        return first;
    }
    let second = run(defaults);
    if second.0 == SolverStatus::Solved || first.0 != SolverStatus::AlmostSolved {
        second
    } else {
        first
    }
}

struct MeanPart {
    status: SolverStatus,
    cost: f64,
    feedforward: Vec<DVector<f64>>,
    means: Vec<DVector<f64>>,
}

/// The mean QP over `z = (mu_1..mu_N, v_0..v_{N-1})`: minimise
/// `sum_{k=1}^{N-1} mu_k^T Q mu_k + sum_k v_k^T R v_k` (plus the constant `mu0^T Q mu0`)
/// subject to `mu_{k+1} = A mu_k + B v_k` and `mu_N = mu_n`.
fn solve_mean(p: &CovSteerProblem) -> MeanPart {
    let (n, m, nh) = (p.n(), p.m(), p.horizon);
    let q = symmetric_part(&p.q);
    let r = symmetric_part(&p.r);
    let mu = |k: usize, i: usize| (k - 1) * n + i;
    let v = |k: usize, j: usize| nh * n + k * m + j;
    let nz = nh * (n + m);
    // P: upper triangle of blockdiag(2Q, ..., 2Q, 0, 2R, ..., 2R).
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for k in 1..nh {
        for j in 0..n {
            for i in 0..=j {
                if q[(i, j)] != 0.0 {
                    pi.push(mu(k, i));
                    pj.push(mu(k, j));
                    pv.push(2.0 * q[(i, j)]);
                }
            }
        }
    }
    for k in 0..nh {
        for j in 0..m {
            for i in 0..=j {
                if r[(i, j)] != 0.0 {
                    pi.push(v(k, i));
                    pj.push(v(k, j));
                    pv.push(2.0 * r[(i, j)]);
                }
            }
        }
    }
    let pmat = CscMatrix::new_from_triplets(nz, nz, pi, pj, pv);
    let mut rows = Rows::default();
    let a_mu0 = &p.a * &p.mu0;
    for k in 0..nh {
        for i in 0..n {
            rows.add(mu(k + 1, i), 1.0);
            for j in 0..n {
                if k > 0 {
                    rows.add(mu(k, j), -p.a[(i, j)]);
                }
            }
            for j in 0..m {
                rows.add(v(k, j), -p.b[(i, j)]);
            }
            rows.finish(if k == 0 { a_mu0[i] } else { 0.0 });
        }
    }
    for i in 0..n {
        rows.add(mu(nh, i), 1.0);
        rows.finish(p.mu_n[i]);
    }
    let nrows = rows.b.len();
    let amat = rows.matrix(nz);
    let cones = [SupportedConeT::ZeroConeT(nrows)];
    let qvec = vec![0.0; nz];
    let failed = |status| MeanPart {
        status,
        cost: f64::NAN,
        feedforward: Vec::new(),
        means: Vec::new(),
    };
    let (status, x) = solve_conic(&pmat, &qvec, &amat, &rows.b, &cones);
    if !is_ok_status(&status.to_string()) {
        return failed(status);
    }
    let feedforward: Vec<DVector<f64>> = (0..nh)
        .map(|k| DVector::from_fn(m, |j, _| x[v(k, j)]))
        .collect();
    let mut means = vec![p.mu0.clone()];
    for vk in &feedforward {
        let next = &p.a * means.last().expect("non-empty") + &p.b * vk;
        means.push(next);
    }
    let cost = (0..nh)
        .map(|k| {
            (means[k].transpose() * &q * &means[k])[0]
                + (feedforward[k].transpose() * &r * &feedforward[k])[0]
        })
        .sum();
    MeanPart {
        status,
        cost,
        feedforward,
        means,
    }
}

struct CovPart {
    status: SolverStatus,
    cost: f64,
    gains: Vec<DMatrix<f64>>,
    covariances: Vec<DMatrix<f64>>,
    cross: Vec<DMatrix<f64>>,
    inputs: Vec<DMatrix<f64>>,
    lossless_gap: f64,
}

/// Where the SDP's variables sit in clarabel's `x`: `Sigma_1..Sigma_N` (upper triangles, column
/// by column, unscaled), then `U_0..U_{N-1}` (column-major), then `Y_0..Y_{N-1}` (upper
/// triangles).
struct Layout {
    n: usize,
    m: usize,
    horizon: usize,
}

/// Position of entry (i, j) of a symmetric matrix in its upper-triangle, column-by-column
/// vector (clarabel's PSD triangle order; the diagonal (j, j) is at j(j+3)/2).
#[doc(hidden)]
pub fn tri(i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    j * (j + 1) / 2 + i
}

fn triangular(n: usize) -> usize {
    n * (n + 1) / 2
}

impl Layout {
    /// `Sigma_k(i, j)` for k >= 1 (`Sigma_0` is data).
    fn sigma(&self, k: usize, i: usize, j: usize) -> usize {
        debug_assert!(k >= 1 && k <= self.horizon);
        (k - 1) * triangular(self.n) + tri(i, j)
    }
    fn u(&self, k: usize, r: usize, c: usize) -> usize {
        self.horizon * triangular(self.n) + k * self.m * self.n + c * self.m + r
    }
    fn y(&self, k: usize, r: usize, s: usize) -> usize {
        self.horizon * (triangular(self.n) + self.m * self.n) + k * triangular(self.m) + tri(r, s)
    }
    fn len(&self) -> usize {
        self.horizon * (triangular(self.n) + self.m * self.n + triangular(self.m))
    }
}

/// Constraint rows `A x + s = b` collected as triplets.
#[derive(Default)]
struct Rows {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Rows {
    fn add(&mut self, var: usize, coeff: f64) {
        if coeff != 0.0 {
            self.i.push(self.b.len());
            self.j.push(var);
            self.v.push(coeff);
        }
    }
    fn finish(&mut self, rhs: f64) {
        self.b.push(rhs);
    }
    fn matrix(&self, ncols: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(
            self.b.len(),
            ncols,
            self.i.clone(),
            self.j.clone(),
            self.v.clone(),
        )
    }
}

fn solve_covariance(p: &CovSteerProblem) -> CovPart {
    let (n, m, nh) = (p.n(), p.m(), p.horizon);
    let lay = Layout { n, m, horizon: nh };
    let a = &p.a;
    let b = &p.b;
    let w = symmetric_part(&p.w());
    let sigma0 = symmetric_part(&p.sigma0);
    let sigma_n = symmetric_part(&p.sigma_n);
    let q = symmetric_part(&p.q);
    let r = symmetric_part(&p.r);
    let sqrt2 = std::f64::consts::SQRT_2;
    let nv = lay.len();

    let mut rows = Rows::default();
    // Dynamics, one row per upper-triangle entry (i, j):
    // Sigma_{k+1} - A Sigma_k A^T - B U_k A^T - A U_k^T B^T - B Y_k B^T = W.
    for k in 0..nh {
        for j in 0..n {
            for i in 0..=j {
                rows.add(lay.sigma(k + 1, i, j), 1.0);
                let mut rhs = w[(i, j)];
                for pp in 0..n {
                    for qq in 0..n {
                        let c = a[(i, pp)] * a[(j, qq)];
                        if k == 0 {
                            rhs += c * sigma0[(pp, qq)];
                        } else {
                            rows.add(lay.sigma(k, pp, qq), -c);
                        }
                    }
                }
                for rr in 0..m {
                    for pp in 0..n {
                        let c = b[(i, rr)] * a[(j, pp)] + a[(i, pp)] * b[(j, rr)];
                        rows.add(lay.u(k, rr, pp), -c);
                    }
                }
                for rr in 0..m {
                    for ss in 0..m {
                        rows.add(lay.y(k, rr, ss), -b[(i, rr)] * b[(j, ss)]);
                    }
                }
                rows.finish(rhs);
            }
        }
    }
    if p.terminal == Terminal::Equal {
        for j in 0..n {
            for i in 0..=j {
                rows.add(lay.sigma(nh, i, j), 1.0);
                rows.finish(sigma_n[(i, j)]);
            }
        }
    }
    let nzero = rows.b.len();
    // LMIs: s = svec([[Y_k, U_k], [U_k^T, Sigma_k]]) in the PSD cone of size m + n.
    let size = m + n;
    for k in 0..nh {
        for c in 0..size {
            for rr in 0..=c {
                let sc = if rr == c { 1.0 } else { sqrt2 };
                let mut rhs = 0.0;
                if c < m {
                    rows.add(lay.y(k, rr, c), -sc);
                } else if rr < m {
                    rows.add(lay.u(k, rr, c - m), -sc);
                } else if k == 0 {
                    rhs = sc * sigma0[(rr - m, c - m)];
                } else {
                    rows.add(lay.sigma(k, rr - m, c - m), -sc);
                }
                rows.finish(rhs);
            }
        }
    }
    // Terminal bound: s = svec(sigma_n - Sigma_N) in the PSD cone of size n.
    if p.terminal == Terminal::Bound {
        for c in 0..n {
            for rr in 0..=c {
                let sc = if rr == c { 1.0 } else { sqrt2 };
                rows.add(lay.sigma(nh, rr, c), sc);
                rows.finish(sc * sigma_n[(rr, c)]);
            }
        }
    }
    let mut cones = vec![SupportedConeT::ZeroConeT(nzero)];
    cones.extend((0..nh).map(|_| SupportedConeT::PSDTriangleConeT(size)));
    if p.terminal == Terminal::Bound {
        cones.push(SupportedConeT::PSDTriangleConeT(n));
    }
    // Linear cost: tr(Q Sigma_k) for k = 1..N-1 and tr(R Y_k) for k = 0..N-1.
    let mut cost = vec![0.0; nv];
    let sym_weight = |mat: &DMatrix<f64>, i: usize, j: usize| {
        if i == j {
            mat[(i, i)]
        } else {
            mat[(i, j)] + mat[(j, i)]
        }
    };
    for k in 1..nh {
        for j in 0..n {
            for i in 0..=j {
                cost[lay.sigma(k, i, j)] = sym_weight(&q, i, j);
            }
        }
    }
    for k in 0..nh {
        for j in 0..m {
            for i in 0..=j {
                cost[lay.y(k, i, j)] = sym_weight(&r, i, j);
            }
        }
    }
    let amat = rows.matrix(nv);
    let pmat = CscMatrix::zeros((nv, nv));
    let failed = |status| CovPart {
        status,
        cost: f64::NAN,
        gains: Vec::new(),
        covariances: Vec::new(),
        cross: Vec::new(),
        inputs: Vec::new(),
        lossless_gap: f64::NAN,
    };
    let (status, x) = solve_conic(&pmat, &cost, &amat, &rows.b, &cones);
    if !is_ok_status(&status.to_string()) {
        return failed(status);
    }
    let mut covariances = vec![sigma0];
    for k in 1..=nh {
        covariances.push(DMatrix::from_fn(n, n, |i, j| x[lay.sigma(k, i, j)]));
    }
    let cross: Vec<DMatrix<f64>> = (0..nh)
        .map(|k| DMatrix::from_fn(m, n, |rr, c| x[lay.u(k, rr, c)]))
        .collect();
    let inputs: Vec<DMatrix<f64>> = (0..nh)
        .map(|k| DMatrix::from_fn(m, m, |rr, s| x[lay.y(k, rr, s)]))
        .collect();
    let gains: Vec<DMatrix<f64>> = (0..nh)
        .map(|k| right_divide(&cross[k], &covariances[k]))
        .collect();
    let mut gap: f64 = 0.0;
    let mut ymax: f64 = 0.0;
    for k in 0..nh {
        let resid = symmetric_part(&(&inputs[k] - &gains[k] * cross[k].transpose()));
        gap = gap.max(spectral_norm_sym(&resid));
        ymax = ymax.max(spectral_norm_sym(&inputs[k]));
    }
    let cost = (0..nh)
        .map(|k| (&q * &covariances[k]).trace() + (&r * &inputs[k]).trace())
        .sum();
    CovPart {
        status,
        cost,
        gains,
        covariances,
        cross,
        inputs,
        lossless_gap: gap / ymax.max(1e-12),
    }
}

/// `U Sigma^{-1}` for a symmetric positive semidefinite `Sigma`: by Cholesky, or the
/// pseudo-inverse when `Sigma` is singular.
fn right_divide(u: &DMatrix<f64>, sigma: &DMatrix<f64>) -> DMatrix<f64> {
    let s = symmetric_part(sigma);
    match s.clone().cholesky() {
        Some(ch) => ch.solve(&u.transpose()).transpose(),
        None => {
            let eps = 1e-12 * s.amax().max(f64::MIN_POSITIVE);
            match s.pseudo_inverse(eps) {
                Ok(inv) => u * inv,
                Err(_) => DMatrix::from_element(u.nrows(), u.ncols(), f64::NAN),
            }
        }
    }
}

fn spectral_norm_sym(m: &DMatrix<f64>) -> f64 {
    m.symmetric_eigenvalues().amax()
}

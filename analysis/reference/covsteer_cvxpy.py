#!/usr/bin/env python3
"""Reference solutions of the feedback covariance-steering SDP, solved with cvxpy.

This is an independent formulation of the problem that `src/steering/covsteer.rs` solves
(`beliefsteer covsteer PROBLEM.toml`); `tests/covsteer.rs` reads the JSON this script writes and
checks the Rust solver against it.

Problem (Okamoto, Goldshtein and Tsiotras 2018; the lossless relaxation of Liu, Rapakoulias and
Tsiotras 2022): x_{k+1} = A x_k + B u_k + D w_k, w_k ~ N(0, I), W = D D^T, x_0 ~ N(mu0, sigma0),
u_k = K_k (x_k - mu_k) + v_k for k = 0..N-1,

    minimise  sum_{k<N} mu_k^T Q mu_k + v_k^T R v_k           (mean part, a QP)
            + sum_{k<N} tr(Q Sigma_k) + tr(R Y_k)             (covariance part, an SDP)
    s.t.      mu_{k+1} = A mu_k + B v_k,  mu_N = mu_n,
              Sigma_{k+1} = A Sigma_k A^T + B U_k A^T + A U_k^T B^T + B Y_k B^T + W,
              [[Y_k, U_k], [U_k^T, Sigma_k]] >= 0,  Sigma_0 = sigma0,
              Sigma_N = sigma_n ("equal")  or  sigma_n - Sigma_N >= 0 ("bound").

The formulation here differs from the Rust one on purpose: each LMI block M_k is one cvxpy PSD
variable of size m + n whose blocks *are* Y_k, U_k and Sigma_k (the Rust code keeps Sigma_k, U_k,
Y_k as separate variables and writes the LMI as an affine map into clarabel's PSD triangle
cone), the mean part is a cvxpy QP rather than a zero-cone QP in clarabel, and the costs are
evaluated from the returned matrices. Each problem is solved with cvxpy's CLARABEL at tightened
tolerances (1e-10), and again with SCS (a first-order method, eps 1e-9) as a second, unrelated
algorithm; both costs are recorded, CLARABEL's is the reference. Where the tight tolerances
stall (cvxpy raises SolverError) CLARABEL is rerun at its defaults (1e-8) and the record says
`clarabel_tight_tolerances: false`.

Problems:
  * the shipped examples, experiments/covsteer/*.toml (read with tomllib);
  * a closed-form case: n = m = 1, N = 1, equality terminal, where Sigma_1 = (a + b K)^2 s0 + w
    = sn gives the optimal Y = (sqrt(sn - w) - |a| sqrt(s0))^2 / b^2 and v = (mu_n - a mu0) / b,
    so cost = q s0 + r Y + q mu0^2 + r v^2 exactly (recorded as `closed_form_cost`);
  * 24 random problems (numpy default_rng(20240611)): n in {2, 3, 4}, m in {1, 2}, p in {1, 2},
    N in 3..12, both terminals; A random with spectral radius in [0.8, 1.2], sigma_n = W plus a
    random SPD matrix so that equality targets are usually reachable (a random problem that cvxpy
    reports infeasible is kept, with its status, and the Rust test checks that it is not
    reported solved);
  * two problems that are infeasible by construction: B = 0 with an equality target below the
    open-loop covariance, and a bound sigma_n smaller than W in one direction.

Published example: none is included. The numerical examples of Okamoto et al. (2018) and of Liu
et al. (2022) carry chance constraints or time-varying data, and their reported figures (plots of
trajectories and ellipses; no optimal cost to several digits that we could quote exactly) cannot
be reconstructed exactly from memory, so rather than invent "published" numbers we rely on the
closed-form case above for an exact check.

Run (from the repository root):
    python3 -m venv /tmp/cvxvenv && /tmp/cvxvenv/bin/pip install cvxpy numpy
    /tmp/cvxvenv/bin/python analysis/reference/covsteer_cvxpy.py
It writes analysis/reference/covsteer_reference.json (recorded with cvxpy 1.9.3, Clarabel,
SCS, numpy as listed in the file's `versions`).
"""

import json
import math
import pathlib
import sys
import tomllib

import cvxpy as cp
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "analysis" / "reference" / "covsteer_reference.json"
EXAMPLES = sorted((ROOT / "experiments" / "covsteer").glob("*.toml"))

CLARABEL_OPTS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, max_iter=500)
# Where the tight tolerances stall (cvxpy raises SolverError), clarabel's defaults (1e-8).
CLARABEL_FALLBACK_OPTS = dict(max_iter=500)
SCS_OPTS = dict(eps_abs=1e-9, eps_rel=1e-9, max_iters=200_000)


def solve_problem(prob, solver, opts, fallback=None):
    """Solves `prob`; returns the options that worked, or "failed" (status "solver_error")."""
    for o in [opts] + ([fallback] if fallback is not None else []):
        try:
            prob.solve(solver=solver, **o)
            return o
        except cp.error.SolverError:
            continue
    return "failed"


def solve_mean(p, solver, opts, fallback=None):
    A, B, Q, R = (np.array(p[k]) for k in ("A", "B", "Q", "R"))
    n, m, N = A.shape[0], B.shape[1], p["horizon"]
    mu = cp.Variable((N + 1, n))
    v = cp.Variable((N, m))
    cons = [mu[0] == np.array(p["mu0"]), mu[N] == np.array(p["mu_n"])]
    cons += [mu[k + 1] == A @ mu[k] + B @ v[k] for k in range(N)]
    Qs, Rs = (Q + Q.T) / 2, (R + R.T) / 2
    obj = sum(cp.quad_form(mu[k], Qs) + cp.quad_form(v[k], Rs) for k in range(N))
    prob = cp.Problem(cp.Minimize(obj), cons)
    used = solve_problem(prob, solver, opts, fallback)
    if used == "failed":
        return "solver_error", None, used
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return prob.status, None, used
    mv, vv = mu.value, v.value
    cost = sum(mv[k] @ Qs @ mv[k] + vv[k] @ Rs @ vv[k] for k in range(N))
    return prob.status, float(cost), used


def solve_cov(p, solver, opts, fallback=None):
    A, B, D, Q, R = (np.array(p[k]) for k in ("A", "B", "D", "Q", "R"))
    S0, Sn = np.array(p["sigma0"]), np.array(p["sigma_n"])
    n, m, N = A.shape[0], B.shape[1], p["horizon"]
    W = D @ D.T
    M = [cp.Variable((m + n, m + n), PSD=True) for _ in range(N)]
    Y = [Mk[:m, :m] for Mk in M]
    U = [Mk[:m, m:] for Mk in M]
    Sig = [Mk[m:, m:] for Mk in M]
    SN = cp.Variable((n, n), symmetric=True)
    cons = [Sig[0] == S0]
    for k in range(N):
        nxt = SN if k == N - 1 else Sig[k + 1]
        cons.append(
            nxt == A @ Sig[k] @ A.T + B @ U[k] @ A.T + A @ U[k].T @ B.T + B @ Y[k] @ B.T + W
        )
    if p["terminal"] == "equal":
        cons.append(SN == Sn)
    else:
        cons.append(Sn - SN >> 0)
    obj = sum(cp.trace(Q @ Sig[k]) + cp.trace(R @ Y[k]) for k in range(N))
    prob = cp.Problem(cp.Minimize(obj), cons)
    used = solve_problem(prob, solver, opts, fallback)
    if used == "failed":
        return "solver_error", None, None, None, used
    if prob.status not in ("optimal", "optimal_inaccurate"):
        return prob.status, None, None, None, used
    Ys = [y.value for y in Y]
    Ss = [s.value for s in Sig]
    cost = sum(np.trace(Q @ Ss[k]) + np.trace(R @ Ys[k]) for k in range(N))
    # The lossless gap, as the Rust side defines it.
    gap = max(
        np.abs(np.linalg.eigvalsh(Ys[k] - U[k].value @ np.linalg.solve(Ss[k], U[k].value.T))).max()
        for k in range(N)
    )
    ymax = max(np.abs(np.linalg.eigvalsh(Ys[k])).max() for k in range(N))
    return prob.status, float(cost), SN.value.tolist(), float(gap / max(ymax, 1e-12)), used


def solve_all(p):
    out = {}
    ms, mc, mo = solve_mean(p, cp.CLARABEL, CLARABEL_OPTS, CLARABEL_FALLBACK_OPTS)
    cs, cc, sn, gap, co = solve_cov(p, cp.CLARABEL, CLARABEL_OPTS, CLARABEL_FALLBACK_OPTS)
    feasible = mc is not None and cc is not None
    out["status_mean"], out["status_covariance"] = ms, cs
    out["clarabel_tight_tolerances"] = mo is CLARABEL_OPTS and co is CLARABEL_OPTS
    out["feasible"] = feasible
    out["cost_mean"], out["cost_covariance"] = mc, cc
    out["cost"] = mc + cc if feasible else None
    out["terminal_covariance"] = sn
    out["lossless_gap"] = gap
    if feasible:
        _, smc, _ = solve_mean(p, cp.SCS, SCS_OPTS)
        _, scc, _, _, _ = solve_cov(p, cp.SCS, SCS_OPTS)
        out["scs_cost"] = smc + scc if smc is not None and scc is not None else None
    return out


def rand_spd(rng, n, lo, hi):
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return q @ np.diag(rng.uniform(lo, hi, n)) @ q.T


def random_problem(rng, i):
    n = int(rng.choice([2, 3, 4]))
    m = int(rng.choice([1, 2]))
    p_ = int(rng.choice([1, 2]))
    N = int(rng.integers(3, 13))
    A = rng.standard_normal((n, n))
    A *= rng.uniform(0.8, 1.2) / max(abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    D = 0.2 * rng.standard_normal((n, p_))
    W = D @ D.T
    Qh = rng.standard_normal((n, n))
    return dict(
        A=A.tolist(),
        B=B.tolist(),
        D=D.tolist(),
        sigma0=rand_spd(rng, n, 0.5, 3.0).tolist(),
        sigma_n=(W + rand_spd(rng, n, 0.05, 0.5)).tolist(),
        mu0=rng.standard_normal(n).tolist(),
        mu_n=rng.standard_normal(n).tolist(),
        Q=(0.5 * Qh @ Qh.T / n if i % 3 else np.zeros((n, n))).tolist(),
        R=rand_spd(rng, m, 0.2, 2.0).tolist(),
        horizon=N,
        terminal="equal" if i % 2 == 0 else "bound",
    )


def closed_form_problem():
    a, b, d, s0, sn, q, r, mu0, mun = 1.2, 0.5, 0.3, 2.0, 0.5, 0.7, 1.5, 1.0, -0.5
    w = d * d
    y = (math.sqrt(sn - w) - abs(a) * math.sqrt(s0)) ** 2 / b**2
    v = (mun - a * mu0) / b
    cost = q * s0 + r * y + q * mu0**2 + r * v**2
    p = dict(
        A=[[a]], B=[[b]], D=[[d]], sigma0=[[s0]], sigma_n=[[sn]], mu0=[mu0], mu_n=[mun],
        Q=[[q]], R=[[r]], horizon=1, terminal="equal",
    )
    return p, cost


def infeasible_problems():
    # B = 0: Sigma_N = A^N sigma0 A^N^T + ... is fixed and larger than the target.
    b0 = dict(
        A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.0]], D=[[0.0], [0.05]],
        sigma0=[[1.0, 0.0], [0.0, 0.5]], sigma_n=[[0.05, 0.0], [0.0, 0.05]],
        mu0=[0.0, 0.0], mu_n=[0.0, 0.0], Q=[[1.0, 0.0], [0.0, 0.0]], R=[[1.0]],
        horizon=10, terminal="equal",
    )
    # Sigma_N >= W always; a bound below W in the noise direction cannot be met.
    small = dict(
        A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.005], [0.1]], D=[[0.0], [0.5]],
        sigma0=[[1.0, 0.0], [0.0, 0.5]], sigma_n=[[0.5, 0.0], [0.0, 0.1]],
        mu0=[0.0, 0.0], mu_n=[1.0, 0.0], Q=[[1.0, 0.0], [0.0, 0.0]], R=[[1.0]],
        horizon=10, terminal="bound",
    )
    return [("infeasible_b_zero", b0), ("infeasible_bound_below_noise", small)]


def main():
    cases = []
    for path in EXAMPLES:
        with open(path, "rb") as f:
            p = tomllib.load(f)
        cases.append((f"example:{path.stem}", f"experiments/covsteer/{path.name}", p, None))
    p, cf = closed_form_problem()
    cases.append(("closed_form_scalar", "closed form (see docstring)", p, cf))
    rng = np.random.default_rng(20240611)
    for i in range(24):
        cases.append((f"random_{i:02}", "numpy default_rng(20240611)", random_problem(rng, i), None))
    for name, p in infeasible_problems():
        cases.append((name, "infeasible by construction", p, None))

    records = []
    for name, origin, p, cf in cases:
        res = solve_all(p)
        rec = dict(name=name, origin=origin, problem=p, **res)
        if cf is not None:
            rec["closed_form_cost"] = cf
        records.append(rec)
        scs = res.get("scs_cost")
        rel = (
            abs(scs - res["cost"]) / max(abs(res["cost"]), 1e-12)
            if res["feasible"] and scs is not None
            else float("nan")
        )
        print(
            f"{name:32} {res['status_mean']:>10} {res['status_covariance']:>10} "
            f"cost={res['cost']} scs_rel_diff={rel:.2e} lossless_gap={res['lossless_gap']}",
            file=sys.stderr,
        )
    import clarabel
    import scs

    doc = dict(
        description=(
            "Reference solutions of the covariance-steering SDP (see covsteer_cvxpy.py). "
            "cost = cost_mean + cost_covariance; terminal_covariance is Sigma_N."
        ),
        versions=dict(
            python=sys.version.split()[0], cvxpy=cp.__version__, numpy=np.__version__,
            clarabel=clarabel.__version__, scs=scs.__version__,
        ),
        clarabel_options=CLARABEL_OPTS,
        clarabel_fallback_options=CLARABEL_FALLBACK_OPTS,
        scs_options=SCS_OPTS,
    )
    # Readable and diffable: the header indented, then one problem record per line.
    head = json.dumps(doc, indent=1)[:-2]
    body = ",\n  ".join(json.dumps(r) for r in records)
    OUT.write_text(f'{head},\n "problems": [\n  {body}\n ]\n}}\n')
    print(f"wrote {OUT.relative_to(ROOT)} ({len(records)} problems)", file=sys.stderr)


if __name__ == "__main__":
    main()

"""What form of mode could tell the CEI driver's types apart? A study outside the engine.

Reads two CSVs of identification episodes (`cargo run --release -p beliefsteer --example identification_csv`:
a training seed and a held-out seed) and measures, per scenario and type of the driver:

1. How much of the driver's *true* applied acceleration over its first 4 s a memoryless
   response explains: a per-type least-squares fit on features of the state the ego sees (the
   gap and its lateral overlap in the merge, the arrival-time gap and distances at the
   crossing, the relative speed, the ego's mean acceleration over the driver's 2 s memory).
   This is the shipped form's reach (a response to the current state), with more features.
2. The recall after 1 s and 3 s of a classifier that carries a *held acceleration* as a latent
   (the driver holds its input between replans): per type, a Kalman filter on the observed
   speeds with state (v, a), a' = rho a + b . x + w, fitted to the training seed's true
   accelerations, the type chosen by the likelihood of the observed speeds (no forgetting).

Usage: python study.py TRAIN.csv HELD_OUT.csv   (needs numpy and polars)
"""
import sys

import numpy as np
import polars as pl

DT = 0.1
R = 0.1**2  # the sensor's speed variance


def load(path):
    df = pl.read_csv(path, infer_schema_length=None)
    return {
        k: {c: q[c].to_numpy() for c in q.columns if c != "scenario"}
        for k, q in df.group_by(["scenario", "type", "trial"], maintain_order=True)
    }


def features(q, sc, t):
    es, ev, ed, edd = q["es"], q["ev"], q["ed"], q["edd"]
    hs, hv = q["hs"], q["hv"]  # what the ego observes
    gap = es[t] - hs[t]
    a_ego = (ev[t] - ev[max(t - 20, 0)]) / (DT * max(min(t, 20), 1))
    row = [1.0, hv[t] - hv[0]]
    if sc == "merge":
        lat = 1 / (1 + np.exp(-(ed[t] + 0.6 * edd[t] - q["g0"][0]) / 0.3))
        for s in (3, 8, 20):
            row += [np.tanh(gap / s), lat * np.tanh(gap / s), lat * np.exp(-((gap / s) ** 2))]
        row += [lat, ev[t] - hv[t], a_ego, (ev[t] - hv[t]) * np.exp(-((gap / 8) ** 2))]
    else:
        g0, g1, g2, g3 = (q[k][0] for k in ("g0", "g1", "g2", "g3"))
        te = (g0 - es[t]) / np.sqrt(ev[t] ** 2 + 1)
        th = (g2 - hs[t]) / np.sqrt(hv[t] ** 2 + 1)
        both = float(es[t] < g1) * float(hs[t] < g3)
        for s in (0.5, 1.5, 4):
            row += [both * np.tanh((th - te) / s), both * np.exp(-(((th - te) / s) ** 2))]
        row += [both * np.exp(-max(te, 0) / 2), both * np.exp(-max(th, 0) / 2),
                float(es[t] < g1), float(hs[t] < g3), a_ego * both]
    return row


def design(data, sc, ty):
    """The regression rows (features, true acceleration) of type `ty`'s first 4 s."""
    X, y = [], []
    for (s, t_, _), q in data.items():
        if s == sc and t_ == ty:
            for t in range(min(40, len(q["acc"]))):
                X.append(features(q, sc, t))
                y.append(q["acc"][t])
    return np.array(X), np.array(y)


def memoryless(train, test, sc):
    out = []
    for ty in range(3):
        b = np.linalg.lstsq(*design(train, sc, ty), rcond=None)[0]
        X, y = design(test, sc, ty)
        out.append((y.std(), np.std(y - X @ b)))
    return out


def held_acceleration(train, test, sc, T):
    pars = []
    for ty in range(3):
        X, y, a0 = [], [], []
        for (s, t_, _), q in train.items():
            if s == sc and t_ == ty:
                a = q["acc"]
                a0.append(a[0])
                for t in range(min(len(a) - 1, 40)):
                    X.append([a[t]] + features(q, sc, t))
                    y.append(a[t + 1])
        X, y = np.array(X), np.array(y)
        b = np.linalg.lstsq(X, y, rcond=None)[0]
        pars.append((b, np.std(y - X @ b), np.mean(a0), np.std(a0)))
    conf = np.zeros((3, 3))
    for (s, ty, _), q in test.items():
        if s != sc:
            continue
        z = q["hv"]
        n = min(T, len(z) - 1)
        feats = [np.asarray(features(q, sc, t)) for t in range(n)]
        ll = []
        for b, sq, m0, s0 in pars:
            x, P, total = np.array([z[0], m0]), np.diag([R, s0**2]), 0.0
            A = np.array([[1, DT], [0, b[0]]])
            for t in range(n):
                x = A @ x + np.array([0.0, np.dot(feats[t], b[1:])])
                P = A @ P @ A.T + np.diag([1e-6, sq**2])
                S = P[0, 0] + R
                e = z[t + 1] - x[0]
                total += -0.5 * e * e / S - 0.5 * np.log(2 * np.pi * S)
                K = P[:, 0] / S
                x, P = x + K * e, P - np.outer(K, P[0, :])
            ll.append(total)
        conf[ty, int(np.argmax(ll))] += 1
    return np.diag(conf) / conf.sum(1)


def main():
    train, test = load(sys.argv[1]), load(sys.argv[2])
    names = ["aggressive", "neutral", "cooperative"]
    print("| scenario | type | sd of the true acceleration | residual sd, memoryless fit | "
          "held-acceleration recall at 1 s | at 3 s |")
    print("|---|---|---:|---:|---:|---:|")
    for sc in ("merge", "intersection"):
        m = memoryless(train, test, sc)
        r1 = held_acceleration(train, test, sc, 10)
        r3 = held_acceleration(train, test, sc, 30)
        for ty in range(3):
            print(f"| {sc} | {names[ty]} | {m[ty][0]:.2f} | {m[ty][1]:.2f} | "
                  f"{100 * r1[ty]:.0f}% | {100 * r3[ty]:.0f}% |")


if __name__ == "__main__":
    main()

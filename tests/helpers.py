"""Shared helpers for tests: hand-made canonical logs and the real logs of ../shared/real."""

from pathlib import Path

import numpy as np
import pytest

HEADER = "seq,t,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot"
SHARED_REAL = Path(__file__).resolve().parents[1].parent / "shared" / "real"


def row(seq, k, Ts=0.005, bump=0.0):
    """A valid data line for counter ``seq`` at sample index ``k``; signals are functions of k."""
    t = k * Ts
    return (f"{seq},{t:.6f},{np.sin(0.1 * k) + bump:.6f},{np.cos(0.1 * k):.6f},{0.01 * k:.6f},"
            f"{0.02 * k:.6f},{np.sin(0.05 * k):.6f},{0.001 * k:.6f}")


def make_log(path, lines, *, Ts="0.005", experiment="balance", extra_meta=(), header=HEADER, encoding="utf-8"):
    """Write a canonical log (metadata, header, ``lines``) to ``path``; returns the path."""
    meta = []
    if Ts is not None:
        meta.append(f"# Ts: {Ts}")
    if experiment is not None:
        meta.append(f"# experiment: {experiment}")
    meta += [f"# {k}: {v}" for k, v in extra_meta]
    text = "\n".join(meta + [header] + list(lines)) + "\n"
    Path(path).write_bytes(text.encode(encoding))
    return Path(path)


def real_log(name):
    """A real log of ../shared/real, or skip the test when it is not there."""
    p = SHARED_REAL / name
    if not p.exists():
        pytest.skip(f"{p} not present (real logs live in ../shared/real)")
    return p


def changed_document(doc, path, value):
    """A deep copy of the JSON document ``doc`` with the key at ``path`` (a sequence of keys and
    indices) set to ``value``, or removed when ``value`` is ``KeyError``."""
    import json

    d = json.loads(json.dumps(doc))
    node = d
    for part in path[:-1]:
        node = node[part]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


def dare_gain_tolerance(A, B, Q, R, solutions, *, safety=10.0):
    """Relative tolerance on an LQR gain ``K`` of ``DARE(A, B, Q, R)`` from the solutions' own errors.

    Two correct solvers agree on ``K`` only as well as each solution ``P`` is accurate.  The
    error of ``P`` is estimated by one Newton step: with its residual ``Res(P)`` and
    ``Ac = A - B K(P)``, the correction solves ``dP = Ac' dP Ac + Res(P)``, and the gain's is
    ``dK = (R + B'PB)^-1 B' dP Ac``.  The tolerance is ``safety`` times the largest relative
    ``|dK|`` of the solutions compared: large where the problem is ill-conditioned (a slow
    closed-loop mode makes the Stein equation nearly singular), tiny where it is not.  A fixed
    ``rtol`` is a test on the last bits of round-off (issue 22: it passed on one BLAS kernel and
    failed on another).
    """
    from scipy import linalg

    from sysid.lti.riccati import riccati_residual

    A, B, Q, R = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, Q, R))
    Q, R = 0.5 * (Q + Q.T), 0.5 * (R + R.T)
    worst = 0.0
    for P in solutions:
        P = 0.5 * (P + P.T)
        S = R + B.T @ P @ B
        K = np.linalg.solve(S, B.T @ P @ A)
        Ac = A - B @ K
        dP = linalg.solve_discrete_lyapunov(Ac.T, riccati_residual(A, B, Q, R, P))
        dK = np.linalg.solve(S, B.T @ dP @ Ac)
        worst = max(worst, float(np.abs(dK).max() / np.abs(K).max()))
    return max(safety * worst, 1e-12)


def kf_gain(A, C, Qw, Rv, P):
    """Current-estimate Kalman gain ``P C' (C P C' + Rv)^-1`` of an a-priori covariance ``P``."""
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + Rv)

r"""The discrete algebraic Riccati equation, posed and solved so that the answer does not hinge on round-off.

``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q`` with its stabilising solution ``P`` and gain
``K = (R + B'PB)^-1 B'PA`` (``A - BK`` stable): the LQR of eqs. (7)-(8) of the paper, and, on the
dual ``(A', C')``, the steady-state Kalman filter of eqs. (10)-(12).

Why more than one call to ``scipy.linalg.solve_discrete_are``: a balancing robot's models at
200 Hz have slow modes on both sides of ``|z| = 1`` (the pendulum's unstable pole at 1.04 and a
stable one at 0.97), so the symplectic pencil has eigenvalues close to each other across the unit
circle, and the ordered QZ reordering that the Schur method needs is ill-conditioned.  LAPACK's
reordering test then passes or fails on the last bits of round-off: on the same models the
Haswell and Zen kernels of OpenBLAS failed where Prescott and Sandybridge solved, with solutions
that agree to 1e-8 wherever one is found.  The solution itself is well conditioned; only that
solver's route to it is not.  So :func:`solve_dare`

1. poses the problem symmetric by construction (``Q``, ``R`` symmetrised, ``R`` checked positive
   definite) and scales the state by the exact power-of-two diagonal similarity of
   ``scipy.linalg.matrix_balance`` (no round-off: the solution is transformed back exactly);
2. tries the solvers of :data:`SOLVERS` in turn -- the Schur method of scipy, slycot's SG02AD
   through python-control's ``dare`` when slycot is installed, and the structured doubling
   algorithm (SDA; no reordering at all) -- until one gives a stabilising solution;
3. refines that solution by Newton's method on the Riccati equation (Hewer's iteration: a Stein
   equation per step, ``scipy.linalg.solve_discrete_lyapunov``), which converges quadratically
   to the unique stabilising solution from any stabilising gain, so every solver and every BLAS
   kernel ends on the same ``P`` to the problem's own conditioning;
4. checks the result -- finite, symmetric positive semi-definite, ``A - BK`` stable, the relative
   residual below :data:`RTOL` (1e-9; the first solver to reach it is taken, otherwise the most
   accurate one below :data:`RTOL_ACCEPT`, 1e-6) -- and says which solver solved it
   (:class:`DareSolution`).

When no solver gives a checked solution, :class:`~sysid.errors.NumericalError` names the modes
that make the problem ill posed (:func:`sysid.lti.modes.edge_modes`), not LAPACK's sentence.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import InputError, NumericalError
from .modes import edge_modes, describe_edge_modes

__all__ = ["DareSolution", "solve_dare", "riccati_residual", "SOLVERS", "RTOL", "RTOL_ACCEPT"]

RTOL = 1e-9  # relative residual that ends the search: the first solver to reach it is taken
RTOL_ACCEPT = 1e-6  # when none reaches RTOL, the most accurate solution below this is taken (and said)
SOLVERS = ("scipy-schur", "doubling", "slycot-sg02ad")


@dataclass(frozen=True)
class DareSolution:
    """A checked stabilising solution of the discrete Riccati equation.

    Attributes
    ----------
    P : ndarray (n, n)
        The stabilising solution (symmetric, positive semi-definite).
    K : ndarray (m, n)
        ``(R + B'PB)^-1 B'PA``.
    poles : ndarray
        Eigenvalues of ``A - BK``.
    solver : str
        The solver of :data:`SOLVERS` whose solution was refined and accepted.
    residual : float
        Relative residual ``||Res(P)||_F / (||Q||_F + ||P||_F + ||A'PA||_F)`` after refinement.
    refinement_steps : int
        Newton steps that lowered the residual.
    attempts : tuple of (str, str)
        Every solver tried, in order, and its outcome (``"solved"`` or why it was not taken).
    """

    P: np.ndarray
    K: np.ndarray
    poles: np.ndarray
    solver: str
    residual: float
    refinement_steps: int
    attempts: tuple

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.poles).max()) if self.poles.size else 0.0

    def to_dict(self) -> dict:
        """The solver's record (for controller.json's ``conditioning``)."""
        return {"solver": self.solver, "relative_residual": self.residual,
                "refinement_steps": self.refinement_steps, "closed_loop_max_pole_modulus": self.spectral_radius,
                "attempts": [{"solver": s, "outcome": o} for s, o in self.attempts]}


def riccati_residual(A, B, Q, R, P):
    """``A'PA - P - A'PB (R + B'PB)^-1 B'PA + Q`` (zero at a solution)."""
    BtPA = B.T @ P @ A
    return A.T @ P @ A - P - BtPA.T @ np.linalg.solve(R + B.T @ P @ B, BtPA) + Q


def _relative_residual(A, B, Q, R, P):
    res = riccati_residual(A, B, Q, R, P)
    scale = np.linalg.norm(Q) + np.linalg.norm(P) + np.linalg.norm(A.T @ P @ A)
    return float(np.linalg.norm(res) / scale) if scale > 0 else float(np.linalg.norm(res))


def _sym(M):
    return 0.5 * (M + M.T)


def _gain(A, B, R, P):
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def _scipy_schur(A, B, Q, R):
    return linalg.solve_discrete_are(A, B, Q, R)


def _slycot_sg02ad(A, B, Q, R):
    try:
        import slycot  # noqa: F401 - only whether it is there
    except ImportError:
        return None
    import control  # 0.3-0.5 s to import; only on this fallback

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        X, _, _ = control.dare(A, B, Q, R, method="slycot")
    return np.asarray(X, float)


def _doubling(A, B, Q, R, *, max_iter=100, tol=1e-14):
    """The structured doubling algorithm (Chu, Fan, Lin, Wang 2004) for the stabilising solution.

    ``A_0 = A``, ``G_0 = B R^-1 B'``, ``H_0 = Q``; ``W = I + G_k H_k``;
    ``A_{k+1} = A_k W^-1 A_k``, ``G_{k+1} = G_k + A_k W^-1 G_k A_k'``,
    ``H_{k+1} = H_k + A_k' H_k W^-1 A_k``; ``H_k`` converges quadratically to ``P`` when the
    pencil has no eigenvalue on the unit circle.  No eigenvalue reordering is involved.
    """
    n = A.shape[0]
    Ak, Gk, Hk = A.copy(), _sym(B @ np.linalg.solve(R, B.T)), Q.copy()
    eye = np.eye(n)
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        WiA = np.linalg.solve(W, Ak)
        WiG = np.linalg.solve(W, Gk)
        H_next = _sym(Hk + Ak.T @ Hk @ WiA)
        Gk = _sym(Gk + Ak @ WiG @ Ak.T)
        Ak = Ak @ WiA
        done = np.linalg.norm(H_next - Hk) <= tol * max(np.linalg.norm(H_next), 1e-300)
        Hk = H_next
        if not np.all(np.isfinite(Hk)):
            raise np.linalg.LinAlgError("the doubling iteration diverged")
        if done:
            return Hk
    raise np.linalg.LinAlgError(f"the doubling iteration did not converge in {max_iter} steps")


_SOLVER_FUNCS = {"scipy-schur": _scipy_schur, "slycot-sg02ad": _slycot_sg02ad, "doubling": _doubling}


def _refine(A, B, Q, R, P, *, max_steps=6):
    """Newton (Hewer) steps from ``P`` while they lower the relative residual."""
    res = _relative_residual(A, B, Q, R, P)
    steps = 0
    for _ in range(max_steps):
        K = _gain(A, B, R, P)
        Ak = A - B @ K
        if not np.abs(np.linalg.eigvals(Ak)).max() < 1:
            break
        P_next = _sym(linalg.solve_discrete_lyapunov(Ak.T, _sym(Q + K.T @ R @ K)))
        if not np.all(np.isfinite(P_next)):
            break
        r_next = _relative_residual(A, B, Q, R, P_next)
        if not r_next < res:
            break
        P, res, steps = P_next, r_next, steps + 1
        if res < 1e-15:
            break
    return P, res, steps


def _first_sentence(exc):
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text.split(". ")[0].rstrip(".")


def _check_problem(A, B, Q, R):
    A, B, Q, R = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, Q, R))
    n, m = A.shape[0], B.shape[1]
    shapes = {"A": (A.shape, (n, n)), "B": (B.shape, (n, m)), "Q": (Q.shape, (n, n)), "R": (R.shape, (m, m))}
    for name, (got, want) in shapes.items():
        if got != want:
            raise InputError(f"Riccati equation: {name} must have shape {want}, got {got}")
    for name, M in zip("ABQR", (A, B, Q, R)):
        if not np.all(np.isfinite(M)):
            raise InputError(f"Riccati equation: {name} holds NaN or Inf")
    for name, M in (("Q", Q), ("R", R)):
        asym = np.abs(M - M.T).max()
        if asym > 1e-8 * max(np.abs(M).max(), 1e-300):
            raise InputError(f"Riccati equation: {name} must be symmetric (largest asymmetry {asym:.3g})")
    Q, R = _sym(Q), _sym(R)
    if np.linalg.eigvalsh(Q).min() < -1e-10 * max(np.abs(Q).max(), 1e-300):
        raise InputError("Riccati equation: Q must be positive semi-definite")
    try:
        np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        raise InputError("Riccati equation: R must be positive definite") from None
    return A, B, Q, R


def solve_dare(A, B, Q, R, *, problem="the Riccati equation", Ts=None, rtol=RTOL,
               rtol_accept=RTOL_ACCEPT) -> DareSolution:
    """The stabilising solution of the discrete Riccati equation, checked (module docstring).

    Parameters
    ----------
    A, B : array_like
        ``(n, n)``, ``(n, m)``.
    Q, R : array_like
        ``(n, n)`` positive semi-definite and ``(m, m)`` positive definite weights (symmetric up
        to round-off; they are symmetrised).
    problem : str
        What is being solved, for messages (e.g. ``"LQR_phidot on the tilt model (u -> phi_dot)"``).
    Ts : float, optional
        Sampling period, s: mode frequencies in a failure's message are then in rad/s.
    rtol : float
        Relative residual (after refinement) that ends the search: the first solver of
        :data:`SOLVERS` to reach it is taken.
    rtol_accept : float
        When no solver reaches ``rtol``, the most accurate solution whose residual is below this
        is taken (its record says so: ``attempts``).

    Returns
    -------
    DareSolution

    Raises
    ------
    InputError
        Shapes, non-finite entries, asymmetric or indefinite weights.
    NumericalError
        No solver gives a checked stabilising solution; the message names the modes that make the
        problem ill posed (nearly uncontrollable from ``B`` or unseen by ``Q`` near ``|z| = 1``).
    """
    A, B, Q, R = _check_problem(A, B, Q, R)
    _check_posed(A, B, Q, problem, Ts)
    # exact power-of-two diagonal scaling: x = T xs, T = diag(s)
    _, (s, _) = linalg.matrix_balance(A, permute=False, separate=True)
    As, Bs, Qs = A * s / s[:, None], B / s[:, None], Q * s * s[:, None]
    attempts, best = [], None
    for name in SOLVERS:
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", linalg.LinAlgWarning)
                P0 = _SOLVER_FUNCS[name](As, Bs, Qs, R)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError, Warning) as exc:  # slycot's warnings are raised
            attempts.append((name, f"failed: {_first_sentence(exc)}"))
            continue
        if P0 is None:
            attempts.append((name, "not installed"))
            continue
        if not np.all(np.isfinite(P0)):
            attempts.append((name, "failed: non-finite solution"))
            continue
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", linalg.LinAlgWarning)
            P, res, steps = _refine(As, Bs, Qs, R, _sym(P0))
            K = _gain(As, Bs, R, P)
            poles = np.linalg.eigvals(As - Bs @ K)
        why = _rejection(P, poles, res, rtol_accept)
        if why:
            attempts.append((name, f"rejected: {why}"))
            continue
        if res <= rtol:
            attempts.append((name, "solved"))
            best = (name, P, K, poles, res, steps)
            break
        attempts.append((name, f"solved with relative residual {res:.3g} (above {rtol:.0e}: the next solver is tried)"))
        if best is None or res < best[4]:
            best = (name, P, K, poles, res, steps)
    if best is not None:
        name, P, K, poles, res, steps = best
        P_orig = _sym(P / s / s[:, None])  # T^-T P T^-1
        return DareSolution(P_orig, K / s, poles, name, res, steps, tuple(attempts))
    tried = "; ".join(f"{n}: {o}" for n, o in attempts)
    modes = edge_modes(A, B, Q, Ts=Ts)
    raise NumericalError(f"{problem}: no stabilising solution of the Riccati equation could be found and checked "
                         f"({tried}). {describe_edge_modes(modes)}",
                         problem=problem, details={"attempts": [list(a) for a in attempts],
                                                   "modes": [m.to_dict() for m in modes]})


LOST = 1e-12  # a relative PBH measure below this is a mode lost to round-off (exactly uncontrollable / unseen)


def _check_posed(A, B, Q, problem, Ts):
    """No stabilising solution exists when a mode on or outside the unit circle is uncontrollable, or a
    mode on it is unseen by ``Q``; a solver may still return one whose closed-loop pole sits a
    round-off inside the circle (it did on one BLAS kernel).  Such modes are refused before solving."""
    lost = [m for m in edge_modes(A, B, Q, Ts=Ts)
            if (m.modulus >= 1 - 1e-9 and m.controllability < LOST)
            or (abs(m.modulus - 1) < 1e-9 and m.observability < LOST)]
    if lost:
        raise NumericalError(f"{problem}: the Riccati equation has no stabilising solution: "
                             f"{describe_edge_modes(lost)}", problem=problem,
                             details={"attempts": [], "modes": [m.to_dict() for m in lost]})


def _rejection(P, poles, res, rtol):
    if not np.all(np.isfinite(P)):
        return "non-finite solution"
    rho = float(np.abs(poles).max()) if poles.size else 0.0
    if not rho < 1:
        return f"not stabilising (largest closed-loop pole modulus {rho:.6g})"
    if not res <= rtol:
        return f"relative residual {res:.3g} above {rtol:.0e}"
    lo = np.linalg.eigvalsh(P).min()
    if lo < -1e-8 * max(np.abs(P).max(), 1e-300):
        return f"not positive semi-definite (smallest eigenvalue {lo:.3g})"
    return ""

r"""Prediction-error estimation of first-order process models ``K e^{-delay p}/(T p + 1)``.

The model is output error with white noise, so the prediction error is
``eps = y - sum_i K_i x_i`` with ``x_i = (Bt_i/F_i) u_i`` the unit-gain ZOH
response (:func:`~sysid.models.process.first_order_zoh`), ``F_i = 1 - a_i q^-1``,
``a_i = exp(-Ts/T_i)``.  With ``s_i = u_i / F_i`` (one first-order recursion,
``scipy.signal.lfilter``) the response is a weighted sum of shifted copies,
``x_i(k) = sum_j Bt_i[j] s_i(k - j)`` (one or two taps after the delay), and

.. math::
   \frac{\partial x_i}{\partial a_i}(k) = \sum_j \frac{\partial Bt_i[j]}{\partial a_i} s_i(k-j)
   + Bt_i[j]\, r_i(k-j), \qquad r_i = \frac{q^{-1}}{F_i} s_i .

All segments are filtered in one pass over the stacked data; with ``initial="zero"``
the state carried from one segment into the next is removed exactly (it is
``a^{k+1}`` times the state at the segment boundary), with ``initial="estimate"`` it
lies in the span of the estimated initial-state response and is projected out anyway.

Nuisance parameters, per segment, eliminated by variable projection:

- ``initial="estimate"``: each segment's first ``d + 2`` samples (``d`` the largest
  whole-sample delay) are only used as past inputs, and the unknown pre-sample state
  of each input's filter adds a term ``c_i a_i^t``;
- ``offsets="estimate"``: constant offsets ``y0`` and ``u0_i``, i.e.
  ``y - y0 = sum_i K_i G_i (u_i - u0_i)``.  The response to an input offset is
  ``K_i`` times the unit-gain step response ``z_i`` of its channel from the segment
  start; with estimated initial states it lies in the span of ``1`` and ``a_i^t``, so
  one constant per segment holds all offsets, with ``initial="zero"`` the ``z_i`` are
  further columns.  They are estimated jointly with the model, not as sample means.

The gains are linear parameters too: for given time constants the gains and the
nuisance coefficients are a linear least-squares problem, solved through per-segment
orthogonal bases (two-pass Gram-Schmidt over all segments at once), so the search
(Levenberg-Marquardt, :func:`~sysid.estimate.engine.levenberg_marquardt`) runs on
``log T`` only, with Kaufman's variable-projection Jacobian
``-P (K_i dx_i/dlog T_i + sum c dm/dlog T_i)``.  The covariance of ``[K, log T]``
is ``lambda (J' J)^-1`` with ``J`` the Jacobian of the prediction errors with respect to
``[K_1, log T_1, ...]``, nuisance parameters projected out, as for the other estimators;
``lambda`` counts the nuisance parameters as degrees of freedom.

The delay is fixed, or chosen on a grid of whole samples (the same delay for every
input): a screening pass computes, for a log-spaced grid of common time constants, the
exact least-squares loss of every candidate delay at once (all candidates are shifts of
the same filtered input), the best few delays are refined by the search on a common set
of samples, and the one with the smallest loss is refitted on its own samples, as a
fixed-delay fit at that delay would be.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy import signal

from ..errors import DataError, InputError, OptionError, check_choice
from ..metrics import fit_percent
from ..models.process import ProcessModel, first_order_zoh_derivative
from .engine import Evaluation, covariance, levenberg_marquardt
from .polyfit import check_data
from .spec import PEMOptions
from .threads import single_blas_thread

__all__ = ["ProcessResult", "process_model"]

_OFFSETS = ("none", "estimate")
_N_REFINE = 3  # candidate delays refined by the search after the screening
_T_GRID = (1 / 5, 400.0, 16)  # screening grid of time constants: Ts/5 .. 400 Ts, 16 log-spaced points
_T_BOUNDS = (1 / 50, 1e4)  # the search keeps T within [Ts/50, 1e4 Ts]: the ZOH model is meaningless outside
_RANK_TOL = 1e-10  # a nuisance column whose part outside the previous ones is below this (relative) is dropped
_MISO_SPREAD = 0.02  # log T offsets between inputs at the start (equal T would merge their initial states)


def _whole(delay, Ts):
    return int(np.floor(delay / Ts + 1e-9))


def _decay(t, log_a):
    """``a^t`` (``t >= 0``), exactly 0 where it is below 1e-300 (numpy's exp is slow there)."""
    x = np.asarray(t, float) * log_a
    return np.exp(x, out=np.zeros_like(x), where=x > -690.0)


def _lincomb(c, rows):
    """``sum_q c[q] rows[q]`` (numpy's vector-matrix product is slow for a handful of rows)."""
    out = c[0] * rows[0]
    for q in range(1, len(c)):
        out += c[q] * rows[q]
    return out


class _Stack:
    """The segments stacked into one array, with the bookkeeping of per-segment work.

    Segment ``j`` occupies ``pad`` zeros and then its ``n_j`` samples of the stacked
    inputs; the fitted samples are its local samples ``start .. n_j - 1``.  Signals are
    rows (the last axis runs over samples).
    """

    def __init__(self, segments, *, start, pad, zero_state, step_columns):
        # every segment is longer than start (check_data): no segment is empty
        n = np.array([len(y) for y, _ in segments])
        self.nseg, self.nu = len(segments), segments[0][1].shape[1]
        self.start, self.zero_state = start, zero_state
        base = pad + np.r_[0, np.cumsum(n + pad)[:-1]]
        n_pad = int(np.sum(n + pad))
        local = np.full(n_pad, -1)
        U = np.zeros((self.nu, n_pad))
        for j, (_, Uj) in enumerate(segments):
            U[:, base[j] : base[j] + n[j]] = Uj.T
            local[base[j] : base[j] + n[j]] = np.arange(n[j])
        self.U = U
        # what each input's filter runs on: the input, and with step_columns the segment
        # indicator (its response is that of the input's offset)
        inside = (local >= 0).astype(float)
        self.V = [np.vstack((U[i], inside)) if step_columns else U[i : i + 1] for i in range(self.nu)]
        if zero_state:
            self.prev = base - 1  # the last pad sample before each segment: the carried state
            self.seg_all = np.repeat(np.arange(self.nseg), n + pad)
            self.local = np.maximum(local, 0).astype(float)  # pads: overwritten with 0 anyway
            self.pads = local < 0
        m = n - start
        self.counts = m
        self.seg = np.repeat(np.arange(self.nseg), m)
        self.starts = np.r_[0, np.cumsum(m)[:-1]]
        k = np.concatenate([np.arange(start, nj) for nj in n])
        self.pos = base[self.seg] + k  # stacked position of each fitted sample
        self.t = (k - start).astype(float)
        self.y = np.concatenate([y[start:] for y, _ in segments])
        self.n_fit = len(self.y)
        self._shift = {}

    def at(self, j):
        """Stacked positions ``j`` samples before every fitted sample."""
        if j not in self._shift:
            self._shift[j] = self.pos - j
        return self._shift[j]

    def segsum(self, A):
        """Sums over each segment's fitted samples: (..., n_fit) -> (..., nseg)."""
        return np.add.reduceat(A, self.starts, axis=-1)

    def expand(self, G):
        """Per-segment values (..., nseg) -> per fitted sample (..., n_fit)."""
        return np.repeat(G, self.counts, axis=-1) if self.nseg > 1 else np.broadcast_to(G, G.shape[:-1] + (self.n_fit,))

    def filtered(self, V, a, b=(1.0,)):
        """``b(q^-1) / (1 - a q^-1)`` applied to the rows of ``V`` (stacked), every segment from rest.

        ``b`` is ``(1,)`` for ``s = V/F`` or ``(0, 1)`` for ``r = q^-1 s/F``.  With
        ``zero_state`` the state carried from one segment into the next (through its pad,
        where the input is zero) is removed: it is ``a^(k+1)`` times the state at the last
        pad sample.  Otherwise it is left in (the initial-state estimate takes it).
        """
        out = signal.lfilter(list(b), [1.0, -a], V, axis=-1)
        if self.zero_state:
            out -= _decay(self.local + 1.0, np.log(a)) * out[:, self.prev][:, self.seg_all]
            out[:, self.pads] = 0.0
        return out


class _Projector:
    """Orthogonal projection onto the complement of per-segment column spaces.

    ``cols`` are rows over the fitted samples; segment by segment they are
    orthonormalised by classical Gram-Schmidt with reorthogonalisation, all segments at
    once.  A column (of a segment) that the previous ones already span is dropped.
    """

    def __init__(self, stack, cols):
        self.stack = stack
        self.p = p = len(cols)
        self.rank = 0
        if not p:
            return
        Q = np.array(cols, dtype=float)
        R = np.zeros((stack.nseg, p, p))
        for j in range(p):
            v = Q[j]
            n0 = np.sqrt(stack.segsum(v * v))
            for _ in range(2):
                if j:
                    r = stack.segsum(Q[:j] * v)  # (j, nseg)
                    R[:, :j, j] += r.T
                    v -= np.sum(Q[:j] * stack.expand(r), axis=0) if j > 1 else Q[0] * stack.expand(r[0])
            nr = np.sqrt(stack.segsum(v * v))
            ok = nr > _RANK_TOL * n0
            R[:, j, j] = np.where(ok, nr, 1.0)
            v *= stack.expand(np.where(ok, 1.0 / np.where(ok, nr, 1.0), 0.0))
            self.rank += int(ok.sum())
        self.Q, self.R = Q, R

    def coef(self, A):
        """Per segment, the coordinates of the rows of ``A`` (m, n_fit) in the basis: (p, m, nseg)."""
        return np.array([self.stack.segsum(q * A) for q in self.Q])

    def apply(self, A):
        """``A`` (m, n_fit) minus its projection on the columns, segment by segment."""
        if not self.p:
            return A
        G = self.coef(A)
        out = A.copy()
        for q in range(self.p):
            out -= self.Q[q] * self.stack.expand(G[q])
        return out

    def solve(self, v):
        """Least-squares coefficients (nseg, p) of the columns for ``v`` (dropped columns: 0)."""
        g = self.coef(v[None, :])[:, 0, :].T  # (nseg, p)
        return np.linalg.solve(self.R, g[:, :, None])[:, :, 0]


def _orth(X):
    """Orthonormal rows spanning the rows of ``X`` (m, n) and the triangular factor (two-pass Gram-Schmidt)."""
    m = X.shape[0]
    Q = X.copy()
    R = np.zeros((m, m))
    for j in range(m):
        for _ in range(2):
            if j:
                r = Q[:j] @ Q[j]
                R[:j, j] += r
                Q[j] -= _lincomb(r, Q[:j])
        nr = float(np.sqrt(Q[j] @ Q[j]))
        n0 = float(np.sqrt(X[j] @ X[j]))
        if nr > 1e-12 * n0 and nr > 0:
            R[j, j] = nr
            Q[j] /= nr
        else:
            R[j, j] = 1.0
            R[j, j + 1 :] = 0.0
            Q[j] = 0.0
    return Q, R


class _Problem:
    """Residuals and Jacobians of the first-order model on one stack for fixed delays."""

    def __init__(self, stack, Ts, delays, *, initial, offsets):
        self.stack, self.Ts, self.delays = stack, Ts, tuple(delays)
        self.initial, self.offsets = initial, offsets
        self.nu = len(delays)
        self._cache = None

    def _values(self, logT):
        """Everything that does not need derivatives, for the last ``log T`` asked (cached)."""
        key = logT.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        st, nu, Ts = self.stack, self.nu, self.Ts
        T = np.exp(logT)
        X = np.empty((nu, st.n_fit))
        Z = np.empty((nu, st.n_fit)) if st.V[0].shape[0] == 2 else None
        filt = []
        for i in range(nu):
            Bt, dB, a = first_order_zoh_derivative(T[i], self.delays[i], Ts)
            S = st.filtered(st.V[i], a)
            taps = range(_whole(self.delays[i], Ts) + 1, len(Bt))
            x = sum(Bt[j] * S[:, st.at(j)] for j in taps)
            X[i] = x[0]
            if Z is not None:
                Z[i] = x[1]
            filt.append((Bt, dB, a, S, taps))
        cols = []
        E = [_decay(st.t, -Ts / T[i]) for i in range(nu)] if self.initial == "estimate" else []
        cols += E
        if self.offsets == "estimate":
            cols.append(np.ones(st.n_fit))
            if Z is not None:  # initial="zero": the input offsets' step responses
                cols += list(Z)
        proj = _Projector(st, cols)
        A = proj.apply(np.vstack((st.y, X)))
        yt, Xt = A[0], A[1:]
        Qx, Rx = _orth(Xt)
        K = np.linalg.solve(Rx, Qx @ yt) if nu else np.zeros(0)
        eps = yt - _lincomb(Qx @ yt, Qx)
        vals = dict(T=T, X=X, Z=Z, E=E, filt=filt, proj=proj, Xt=Xt, Qx=Qx, K=K, eps=eps)
        self._cache = (key, vals)
        return vals

    def evaluate(self, logT, *, jacobian=True, full=False):
        """Profiled residuals (gains and nuisance parameters at their least-squares values).

        Returns the :class:`Evaluation`, with the Jacobian with respect to ``log T`` if
        ``jacobian``; with ``full=True`` a tuple ``(Evaluation with the Jacobian with respect
        to [K_1, log T_1, ...], K, c)``, ``c`` (nseg, p) the nuisance coefficients.
        """
        logT = np.asarray(logT, float)
        v = self._values(logT)
        proj = v["proj"]
        if not (jacobian or full):
            return Evaluation(v["eps"], None, proj.rank)
        st, nu, Ts, T, K = self.stack, self.nu, self.Ts, v["T"], v["K"]
        W = np.empty((nu, st.n_fit))
        dZ = []
        for i, (Bt, dB, a, S, taps) in enumerate(v["filt"]):
            R = st.filtered(S, a, (0.0, 1.0))
            dx = sum(dB[j] * S[:, st.at(j)] + Bt[j] * R[:, st.at(j)] for j in taps) * (a * Ts / T[i])
            W[i] = K[i] * dx[0]
            dZ.append(dx[1] if dx.shape[0] == 2 else None)
        c = np.zeros((st.nseg, 0))
        if proj.p:
            c = proj.solve(st.y - _lincomb(K, v["X"]))
            q = 0
            if self.initial == "estimate":  # d(a_i^t)/dlog T_i = t a_i^t Ts/T_i
                for i in range(nu):
                    W[i] += (Ts / T[i]) * st.t * v["E"][i] * st.expand(c[:, q])
                    q += 1
            if self.offsets == "estimate":
                q += 1
                if v["Z"] is not None:
                    for i in range(nu):
                        W[i] += dZ[i] * st.expand(c[:, q])
                        q += 1
            W = proj.apply(W)
        eps = v["eps"]
        if full:
            J = np.empty((len(eps), 2 * nu))
            J[:, 0::2] = -v["Xt"].T
            J[:, 1::2] = -W.T
            return Evaluation(eps, J, proj.rank), K, c
        Qx = v["Qx"]
        WQ = W @ Qx.T
        return Evaluation(eps, -np.array([W[i] - _lincomb(WQ[i], Qx) for i in range(nu)]).T, proj.rank)

    def search(self, logT0, options, display):
        lo, hi = np.log(self.Ts * _T_BOUNDS[0]), np.log(self.Ts * _T_BOUNDS[1])

        def fun(logT, jacobian=True):
            return self.evaluate(logT, jacobian=jacobian)

        return levenberg_marquardt(fun, np.clip(logT0, lo, hi), max_iter=options.max_iter, tol=options.tol,
                                   display=display, project=lambda th: np.clip(th, lo, hi))


def _screen(stack, Ts, candidates, *, initial, offsets):
    """Least-squares loss of every candidate delay for a grid of common time constants.

    For a common ``T`` each input's response for any delay is a shift of the same
    filtered input, so all candidates cost one filter pass per input and grid point, and
    the losses follow from inner products.  Nuisance columns: the initial-state response
    (``initial="estimate"``) and the output offset (``offsets="estimate"``; the input
    offsets' transients are left to the search).

    Returns
    -------
    T_grid : ndarray (nT,)
        Seconds.
    loss : ndarray (ncand, nT)
    """
    nu, nc = stack.nu, len(candidates)
    T_grid = Ts * np.geomspace(*_T_GRID)
    whole = [tuple(x / Ts - _whole(x, Ts) < 1e-9 for x in c) for c in candidates]
    if nc > 1 and all(all(w) and len(set(c)) == 1 for c, w in zip(candidates, whole)):
        lags = np.array([_whole(c[0], Ts) + 1 for c in candidates])
        return T_grid, _screen_lags(stack, Ts, lags, T_grid, initial=initial, offsets=offsets)
    loss = np.empty((nc, len(T_grid)))
    y = stack.y
    # per input and tap: positions (nc, n_fit) of the shifted samples, and per grid point the weights
    shifts = [[_whole(c[i], Ts) + 1 + tap for c in candidates] for i in range(nu) for tap in (0, 1)]
    frac = [[c[i] / Ts - _whole(c[i], Ts) for c in candidates] for i in range(nu)]
    two = [any(f >= 1e-9 for f in fr) for fr in frac]
    pos = [stack.pos[None, :] - np.array(sh)[:, None] for sh in shifts]
    for k, T in enumerate(T_grid):
        a = np.exp(-Ts / T)
        S = stack.filtered(stack.U, a)
        X = np.empty((nu, nc, stack.n_fit))
        for i in range(nu):
            e = np.asarray(frac[i])
            ae = a ** (1.0 - e)
            X[i] = (1.0 - ae)[:, None] * S[i][pos[2 * i]]
            if two[i]:
                X[i] += (ae - a)[:, None] * S[i][pos[2 * i + 1]]
        proj = _nuisance_projector(stack, Ts, T, initial=initial, offsets=offsets)
        yt = proj.apply(y[None, :])[0]
        Xc = X.transpose(1, 0, 2)  # (nc, nu, n)
        b = Xc @ yt  # (nc, nu): X' yt = Xt' yt
        G = Xc @ Xc.transpose(0, 2, 1)  # (nc, nu, nu)
        if proj.p:
            C = np.array([stack.segsum(q * X) for q in proj.Q])  # (p, nu, nc, nseg)
            G -= np.einsum("pics,pjcs->cij", C, C)
        loss[:, k] = yt @ yt - _quadratic(G, b)
    return T_grid, loss


def _nuisance_projector(stack, Ts, T, *, initial, offsets):
    """The projector onto the complement of one time constant's nuisance columns (initial state, offset)."""
    cols = []
    if initial == "estimate":
        cols.append(_decay(stack.t, -Ts / T))
    if offsets == "estimate":
        cols.append(np.ones(stack.n_fit))
    return _Projector(stack, cols)


def _screen_lags(stack, Ts, lags, T_grid, *, initial, offsets):
    """:func:`_screen` for whole-sample delays shared by all inputs (``lags`` = delay + 1, samples).

    Every candidate's response is ``(1 - a) s(k - lag)``; the inner products over each
    segment's fitted samples come from prefix sums of ``s_i s_j`` and ``s`` and from the
    backward exponential sum ``v(m) = sum_t a^t s(m + t)`` (for the initial-state
    column ``a^t``), so a grid point costs a few passes over the data whatever the number
    of candidates; only ``X' y`` needs one dot product per candidate.
    """
    nu, nc, n_pad = stack.nu, len(lags), stack.U.shape[1]
    k0 = stack.pos[stack.starts]
    L = stack.counts
    lo = k0[None, :] - lags[:, None]  # (nc, nseg): first sample of the shifted window
    hi = lo + L[None, :]
    loss = np.empty((nc, len(T_grid)))
    Yp = np.zeros(n_pad)
    pairs = [(i, j) for i in range(nu) for j in range(i, nu)]

    def prefix(v):
        out = np.zeros(v.shape[:-1] + (v.shape[-1] + 1,))
        np.cumsum(v, axis=-1, out=out[..., 1:])
        return out

    for k, T in enumerate(T_grid):
        a = np.exp(-Ts / T)
        w = 1.0 - a
        S = stack.filtered(stack.U, a)
        proj = _nuisance_projector(stack, Ts, T, initial=initial, offsets=offsets)
        yt = proj.apply(stack.y[None, :])[0]
        Yp[stack.pos] = yt
        b = w * np.array([[S[i, : n_pad - lag] @ Yp[lag:] for i in range(nu)] for lag in lags])  # (nc, nu)
        G = np.empty((nc, nu, nu))
        for i, j in pairs:
            P = prefix(S[i] * S[j])
            G[:, i, j] = G[:, j, i] = w * w * np.sum(P[hi] - P[lo], axis=1)
        if proj.p:
            MX = []  # raw columns' inner products with every candidate's response, (nu, nc, nseg) each
            if initial == "estimate":
                v = np.zeros((nu, n_pad + 1))
                v[:, :n_pad] = signal.lfilter([1.0], [1.0, -a], S[:, ::-1], axis=-1)[:, ::-1]
                MX.append(w * (v[:, lo] - _decay(L, -Ts / T) * v[:, hi]))
            if offsets == "estimate":
                P = prefix(S)
                MX.append(w * (P[:, hi] - P[:, lo]))
            MX = np.array(MX).transpose(3, 0, 1, 2).reshape(stack.nseg, proj.p, nu * nc)
            QX = np.linalg.solve(proj.R.transpose(0, 2, 1), MX).reshape(stack.nseg, proj.p, nu, nc)  # M = QR
            G -= np.einsum("spic,spjc->cij", QX, QX)
        loss[:, k] = yt @ yt - _quadratic(G, b)
    return loss


def _quadratic(G, b):
    """``b' G^+ b`` for a stack of small symmetric positive semi-definite ``G`` (c, m, m), ``b`` (c, m)."""
    if G.shape[1] == 1:
        g = G[:, 0, 0]
        return np.where(g > 0, b[:, 0] ** 2 / np.where(g > 0, g, 1.0), 0.0)
    try:
        return np.sum(b * np.linalg.solve(G, b[:, :, None])[:, :, 0], axis=1)
    except np.linalg.LinAlgError:
        return np.einsum("ci,cij,cj->c", b, np.linalg.pinv(G, rcond=1e-12, hermitian=True), b)


def _start(T_grid, loss_row):
    """log T at the minimum of a parabola through the best grid point and its neighbours."""
    x = np.log(T_grid)
    k = int(np.argmin(loss_row))
    if 0 < k < len(x) - 1:
        l0, l1, l2 = loss_row[k - 1 : k + 2]
        den = l0 - 2 * l1 + l2
        if den > 0:
            h = x[k + 1] - x[k]
            return x[k] + float(np.clip(0.5 * h * (l0 - l2) / den, -h, h))
    return x[k]


@dataclass(frozen=True)
class ProcessResult:
    """Result of a first-order process-model fit (immutable)."""

    model: ProcessModel
    loss: float
    n_samples: int
    fit_percent: float
    iterations: int
    termination: str
    delay_grid: tuple
    options: PEMOptions

    K = property(lambda self: self.model.K)
    T = property(lambda self: self.model.T)
    delay = property(lambda self: self.model.delay)
    cov = property(lambda self: self.model.cov)
    K_std = property(lambda self: self.model.K_std)
    T_std = property(lambda self: self.model.T_std)

    def summary(self):
        """A readable multi-line summary (gains and time constants with standard errors, fit, search)."""
        m = self.model
        lines = [f"first-order process model {', '.join(m.input_names)} -> {m.output_name}, Ts = {m.Ts:g} s, "
                 f"N = {self.n_samples}"]
        for i, name in enumerate(m.input_names):
            lines.append(f"  {name}: K = {m.K[i]:.6g} +- {m.K_std[i]:.3g}, T = {m.T[i]:.6g} +- {m.T_std[i]:.3g} s, "
                         f"delay = {m.delay[i]:g} s")
        lines.append(f"noise variance {m.noise_variance:.6g}, fit {self.fit_percent:.2f} %")
        lines.append(f"search: {self.iterations} iterations, {self.termination}")
        return "\n".join(lines)


def _offsets_option(options, offsets):
    """The offsets option (keyword or ``options.offsets``) and the options that record it."""
    has_field = any(f.name == "offsets" for f in fields(options))
    if offsets is None:
        return (options.offsets if has_field else "none"), options
    check_choice("offsets", offsets, _OFFSETS)
    if has_field:
        if options.offsets not in ("none", offsets):
            raise OptionError(f"offsets given twice: offsets={offsets!r} and options.offsets={options.offsets!r}")
        options = replace(options, offsets=offsets)
    return offsets, options


def process_model(data, *, delay=0.0, max_delay=0.05, options=None, offsets=None):
    """Fit ``y = sum_i K_i e^{-delay_i p}/(T_i p + 1) u_i + e`` by prediction-error minimisation.

    Parameters
    ----------
    data : IOData
        One output, one or several inputs.
    delay : float, sequence of float, or "estimate"
        Input delays in seconds (fixed), or ``"estimate"``: a grid search over
        whole samples ``0 .. max_delay`` (the same delay for every input).
    max_delay : float
        Largest delay tried by ``delay="estimate"``, seconds.
    options : PEMOptions, optional
        ``max_iter``, ``tol``, ``initial``, ``display`` and ``offsets`` (if the
        options have it) are used.
    offsets : {"none", "estimate"}, optional
        ``"estimate"``: every segment has unknown constant offsets of the output and of
        each input (``y - y0 = sum_i G_i (u_i - u0_i)``), estimated jointly with the model
        and projected out of residuals and Jacobian like the initial states (not
        subtracted sample means); ``fit_percent`` then includes them.  ``"none"``: the
        data are taken as they are.  Default: ``options.offsets``, else ``"none"``.

    Returns
    -------
    ProcessResult

    Raises
    ------
    DataError
        Not one output, or data that cannot support the model.
    InputError
        A bad ``delay`` or ``max_delay``.
    OptionError
        A bad ``offsets``, or one that contradicts ``options.offsets``.
    """
    options = options or PEMOptions()
    offsets, options = _offsets_option(options, offsets)
    if data.ny != 1:
        raise DataError(f"a process model has one output; got {data.ny}")
    nu, Ts = data.nu, data.Ts
    if isinstance(delay, str):
        if delay != "estimate":
            raise InputError(f"delay must be seconds or 'estimate', got {delay!r}")
        if not max_delay >= 0:
            raise InputError(f"max_delay must be >= 0 seconds, got {max_delay!r}")
        grid = [k * Ts for k in range(_whole(max_delay, Ts) + 1)]
        candidates = [(g,) * nu for g in grid]
    else:
        d = tuple(float(x) for x in np.atleast_1d(delay))
        d = d * nu if len(d) == 1 else d
        if len(d) != nu or any(not x >= 0 for x in d):
            raise InputError(f"delay needs {nu} non-negative value(s) in seconds, got {delay!r}")
        candidates = [d]
    max_lag = max(_whole(max(c), Ts) + 2 for c in candidates)
    usable = check_data(data, 2 * nu, max_lag, pe_order=2, what="process-model fit")
    segments = [(data.outputs[i][:, 0], data.inputs[i]) for i in usable]
    initial, zero = options.initial, options.initial == "zero"

    def stack_for(lag):
        return _Stack(segments, start=0 if zero else lag, pad=lag if zero else 0, zero_state=zero,
                      step_columns=zero and offsets == "estimate")

    def problem(st, c):
        return _Problem(st, Ts, c, initial=initial, offsets=offsets)

    spread = _MISO_SPREAD * (np.arange(nu) - (nu - 1) / 2)
    with single_blas_thread(sum(len(y) for y, _ in segments)):
        common = stack_for(max_lag)  # the same fitted samples for every candidate
        T_grid, loss = _screen(common, Ts, candidates, initial=initial, offsets=offsets)
        order = np.argsort(loss.min(axis=1), kind="stable")[:_N_REFINE]
        best = None
        for ci in sorted(order):  # by delay: ties go to the smaller one
            search = problem(common, candidates[ci]).search(_start(T_grid, loss[ci]) + spread, options,
                                                            options.display)
            if best is None or search.evaluation.V < best[1].evaluation.V:
                best = (ci, search)
        delays, search = candidates[best[0]], best[1]
        lag = _whole(max(delays), Ts) + 2
        final = problem(common, delays)
        if lag < max_lag and not zero:  # refit on the samples this delay leaves (as a fixed-delay fit)
            final = problem(stack_for(lag), delays)
            refit = final.search(search.theta, options, options.display)
            search = replace(refit, iterations=search.iterations + refit.iterations)
        ev, K, c = final.evaluate(search.theta, full=True)
    N = len(ev.eps)
    lam = ev.V / max(N - 2 * nu - ev.n_ic, 1)
    cov_log, _, _ = covariance(ev.J, lam)
    T = np.exp(search.theta)
    # delta method from [K, log T] to [K, T]
    Jt = np.diag(np.ravel(np.column_stack((np.ones(nu), T))))
    cov = Jt @ cov_log @ Jt.T
    model = ProcessModel(K=tuple(K), T=tuple(T), delay=delays, Ts=Ts, noise_variance=lam, cov=cov,
                         input_names=data.input_names, output_name=data.output_names[0])
    y_all = np.concatenate([y for y, _ in segments])
    ysim = [model.simulate(U) for _, U in segments]
    if offsets == "estimate":
        ysim = _with_offsets(ysim, final, model, c)
    return ProcessResult(model=model, loss=ev.V / N, n_samples=N, fit_percent=fit_percent(y_all, np.concatenate(ysim)),
                         iterations=search.iterations, termination=search.termination,
                         delay_grid=tuple(c_[0] for c_ in candidates), options=options)


def _with_offsets(ysim, problem, model, c):
    """Simulated outputs plus each segment's estimated offsets (the constant and the input offsets' responses)."""
    q = problem.nu if problem.initial == "estimate" else 0  # column of the constant
    out = []
    for j, ys in enumerate(ysim):
        ys = ys + c[j, q]
        if problem.initial == "zero":
            ones = np.ones(len(ys))
            for i in range(model.nu):
                Bt, _, a = first_order_zoh_derivative(model.T[i], model.delay[i], model.Ts)
                ys = ys + c[j, q + 1 + i] * signal.lfilter(Bt, [1.0, -a], ones)
        out.append(ys)
    return out

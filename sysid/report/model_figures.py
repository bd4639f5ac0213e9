"""Figures of the identified models: residual tests, Bode plots with confidence bands, pole-zero maps.

:func:`model_figures` draws, for every model of an :class:`~sysid.identify.Identification`,

- ``figures/model_<stem>_residuals.png``: the residual autocorrelation and the cross-correlation
  with each input, with the bounds of :func:`sysid.validate.resid` (as MATLAB's ``resid``);
- ``figures/model_<stem>_bode.png``: magnitude (dB) and phase (deg) on the unit circle, with a
  confidence band from the parameter covariance;
- ``figures/model_<stem>_pzmap.png``: poles and zeros in the z-plane with the unit circle, and
  the clouds of the poles and zeros of the sampled models (their confidence regions).

``<stem>`` is the model's label made a safe file name (:func:`figure_stem`).

The confidence bands are computed by **sampling**: parameter vectors drawn from the estimate's
asymptotic Gaussian (its covariance), the same draws as the variance part of the uncertainty
weights (:func:`sysid.uncertainty.sampled_responses`, same count and seed), and per frequency the
``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles of the sampled magnitudes and phases.
Unlike a linearised (delta-method) band this follows the nonlinear map from parameters to the
response near a pole, and it treats the polynomial and the first-order process models alike.

Figures are :class:`matplotlib.figure.Figure` objects made without pyplot: no backend is chosen
or needed, and nothing is registered with pyplot's figure manager (so they may be rendered to
PNG in other threads).
"""

from __future__ import annotations

import re

import numpy as np

from ..identify import deviations
from ..models.polynomial import PolynomialModel
from ..models.process import first_order_zoh
from ..uncertainty import sampled_responses, weight_grid
from ..validate import resid
from .figures import grid

__all__ = ["model_figures", "model_figure_task", "figures_of_model", "figure_stem", "model_figure_names",
           "FIGURE_KINDS"]

FIGURE_KINDS = ("residuals", "bode", "pzmap")
"""The figures drawn per model, in the order of :func:`model_figure_names`."""

_BAND_COLOUR = ("C0", "C1", "C2", "C3")


def figure_stem(label):
    """A model label as a safe file-name part: runs of anything but ASCII letters, digits, ``_`` and
    ``-`` become one ``_`` (``"psi_theta1,2"`` -> ``"psi_theta1_2"``).

    Parameters
    ----------
    label : str

    Returns
    -------
    str
        Never empty (``"model"`` when nothing is left).
    """
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", str(label)).strip("_")
    return stem or "model"


def model_figure_names(label):
    """The figure names of a model: kind (``FIGURE_KINDS``) -> ``figures/model_<stem>_<kind>.png``."""
    stem = figure_stem(label)
    return {kind: f"figures/model_{stem}_{kind}.png" for kind in FIGURE_KINDS}


_WIDTH = 9.0  # inches; the legends sit in the right margin, clear of the data
_LEGEND = 2.55  # inches kept for them


def _figure(nrows, *, height, top_lines=1, xlabels=1, sharex=False):
    """A figure of ``nrows`` axes under each other with fixed margins in inches (a title of
    ``top_lines`` lines, an x label under every axis (``xlabels=nrows``) or the last one (1), the
    legends on the right): no layout engine, whose text measurements cost more than drawing."""
    from matplotlib.figure import Figure  # here, not at the top: matplotlib costs ~0.4 s to import

    fig = Figure(figsize=(_WIDTH, height))
    gap = 0.62 if xlabels > 1 else 0.18
    fig.subplots_adjust(left=0.9 / _WIDTH, right=1 - _LEGEND / _WIDTH, bottom=0.5 / height,
                        top=1 - (0.12 + 0.17 * top_lines) / height,
                        hspace=gap / ((height - 0.62 - 0.17 * top_lines - gap * (nrows - 1)) / nrows))
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _finish(fig, axes):
    """Grids, and each axis's legend in the right margin beside it."""
    for ax in axes:
        grid(ax, lw=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    return fig


def plot_residuals(r, *, title, input_names):
    """The residual autocorrelation and the cross-correlation with each input, as MATLAB's ``resid``.

    Parameters
    ----------
    r : ResidResult
        From :func:`sysid.validate.resid`.
    title : str
    input_names : sequence of str

    Returns
    -------
    matplotlib.figure.Figure
        ``1 + len(input_names)`` axes.  The autocorrelation is drawn at lags 1 .. max_lag with the
        band ``null mean +- bound`` the test uses; the cross-correlations at lags -max_lag ..
        max_lag with ``+- bound``, the lags < 1 (future inputs, correlated through the feedback
        in closed loop, not tested) shaded.  Correlations outside their band are red.
    """
    nu = len(input_names)
    fig, axes = _figure(1 + nu, height=2.6 + 2.1 * nu, top_lines=2, xlabels=1 + nu)
    lags = r.lags[1:]
    ac = r.autocorrelation[1:]
    mean = r.null_autocorrelation[1:] if r.null_autocorrelation is not None else np.zeros_like(ac)
    out = np.abs(ac - mean) > r.bound
    ax = axes[0]
    ax.fill_between(lags, mean - r.bound, mean + r.bound, color="C0", alpha=0.15, lw=0,
                    label=f"{100 * (1 - r.alpha):g} % bound of white residuals")
    ax.vlines(lags, 0.0, ac, color=np.where(out, "C3", "k"), lw=1.2)
    ax.plot(lags, ac, "o", color="k", ms=2.5, label="autocorrelation of the residuals")
    if out.any():
        ax.plot(lags[out], ac[out], "o", color="C3", ms=3.5, label=f"outside the bound ({int(out.sum())} lags)")
    ax.axhline(0.0, color="0.4", lw=0.6)
    ax.set_ylabel("autocorrelation")
    ax.set_xlabel("lag [samples]")
    ax.set_title(title, fontsize=9)
    for j, name in enumerate(input_names):
        ax = axes[1 + j]
        xl, xc = r.cross_lags, r.cross_correlation[j]
        outside = np.abs(xc) > r.bound
        tested = xl >= 1
        ax.axvspan(xl[0] - 0.5, 0.5, color="0.85", lw=0,
                   label="lags <= 0: present and future\ninput (feedback), not tested")
        ax.axhspan(-r.bound, r.bound, color="C0", alpha=0.15, lw=0, label=f"{100 * (1 - r.alpha):g} % bound")
        ax.vlines(xl, 0.0, xc, color=np.where(outside & tested, "C3", "k"), lw=1.0)
        ax.plot(xl, xc, "o", color="k", ms=2.0, label=f"residual(t) vs {name}(t - lag)")
        if (outside & tested).any():
            ax.plot(xl[outside & tested], xc[outside & tested], "o", color="C3", ms=3.5,
                    label=f"past lags outside the bound ({int((outside & tested).sum())})")
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.set_xlim(xl[0] - 0.5, xl[-1] + 0.5)
        ax.set_ylabel(f"cross-corr. with {name}")
        ax.set_xlabel("lag [samples]")
    return _finish(fig, axes)


def _quantiles(values, confidence):
    return np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2], axis=0)


def _db(x):
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def plot_bode(result, *, title, confidence=0.95, n_samples=200, seed=0, omega=None):
    """Bode plot of an identified model on the unit circle with a confidence band from its
    parameter covariance, by sampling (module docstring).

    Parameters
    ----------
    result : PEMResult or ProcessResult
    title : str
    confidence : float
        Level of the band, in (0, 1).
    n_samples : int
        Parameter draws (:func:`sysid.uncertainty.sampled_responses`).
    seed : int
    omega : ndarray, optional
        Frequencies, rad/s (default: the uncertainty weights' grid,
        :func:`sysid.uncertainty.weight_grid`).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: magnitude in dB, phase in degrees; one curve and band per input.
    """
    m = result.model
    omega = weight_grid(m.Ts) if omega is None else np.asarray(omega, float)
    fig, (ax_m, ax_p) = _figure(2, height=5.6, sharex=True)
    inputs = (m.input_name,) if isinstance(m, PolynomialModel) else m.input_names
    for i, name in enumerate(inputs):
        c = _BAND_COLOUR[i % len(_BAND_COLOUR)]
        if isinstance(m, PolynomialModel):
            G0 = m.freqresp(omega).response
        else:
            G0 = m.freqresp(omega, input=i, domain="discrete").response
        phase0 = np.degrees(np.unwrap(np.angle(G0)))
        what = f"{name} -> {m.output_name}" if len(inputs) > 1 else "model"
        ax_m.semilogx(omega, _db(G0), color=c, lw=1.5, label=what)
        ax_p.semilogx(omega, phase0, color=c, lw=1.5, label=what)
        if m.cov is not None:
            S = sampled_responses(result, omega, n_samples=n_samples, seed=seed, input=i)
            mag = _quantiles(_db(S), confidence)
            ph = _quantiles(phase0 + np.degrees(np.angle(S / G0)), confidence)
            band = f"{100 * confidence:g} % band ({n_samples} parameter draws)"
            ax_m.fill_between(omega, mag[0], mag[1], color=c, alpha=0.25, lw=0, label=band)
            ax_p.fill_between(omega, ph[0], ph[1], color=c, alpha=0.25, lw=0, label=band)
    nyq = np.pi / m.Ts
    for ax in (ax_m, ax_p):
        ax.axvline(nyq, color="0.5", lw=0.8, ls=":", label=f"Nyquist {nyq:.4g} rad/s")
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title(title, fontsize=9)
    return _finish(fig, (ax_m, ax_p))


def _parameter_draws(mean, cov, n, seed):
    """``n`` draws of N(mean, cov); a covariance left slightly indefinite by rounding (a fixed
    factor, a direction without information) is sampled through its eigendecomposition."""
    rng = np.random.default_rng(seed)
    return rng.multivariate_normal(mean, cov, size=n, method="eigh", check_valid="ignore")


def _roots(p):
    """Roots of a polynomial in descending powers (leading zeros dropped); a first-degree one
    directly (the process models' draws are thousands of them)."""
    p = np.trim_zeros(np.asarray(p, float), "f")
    if len(p) == 2:
        return np.array([-p[1] / p[0] + 0j])
    return np.roots(p) if len(p) > 2 else np.zeros(0, complex)


def _poles_zeros(m, *, input=0):
    """Poles and zeros (z-plane) of a polynomial model or of one input of a process model."""
    if isinstance(m, PolynomialModel):
        return _roots(np.convolve(m.A, m.F)), _roots(m.B)
    return tuple(_roots(p) for p in reversed(first_order_zoh(m.K[input], m.T[input], m.delay[input], m.Ts)))


def _sampled_poles_zeros(result, *, n_samples, seed, input=0):
    """The poles and zeros of ``n_samples`` models drawn from the parameter covariance."""
    m = result.model
    poles, zeros = [], []
    if isinstance(m, PolynomialModel):
        for theta in _parameter_draws(m.parameters, m.cov, n_samples, seed):
            A, B, _, _, F = result.spec.unpack(theta)
            poles.append(_roots(np.convolve(A, F)))
            zeros.append(_roots(B))
    else:
        sl = slice(2 * input, 2 * input + 2)
        for K, T in _parameter_draws(np.array([m.K[input], m.T[input]]), m.cov[sl, sl], n_samples, seed):
            if T > 0:  # a time constant is positive: draws beyond are left out, as the weights do
                B, F = first_order_zoh(K, T, m.delay[input], m.Ts)
                poles.append(_roots(F))
                zeros.append(_roots(B))
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, complex)  # noqa: E731
    return cat(poles), cat(zeros)


def plot_pzmap(result, *, title, n_samples=200, seed=0):
    """Poles (x) and zeros (o) of an identified model in the z-plane with the unit circle, and the
    poles and zeros of models drawn from the parameter covariance (their confidence regions).

    Parameters
    ----------
    result : PEMResult or ProcessResult
    title : str
    n_samples : int
    seed : int

    Returns
    -------
    matplotlib.figure.Figure
        One axis, equal aspect; the view holds the unit circle and every nominal pole and zero.
    """
    m = result.model
    fig, (ax,) = _figure(1, height=5.0)
    t = np.linspace(0.0, 2 * np.pi, 361)
    ax.plot(np.cos(t), np.sin(t), color="0.4", lw=0.8, label="unit circle")
    inputs = (m.input_name,) if isinstance(m, PolynomialModel) else m.input_names
    shown = [np.array([1.0 + 0j, -1.0, 1j, -1j])]
    for i, name in enumerate(inputs):
        c = _BAND_COLOUR[i % len(_BAND_COLOUR)]
        tag = f" ({name})" if len(inputs) > 1 else ""
        if m.cov is not None:
            sp, sz = _sampled_poles_zeros(result, n_samples=n_samples, seed=seed, input=i)
            ax.plot(sp.real, sp.imag, ".", color=c, ms=1.5, alpha=0.35, label=f"poles of {n_samples} drawn models{tag}")
            if len(sz):
                ax.plot(sz.real, sz.imag, ".", color="C4", ms=1.5, alpha=0.35, label=f"zeros of the drawn models{tag}")
        p, z = _poles_zeros(m, input=i)
        ax.plot(p.real, p.imag, "x", color=c, ms=8, mew=1.6, label=f"poles{tag}: largest |z| = "
                                                                    f"{np.max(np.abs(p)):.4f}" if len(p) else "poles")
        if len(z):
            ax.plot(z.real, z.imag, "o", mfc="none", color="C4" if len(inputs) == 1 else c, ms=7, mew=1.3,
                    label=f"zeros{tag}")
        shown += [p, z]
    pts = np.concatenate(shown)
    reach = min(float(np.max(np.abs(pts))), 50.0) * 1.12  # a far zero (a near-cancelled coefficient) is clipped
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.7", lw=0.5)
    ax.axvline(0.0, color="0.7", lw=0.5)
    ax.set_xlabel("real part (z-plane)")
    ax.set_ylabel("imaginary part")
    ax.set_title(title, fontsize=9)
    return _finish(fig, (ax,))


def model_figure_task(fitted, dataset, detrend, *, confidence=0.95, n_samples=200, seed=0):
    """What :func:`figures_of_model` draws of one identified model, as one picklable tuple (a
    process map's work unit: the figures can be made where they are rendered).

    Parameters
    ----------
    fitted : FittedModel
        One model of an :class:`~sysid.identify.Identification`.
    dataset : Dataset
        The dataset it was identified on.
    detrend : str
        The identification's detrending (``Identification.options.detrend``).
    confidence, n_samples, seed
        As :func:`model_figures`.
    """
    m = fitted.result.model
    inputs = (m.input_name,) if isinstance(m, PolynomialModel) else m.input_names
    head = f"{fitted.label}: {fitted.row.describe_structure(m)}, {fitted.row.signals}"
    data = deviations(fitted.row.select(dataset), detrend)
    return (fitted.label, head, inputs, fitted.result, fitted.fit_1step, data, confidence, n_samples, seed)


def figures_of_model(task):
    """The residual, Bode and pole-zero figures of one model (:func:`model_figure_task`):
    name -> Figure, as :func:`model_figure_names` names them."""
    label, head, inputs, result, fit_1step, data, confidence, n_samples, seed = task
    names = model_figure_names(label)
    r = resid(result.model, data)
    return {names["residuals"]: plot_residuals(r, title=f"{head}\nresiduals: {r.verdict}", input_names=inputs),
            names["bode"]: plot_bode(result, title=f"{head}: frequency response (fit {fit_1step:.1f} % one step "
                                                   "ahead)", confidence=confidence, n_samples=n_samples, seed=seed),
            names["pzmap"]: plot_pzmap(result, title=f"{head}: poles and zeros", n_samples=n_samples, seed=seed)}


def model_figures(ident, dataset, *, confidence=0.95, n_samples=200, seed=0):
    """The residual, Bode and pole-zero figures of every identified model.

    Parameters
    ----------
    ident : Identification
        From :func:`sysid.identify`.
    dataset : Dataset
        The dataset it was identified on (the residuals are recomputed on it, as identify
        validates: each segment's deviations from its mean, initial states estimated).
    confidence : float
        Level of the Bode band, in (0, 1).
    n_samples : int
        Parameter draws for the Bode band and the pole-zero clouds.
    seed : int

    Returns
    -------
    dict of str -> matplotlib.figure.Figure
        ``figures/model_<stem>_residuals.png``, ``..._bode.png``, ``..._pzmap.png`` per model
        (:func:`model_figure_names`), in the models' order.
    """
    out = {}
    for f in ident.fitted:
        out.update(figures_of_model(model_figure_task(f, dataset, ident.options.detrend, confidence=confidence,
                                                      n_samples=n_samples, seed=seed)))
    return out

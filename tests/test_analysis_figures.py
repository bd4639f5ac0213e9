"""The analysis figures draw the analysis' own arrays, with labelled axes and units.

The loop is the sample logs' design (the models embedded in test_analysis_frequency.py, so no
identification runs here) on a coarse grid; mu uses a synthetic weight on every model, large
enough that mu crosses 1 (a band to shade).
"""

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

from sysid.analysis import figures
from sysid.analysis.frequency import _discrete_ss, analysis_grid, frequency_analysis
from sysid.analysis.loop import StateSpaceResponse, analysis_loop
from sysid.analysis.robust import robust_stability
from sysid.design import design_cascade
from test_analysis_frequency import LEVELS, SAMPLE, TS

matplotlib.use("Agg")  # the tests draw into files' backend; the library leaves the choice to its caller

WEIGHT = {"numerator": [0.5, 0.3], "denominator": [1.0, 20.0], "domain": "continuous"}


@pytest.fixture(scope="module")
def sample():
    cas = design_cascade(SAMPLE, levels=LEVELS)
    loop = analysis_loop(cas)
    w = analysis_grid(TS, n=150)
    fa = frequency_analysis(loop, omega=w)
    rs = robust_stability(loop, {c: WEIGHT for c in loop.channels}, omega=w)
    return SimpleNamespace(loop=loop, fa=fa, rs=rs)


def lines(fig):
    return {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}


def close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_singular_values_figure(sample):
    fa = sample.fa
    fig = figures.plot_singular_values(fa)
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 2
    assert all(ax.get_xscale() == "log" for ax in fig.axes)
    assert [ax.get_ylabel() for ax in fig.axes] == ["singular value [dB]"] * 2
    assert fig.axes[-1].get_xlabel() == "frequency [rad/s]"
    assert "references" in fig.axes[0].get_title() and "controller" in fig.axes[1].get_title()
    got = lines(fig)
    for sv in (fa.reference, fa.controller):
        for i in range(sv.values.shape[1]):
            ln = got[f"{sv.name}:{i}"]
            np.testing.assert_array_equal(ln.get_xdata(), fa.frequencies)
            np.testing.assert_allclose(ln.get_ydata(), 20 * np.log10(sv.values[:, i]), rtol=1e-12)
    assert fa.reference.values.shape[1] == 2  # theta and psi: both drawn
    close(fig)


def test_sensitivity_figure(sample):
    fa = sample.fa
    fig = figures.plot_sensitivity(fa)
    assert len(fig.axes) == 2 and all(ax.get_xscale() == "log" for ax in fig.axes)
    assert [ax.get_ylabel() for ax in fig.axes] == ["largest singular value [dB]"] * 2
    assert fig.axes[1].get_xlabel() == "frequency [rad/s]"
    assert "measured outputs" in fig.axes[0].get_title() and "plant input" in fig.axes[1].get_title()
    got = lines(fig)
    for sv in (fa.sensitivity, fa.complementary, fa.input_sensitivity, fa.input_complementary):
        np.testing.assert_array_equal(got[sv.name].get_xdata(), fa.frequencies)
        np.testing.assert_allclose(got[sv.name].get_ydata(), 20 * np.log10(sv.values[:, 0]), rtol=1e-12)
    assert set(got) == {"sensitivity", "complementary_sensitivity", "input_sensitivity",
                        "input_complementary_sensitivity"}
    close(fig)


def test_margins_figure(sample):
    fa = sample.fa
    fig = figures.plot_margins(fa)
    ax_m, ax_p = fig.axes
    assert ax_m.get_ylabel() == "|L| [dB]" and ax_p.get_ylabel() == "phase of L [deg]"
    assert ax_p.get_xlabel() == "frequency [rad/s]" and ax_m.get_xscale() == "log"
    got = lines(fig)
    for m in fa.margins:
        A, B, C, D, Ts = _discrete_ss(sample.loop.loop_transfer(m.name))
        L = StateSpaceResponse(A, B, C, D, Ts)(fa.frequencies)[:, 0, 0]
        np.testing.assert_allclose(got[f"{m.name}:magnitude"].get_ydata(), 20 * np.log10(np.abs(L)), rtol=1e-9)
        phase = np.asarray(got[f"{m.name}:phase"].get_ydata(), float)
        ok = np.isfinite(phase)
        assert ok.mean() > 0.9 and np.all((phase[ok] >= -360) & (phase[ok] < 0))
        # wrapped phase equals the loop's phase modulo 360
        np.testing.assert_allclose(np.exp(1j * np.radians(phase[ok])), np.exp(1j * np.angle(L[ok])), atol=1e-9)
        # the gain crossovers are marked at 0 dB, the phase crossovers at -GM dB
        gc = got[f"{m.name}:gain_crossovers"]
        np.testing.assert_allclose(gc.get_xdata(), [w for w, _ in m.gain_crossovers if w > 0])
        assert np.all(np.asarray(gc.get_ydata()) == 0.0)
        pc = [(w, g) for w, g in m.phase_crossovers if w > 0 and 0 < g < np.inf]
        np.testing.assert_allclose(got[f"{m.name}:phase_crossovers"].get_ydata(), [-20 * np.log10(g) for _, g in pc])
        assert m.gain_crossovers  # every loop of the sample design crosses 0 dB: something is marked
    close(fig)


def test_mu_figure(sample):
    rs = sample.rs
    assert rs.mu_band  # the synthetic weight makes mu cross 1: a band to shade
    fig = figures.plot_mu(rs)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "frequency [rad/s]" and ax.get_ylabel() == "mu [-]" and ax.get_xscale() == "log"
    assert "robust margin" in ax.get_title()
    got = lines(fig)
    np.testing.assert_array_equal(got["mu_upper"].get_xdata(), rs.frequencies)
    np.testing.assert_array_equal(got["mu_upper"].get_ydata(), rs.upper)
    np.testing.assert_array_equal(got["mu_lower"].get_ydata(), rs.lower)
    np.testing.assert_array_equal(got["mu_one"].get_ydata(), [1.0, 1.0])
    np.testing.assert_allclose(got["mu_peak"].get_xydata(), [[rs.mu_peak_frequency, rs.mu_peak]])
    assert any(f"{rs.mu_peak:.3g}" in t.get_text() for t in ax.texts)  # the annotation
    assert len(ax.patches) == len(rs.mu_band)  # the shaded bands
    assert ax.get_ylim()[1] >= rs.mu_peak
    close(fig)


def test_figures_leave_the_backend_alone(sample, monkeypatch):
    calls = []
    monkeypatch.setattr(matplotlib, "use", lambda *a, **k: calls.append(a))
    for fig in (figures.plot_singular_values(sample.fa), figures.plot_sensitivity(sample.fa),
                figures.plot_mu(sample.rs)):
        close(fig)
    assert not calls

"""The HTML report (sysid.report.html) and the model figures (sysid.report.model_figures).

The page is built once (:func:`sample_results`, shared with ``test_report_browser.py``) from a real
``identify`` run on the sample logs of ``data/``, the yaw log given as a hostile copy: the same
data, with ``<script>`` and quotes in its metadata (keys and values), in the names of two extra
columns (one numeric, one holding text, which the reader sets aside with a warning naming it)
and in its file name.  The page is then walked with ``html.parser`` as a browser would read it.
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import copy
import functools
import io
import json
import re
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import sysid
import sysid.io.output
from sysid import cli
from sysid.cli import identify_main
from sysid.errors import InputError
from sysid.report import model_figures, render_report, report_from_folder, verdict
from sysid.report.html import DOCUMENTS
from sysid.report.model_figures import figure_stem, model_figure_names

DATA = Path(__file__).resolve().parents[1] / "data"

HOSTILE_ROBOT = '<script>document.title="PWNED"</script> \'single\' "double" & more'
HOSTILE_KEY = '<b onmouseover="alert(1)">key</b>'
HOSTILE_VALUE = "<img src=x onerror=\"document.title='PWNED'\">"
HOSTILE_NUMERIC_COLUMN = 'temp <script>alert("col")</script> \'q\''
HOSTILE_TEXT_COLUMN = 'status "<img src=x onerror=alert(2)>"'
HOSTILE_FILE = "yaw_<img src=x onerror=alert(3)>_'q\"&.csv"

SECTIONS = ("verdict", "contents", "stages", "ingest", "models", "uncertainty", "controller", "analysis", "reading")
"""The page's sections, there whatever ran."""
ANALYSIS_PARTS = ("frequency", "margins", "robust", "time")
"""The analysis' parts, there when it ran."""


def _quoted(name):
    return '"' + name.replace('"', '""') + '"'


def hostile_copy(src, folder):
    """The log ``src`` with hostile metadata, two extra columns with hostile names (a number derived
    from the packet counter, so duplicated packets stay identical, and a constant text) and a
    hostile file name."""
    lines = Path(src).read_text(encoding="utf-8").splitlines()
    meta = [ln for ln in lines if ln.startswith("#") and not ln.startswith("# robot:")]
    body = [ln for ln in lines if not ln.startswith("#")]
    meta += [f"# robot: {HOSTILE_ROBOT}", f"# {HOSTILE_KEY}: {HOSTILE_VALUE}"]
    out = meta + [f"{body[0]},{_quoted(HOSTILE_NUMERIC_COLUMN)},{_quoted(HOSTILE_TEXT_COLUMN)}"]
    for ln in body[1:]:
        seq = ln.split(",", 1)[0]
        extra = f"{20 + int(seq) % 97 * 0.01:.2f}" if seq.isdigit() else "0"
        out.append(f"{ln},{extra},ok<script>")
    path = Path(folder) / HOSTILE_FILE
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return path


@functools.lru_cache(maxsize=None)
def sample_logs():
    """The sample logs: the two balance logs of data/ and the hostile copy of its yaw log."""
    root = Path(tempfile.mkdtemp(prefix="sysid-report-test-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return root, (DATA / "nxtway_gs_balance_seed1.csv", DATA / "nxtway_gs_balance_seed2.csv",
                  hostile_copy(DATA / "nxtway_gs_yaw_seed3.csv", root))


@functools.lru_cache(maxsize=None)
def _identify_run():
    """``identify`` on the sample logs into a result folder (every stage), and the dataset and
    Identification it computed (seen by a spy on the CLI's ``identify``, which changes nothing)."""
    root, logs = sample_logs()
    out = root / "out"
    seen = {}
    real = getattr(cli, "identify", None)

    def spy(dataset, **kwargs):
        seen["run"] = dataset, real(dataset, **kwargs)
        return seen["run"][1]

    if real is not None:
        cli.identify = spy
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            # (the hostile yaw log names another robot than the balance logs: pooled on purpose)
            code = identify_main([*map(str, logs), "--allow-mixed", "--out", str(out)])
    finally:
        if real is not None:
            cli.identify = real
    assert code == 0
    return out, seen.get("run")


def sample_identification():
    """(dataset, Identification) of the sample logs, as identify read and fitted them."""
    run = _identify_run()[1]
    if run is None:  # the CLI no longer calls a module-level identify: fit again
        ds = sysid.read_logs([str(p) for p in sample_logs()[1]], options=sysid.ReadOptions(allow_mixed=True))
        run = ds, sysid.identify(ds)
    return run


@functools.lru_cache(maxsize=None)
def sample_results():
    """The result folder of ``identify`` on the sample logs, with the model figures.

    Until identify writes the model figures itself, they are drawn here from the same fit and
    saved as identify saves figures (PNG, 110 dpi).
    """
    out = _identify_run()[0]
    if not (out / "figures" / "model_tilt_bode.png").is_file():
        ds, ident = sample_identification()
        for name, fig in model_figures(ident, ds).items():
            fig.savefig(out / name, format="png", dpi=110)
    return out


def documents_of(folder):
    return {name: json.loads((folder / name).read_text(encoding="utf-8"))
            for name in DOCUMENTS if (folder / name).is_file()}


def images_of(folder):
    return {f"figures/{p.name}": p.read_bytes() for p in sorted((folder / "figures").glob("*.png"))}


_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class Page(HTMLParser):
    """What a browser would build from the page: elements with their attributes, ids, text, the
    style sheets, and the images by their alt text, each with the ids of the elements around it."""

    def __init__(self, html):
        super().__init__(convert_charrefs=True)
        self.tags, self.ids, self.text, self.styles, self.images, self.within = [], {}, [], [], {}, {}
        self._open = []  # (tag, id) of the open elements
        self.feed(html)
        self.close()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if "id" in attrs:
            self.ids[attrs["id"]] = len(self.tags) - 1
        if tag == "img":
            self.images[attrs.get("alt")] = attrs
            self.within[attrs.get("alt")] = [i for _, i in self._open if i]
        if tag not in _VOID:
            self._open.append((tag, attrs.get("id")))

    def handle_endtag(self, tag):
        while self._open:  # as a browser closes what is left open inside
            if self._open.pop()[0] == tag:
                break

    def handle_data(self, data):
        in_style = bool(self._open) and self._open[-1][0] == "style"
        (self.styles if in_style else self.text).append(data)

    @property
    def all_text(self):
        return "".join(self.text)


@pytest.fixture(scope="module")
def folder():
    return sample_results()


@pytest.fixture(scope="module")
def html(folder):
    return report_from_folder(folder)


@pytest.fixture(scope="module")
def page(html):
    return Page(html)


def section_text(html, anchor, next_anchor):
    """The text of the page between the elements with ids ``anchor`` and ``next_anchor``."""
    start = html.index(f'id="{anchor}"')
    return " ".join(Page(html[start:html.index(f'id="{next_anchor}"', start)]).all_text.split())


# --- structure -------------------------------------------------------------------------------------

def test_page_holds_every_section_and_every_figure_once(folder, html, page):
    for anchor in SECTIONS + ANALYSIS_PARTS:
        assert anchor in page.ids, anchor
    models = json.loads((folder / "models.json").read_text())["models"]
    assert {"tilt", "wheel", "motor", "yaw"} <= set(models)
    for label in ("tilt", "wheel", "motor", "theta1_u1", "theta2_u2", "psi_theta1,2"):
        assert f"model-{figure_stem(label)}" in page.ids
    # every figure of the folder is embedded exactly once, as its own bytes, with its pixel size
    images = images_of(folder)
    assert len(images) == 7 + 4 + 4 + 18
    assert sorted(page.images) == sorted(images)
    for name, data in images.items():
        attrs = page.images[name]
        prefix = "data:image/png;base64,"
        assert attrs["src"].startswith(prefix)
        assert base64.b64decode(attrs["src"][len(prefix):]) == data, name
        assert (int(attrs["width"]), int(attrs["height"])) == (
            int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big"))
    assert "figures-other" not in page.ids  # every figure has its section
    # each model's figures sit in its own block, the weights' and the analysis' in their sections
    for label in ("tilt", "wheel", "motor", "theta1_u1", "theta2_u2", "psi_theta1,2"):
        for name in model_figure_names(label).values():
            assert [i for i in page.within[name] if not i.startswith("fig-")] == [
                "models", f"model-{figure_stem(label)}"], name
    for name in images:
        if name.startswith("figures/uncertainty_"):
            assert page.within[name][:1] == ["uncertainty"]
        elif name.startswith(("figures/analysis_", "figures/time_")):
            assert page.within[name][:1] == ["analysis"]
    assert page.within["figures/analysis_mu.png"][:2] == ["analysis", "robust"]
    assert page.within["figures/time_theta_profile.png"][:2] == ["analysis", "time"]


def test_page_references_nothing_external_and_runs_nothing(html, page):
    banned = {"script", "link", "iframe", "object", "embed", "base", "form", "frame", "svg", "math", "audio",
              "video", "source", "applet"}
    assert not [t for t, _ in page.tags if t in banned]
    for tag, attrs in page.tags:
        for name, value in attrs.items():
            assert not name.startswith("on"), (tag, name)
            if name in ("src", "href", "srcset", "action", "formaction", "poster", "data", "background", "xlink:href"):
                assert value.startswith("data:image/png;base64,") or value.startswith("#"), (tag, name, value[:60])
            if name == "style":
                assert "url(" not in value.lower()
        if tag == "a":
            assert attrs.get("href", "#").startswith("#")
            assert attrs["href"][1:] in page.ids, attrs["href"]  # in-page anchors that exist
        if tag == "meta" and attrs.get("http-equiv", "").lower() == "refresh":
            pytest.fail("meta refresh")
    css = "".join(page.styles).lower()
    assert "url(" not in css and "@import" not in css and "http" not in css
    csp = [a for t, a in page.tags if t == "meta" and a.get("http-equiv") == "Content-Security-Policy"]
    assert csp and "default-src 'none'" in csp[0]["content"] and "script" not in csp[0]["content"]
    assert "@media print" in css and "break-inside: avoid" in css and "max-width: 100%" in css


def test_strings_from_the_logs_are_text_not_markup(folder, html, page):
    text = page.all_text
    # the hostile strings reach the page (so the test means something) and are text there
    for s in (HOSTILE_ROBOT, HOSTILE_KEY, HOSTILE_VALUE, HOSTILE_TEXT_COLUMN, HOSTILE_FILE):
        assert s in text, s
    warning = json.loads((folder / "ingest.json").read_text())["files"][2]["warnings"][0]
    assert HOSTILE_TEXT_COLUMN in warning and f"Warning: {warning}" in text
    # ... and never markup: no tag, attribute or raw payload from them
    assert "PWNED" not in "".join(str(a) for _, a in page.tags)
    for raw in ("<script>document", "<img src=x", '<b onmouseover'):
        assert raw not in html
    title = html[html.index("<title>") + 7:html.index("</title>")]
    assert "&lt;img src=x onerror=alert(3)&gt;_&#39;q&#34;&amp;.csv" in title


# --- the verdict and the sections on the sample logs --------------------------------------------------

def test_verdict_on_the_sample_logs_states_the_documents_numbers(folder, html, page):
    docs = documents_of(folder)
    a = docs["analysis.json"]
    text = verdict(docs)
    rho = a["frequency"]["spectral_radius"]
    assert rho < 1 and text.startswith(f"The designed cascade is nominally stable (largest pole modulus of the whole "
                                       f"closed loop on the identified models {rho:.6g} < 1)")
    # the sample design is not robustly stable for the identified uncertainty (README "Analysis"): mu's
    # lower bound proves it; the verdict says so, with the peak, the margin and each part's margin
    r = a["robust"]
    assert r["mu_lower_peak"] >= 1 and r["robustly_stable"] is False
    assert "NOT robustly stable for the identified uncertainty" in text
    assert f"mu peaks at {r['mu_peak']:.3g} at {r['mu_peak_frequency']:.3g} rad/s" in text
    assert f"within {r['robust_margin']:.3g} times the identified uncertainty" in text
    for g in r["groups"]:
        assert f"{g['name']}: {g['robust_margin']:.3g} times" in text
    step = next(t for t in a["time_responses"]["responses"] if t["name"] == "theta_profile")
    assert step["step_size"] == 0.5
    assert f"it settles a 0.5 rad wheel-angle step to within 2 % in {step['settling_time']:.3g} s" in text
    yaw = next(t for t in a["time_responses"]["responses"] if t["name"] == "yaw_step")
    assert yaw["settling_time"] is None  # the bias estimate is slow (README "Controller design")
    assert (f"it does not settle a 0.3 rad yaw step within 2 % before the reference changes again or the run ends "
            f"(error {yaw['static_error']:.3g} rad at the end)") in text
    verdict_text = Page(html[html.index('id="verdict"'):html.index('id="contents"')]).all_text
    assert text in verdict_text
    assert 'class="verdict warn"' in html  # not all good: shown as a warning


def test_sections_tell_the_truth_about_the_sample_logs(folder, html):
    docs = documents_of(folder)
    ingest = section_text(html, "ingest", "models")
    for f in docs["ingest.json"]["files"]:
        assert f["path"] in ingest
        assert f"{f['conflicts']} conflicting cop" in ingest and f"{f['reordered']} out-of-order" in ingest
        corrupt = sum(1 if "through" not in c else c["through"] - c["line"] + 1 for c in f["corrupt_lines"])
        assert f"{corrupt} corrupt line(s) skipped" in ingest
        for c in f["corrupt_lines"][:8]:
            assert f"line {c['line']} ({c['reason']})" in ingest
    models = section_text(html, "models", "uncertainty")
    m = docs["models.json"]["models"]
    assert m["tilt"]["residuals"].startswith("pass") and "not simulated: the model is unstable" in models
    assert "inverted pendulum" in models
    for entry in (m["wheel"], m["motor"], m["yaw"]["theta1_u1"]):
        assert entry["residuals"].startswith("fail") and entry["residuals"] in models
    assert "converged on the stability boundary" in models
    assert "1 pole(s) on the unit circle (an integrator: marginally stable)" in section_text(html, "model-wheel",
                                                                                           "model-motor")
    assert "1 pole(s) outside the unit circle (unstable)" in section_text(html, "model-tilt", "model-wheel")
    assert "its zero at z = 1 is held fixed" in section_text(html, "model-tilt", "model-wheel")
    assert "This structure has no noise model" in models
    for e in m["yaw"].values():
        assert f"K = {e['K']:.4g} ± {e['K_std']:.2g}, T = {e['T']:.4g} ± {e['T_std']:.2g} s" in models
    weights = section_text(html, "uncertainty", "controller")
    low = {}
    for name, w in [*((k, v) for k, v in docs["uncertainty.json"]["models"].items() if k != "yaw"),
                    *docs["uncertainty.json"]["models"]["yaw"].items()]:
        s = 1j * w["frequencies"][0]
        low[name] = abs(np.polyval(w["numerator"], s) / np.polyval(w["denominator"], s))
    assert low["psi_theta1"] > 1 and low["motor"] < 1  # README "Analysis": the yaw-rate weights admit a sign flip
    for name, v in low.items():
        assert (f" {name} ({v:.3g})" in weights) == (v >= 1), name
    controller = section_text(html, "controller", "analysis")
    c = docs["controller.json"]
    assert f"{c['nominal_forward_loop_max_pole_modulus']:.6g}" in controller and "NOT stable" not in controller
    assert f"{c['PI_psi']['Kp']:.4g}, {c['PI_psi']['Ki']:.4g}" in controller
    analysis = section_text(html, "analysis", "reading")
    a = docs["analysis.json"]
    for name, mg in a["stability_margins"].items():
        assert name in analysis and f"{mg['phase_margin']:.3g} deg" in analysis
    # the negative phase margins of the loops with unstable L are explained, not left to alarm
    neg = [n for n, mg in a["stability_margins"].items() if mg["phase_margin"] < 0 and mg["closed_loop_stable"]]
    assert neg and "A negative phase margin (" + ", ".join(neg) + ") does not mean instability here" in analysis
    for g in a["robust"]["groups"]:
        assert g["name"] in analysis
    assert "does not settle" in analysis  # the yaw steps do not settle within the run (settling_time null)
    assert all(t["settling_time"] is None for t in a["time_responses"]["responses"] if t["signal"] == "psi")


def test_report_is_deterministic_and_matches_render_report(folder, html):
    assert report_from_folder(folder) == html
    assert render_report(documents_of(folder), images_of(folder)) == html
    if (folder / "report.html").is_file():  # once identify writes it: the same checks hold for it
        written = (folder / "report.html").read_text(encoding="utf-8")
        assert set(SECTIONS) <= set(Page(written).ids)


# --- stages that did not run, and every case of the verdict ---------------------------------------------

@pytest.fixture(scope="module")
def docs(folder):
    return documents_of(folder)


def _without(docs, *names):
    return {k: copy.deepcopy(v) for k, v in docs.items() if k not in names}


def _stage_row(html, title):
    """The text of the row of the stage ``title`` in the table of what ran."""
    row = html[html.index(f">{title}</a>", html.index('id="stages"')):]
    return " ".join(Page(row[:row.index("</tr>")]).all_text.split())


def test_no_design_without_balance_logs(docs):
    d = _without(docs, "controller.json", "analysis.json")
    del d["models.json"]["models"]["tilt"], d["models.json"]["models"]["wheel"], d["models.json"]["models"]["motor"]
    text = verdict(d)
    assert text.startswith("No controller was designed: no tilt model: the cascade needs balance logs.")
    assert "uncertainty weights" in text
    html = render_report(d, {})
    assert "did not run: no tilt model" in _stage_row(html, "Controller")
    assert "did not run: no controller was designed" in _stage_row(html, "Analysis")
    assert set(SECTIONS) <= set(Page(html).ids)


def test_design_not_run_or_failed(docs):
    d = _without(docs, "controller.json", "analysis.json")
    # from a folder alone the two cannot be told apart: the page says so
    assert "either --no-design was given or the design was not possible" in verdict(d)
    reason = "not possible with these models (the paper preset needs a tilt model without the zero at z = 1)"
    text = verdict(d, stages={"design": reason})
    assert text.startswith(f"No controller was designed: {reason}.")
    html = render_report(d, {}, stages={"design": reason})
    assert reason in _stage_row(html, "Controller")
    assert reason in section_text(html, "controller", "analysis")


def test_unstable_design(docs):
    d = _without(docs)
    d["analysis.json"]["frequency"]["spectral_radius"] = 1.0046
    text = verdict(d)
    assert text.startswith("The designed cascade is NOT nominally stable: the largest pole modulus of the whole "
                           "closed loop on the identified models is 1.0046 (>= 1)")
    assert "robustly stable for" not in text and "settles" not in text and "Do not run it" in text
    # without the analysis, the design's own forward-backward loop
    d = _without(docs, "analysis.json")
    d["controller.json"]["nominal_forward_loop_max_pole_modulus"] = 1.0069
    d["controller.json"]["closed_loop_poles_max_modulus"]["phidot_loop"] = 1.0069
    text = verdict(d)
    assert "NOT nominally stable" in text and "forward-backward loop on the identified models is 1.0069" in text
    html = render_report(d, {})
    assert "NOT stable" in section_text(html, "controller", "analysis")


def test_robustly_stable_and_not_proven(docs):
    d = _without(docs)
    r = d["analysis.json"]["robust"]
    r.update(mu_peak=0.4, mu_lower_peak=0.39, robust_margin=2.5, mu_band=[], robustly_stable=True)
    for g in r["groups"]:
        g.update(mu_peak=0.4, mu_lower_peak=0.39, robust_margin=2.5, mu_band=[])
    text = verdict(d)
    assert "robustly stable for 2.5 times the identified uncertainty (mu peaks at 0.4 at" in text
    assert "NOT" not in text
    assert 'class="verdict ok"' not in render_report(d, {})  # the yaw step does not settle
    for t in d["analysis.json"]["time_responses"]["responses"]:
        t["settling_time"] = t["settling_time"] or 12.5
    assert "it settles a 0.3 rad yaw step to within 2 % in 12.5 s" in verdict(d)
    assert 'class="verdict ok"' in render_report(d, {})
    r.update(mu_peak=1.25, mu_lower_peak=0.8, robust_margin=0.8, robustly_stable=None)
    text = verdict(d)
    assert "not proven robustly stable for the identified uncertainty: the upper bound of mu reaches 1.25" in text
    assert "no destabilising model was found within it (lower bound 0.8)" in text
    assert "within 0.8 times" in text


def test_no_weights(docs):
    d = _without(docs, "uncertainty.json")
    d["analysis.json"]["robust"] = None
    for key in ("mu_peak", "mu_lower_peak", "mu_peak_frequency", "mu_band", "robust_margin"):
        d["analysis.json"][key] = None
    text = verdict(d)
    assert "its robust stability was not assessed: there are no uncertainty weights (not run (identify " \
           "--no-uncertainty))" in text
    assert "settles a 0.5 rad" in text
    html = render_report(d, {})
    assert "did not run: not run (identify --no-uncertainty)" in _stage_row(html, "Uncertainty weights")
    assert "Not assessed: there are no uncertainty weights" in section_text(html, "robust", "time")


def test_no_analysis(docs):
    d = _without(docs, "analysis.json")
    rho = d["controller.json"]["nominal_forward_loop_max_pole_modulus"]
    text = verdict(d)
    assert text.startswith(f"The designed cascade is nominally stable (largest pole modulus of the forward-backward "
                           f"loop on the identified models {rho:.6g} < 1); its robustness and time responses were "
                           "not analysed (not run: either --no-analysis")
    assert "did not run" in _stage_row(render_report(d, {}), "Analysis")


def test_step_that_does_not_settle_or_falls(docs):
    d = _without(docs)
    step = next(t for t in d["analysis.json"]["time_responses"]["responses"] if t["name"] == "theta_profile")
    step["settling_time"] = None
    assert "it does not settle a 0.5 rad wheel-angle step within 2 % before the reference changes again" in verdict(d)
    assert 'class="verdict ok"' not in render_report(d, {})
    step["fell_at"] = 3.25
    assert "falls over at 3.25 s" in verdict(d)


def test_nothing_identified_and_bad_folders(tmp_path):
    assert verdict({}).startswith("No models were identified")
    html = render_report({}, {})
    assert set(SECTIONS) <= set(Page(html).ids)
    for title in ("Ingest", "Models", "Uncertainty weights", "Controller", "Analysis"):
        assert "did not run" in _stage_row(html, title)
    with pytest.raises(InputError, match="not a folder"):
        report_from_folder(tmp_path / "missing")
    with pytest.raises(InputError, match="holds none of"):
        report_from_folder(tmp_path)
    (tmp_path / "models.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(InputError, match="not a JSON document"):
        report_from_folder(tmp_path)


def test_unknown_and_broken_figures_are_shown_as_such(docs):
    html = render_report(docs, {"figures/extra.png": base64.b64decode(
        "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="),
        "figures/model_tilt_bode.png": b"not a png"})
    page = Page(html)
    assert "figures-other" in page.ids and "figures/extra.png" in page.images
    assert "figures/model_tilt_bode.png" not in page.images
    assert "figures/model_tilt_bode.png is not a PNG image and is not shown." in page.all_text


# --- the model figures ------------------------------------------------------------------------------------

def test_figure_names_are_safe():
    assert figure_stem("psi_theta1,2") == "psi_theta1_2"
    assert figure_stem("../<x>") == "x" and figure_stem("///") == "model"
    for label in ("tilt", "psi_theta1,2", 'a"b c'):
        for kind, name in model_figure_names(label).items():
            assert re.fullmatch(r"figures/model_[A-Za-z0-9_-]+_(residuals|bode|pzmap)\.png", name) and kind in name


def test_model_figures_of_every_model():
    ds, ident = sample_identification()
    figs = model_figures(ident, ds)
    assert list(figs) == [name for f in ident.fitted for name in model_figure_names(f.label).values()]
    for f in ident.fitted:
        names = model_figure_names(f.label)
        nu = f.result.model.nu
        res = figs[names["residuals"]]
        assert len(res.axes) == 1 + nu and f.verdict in res.axes[0].get_title()
        bode = figs[names["bode"]]
        mag, phase = bode.axes
        # one band per input, around its curve: the nominal magnitude lies inside the sampled band
        bands = [c for c in mag.collections if "band" in str(c.get_label())]
        assert len(bands) == nu
        for line, band in zip([ln for ln in mag.get_lines() if ln.get_label() != "_nolegend_"
                               and "Nyquist" not in ln.get_label()], bands):
            y = line.get_ydata()
            path = band.get_paths()[0].vertices
            n = len(y)
            lo, hi = path[1:n + 1, 1], path[n + 2:2 * n + 2, 1][::-1]
            inside = (y >= lo - 1e-9) & (y <= hi + 1e-9)
            assert inside.mean() > 0.95, f.label
        pz = figs[names["pzmap"]].axes[0]
        labels = [ln.get_label() for ln in pz.get_lines()]
        assert "unit circle" in labels and any("drawn models" in lb for lb in labels)
    # the documents as the stages give them (numpy values, tuples) make the same page as read back
    docs = {"ingest.json": ds.report.to_dict(), "models.json": ident.to_dict()}
    assert render_report(docs, {}) == render_report(json.loads(json.dumps(sysid.io.output.to_jsonable(docs))), {})
    tilt = figs["figures/model_tilt_pzmap.png"].axes[0]
    poles = next(ln for ln in tilt.get_lines() if str(ln.get_label()).startswith("poles:"))
    assert max(abs(complex(x, y)) for x, y in zip(poles.get_xdata(), poles.get_ydata())) > 1  # the unstable tilt
    assert f"{max(abs(next(f for f in ident.fitted if f.key == 'tilt').result.model.poles())):.4f}" in poles.get_label()


# --- a synthesised controller (issue 16) -----------------------------------------------------------

@pytest.fixture(scope="module")
def synthesized(docs):
    """The sample logs' documents with the H-infinity controller (synthesised from the same fit and the
    folder's uncertainty.json) and its analysis in place of the cascade's: the documents as its
    ``to_dict()`` and :func:`~sysid.analysis.analysis_document` give them, and the object."""
    pytest.importorskip("slycot")
    import warnings

    from sysid.analysis import analysis_document, analysis_loop, frequency_analysis, robust_stability, time_responses
    from sysid.synthesis import synthesize

    ident = sample_identification()[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = synthesize(sysid.load_models_from_identification(ident), docs["uncertainty.json"], method="hinf",
                       levels=ident.levels)
        loop = analysis_loop(s)
        analysis = analysis_document(frequency_analysis(loop), robust_stability(loop, docs["uncertainty.json"]),
                                     time_responses(s))
    return {**_without(docs, "controller.json", "analysis.json"), "controller.json": s.to_dict(),
            "analysis.json": analysis}, s


def test_synthesised_controller_section_and_verdict(synthesized):
    # truth: the synthesis object's own numbers (its parts' gammas, orders, reduction, the loop's poles)
    d, s = synthesized
    html = render_report(d, {})
    text = section_text(html, "controller", "analysis")
    assert "The H-infinity controller (preset hinf" in text and "The cascade (preset" not in text
    assert "PID_theta" not in text and "K_phidot" not in text
    a = d["analysis.json"]
    for part, p in (("forward", s.forward), ("yaw", s.yaw.part)):
        r = p.reduction
        row = text[text.index(f" {part}", text.index("partgamma")):]
        assert row.startswith(f" {part}") and (f"{p.full.gamma:.4g} ({p.full.achieved:.4g} / "
                                               f"{p.full.gamma_optimal:.4g})") in row[:80]
        assert f"{r['full_order']} → {r['order']}" in row[:120]
        assert f"{r['rs_mu_full']:.3g} → {r['rs_mu']:.3g} ({100 * (r['rs_mu'] / r['rs_mu_full'] - 1):+.2g} %)" in row
        assert f"{r['rp_mu_full']:.3g} → {r['rp_mu']:.3g}" in row
    assert f"(+ odometry filter, {s.yaw.odometry.nstates} states)" in text
    assert f"{s.order} states in controller.json" in text
    assert "Anti-windup: observer-based (Astrom-Rundqwist): x+ = A x + B y + L (v_applied - v)" in text
    poles = np.abs(np.linalg.eigvals(s.state_space()[0]))
    assert f"state_space.A): {poles.size}, largest modulus {poles.max():.6g}" in text
    assert f"whole forward-backward loop{s.nominal_loop.spectral_radius:.6g}stable" in text
    assert "D-K iteration" not in text  # hinf: no D-K iterations
    # the verdict names the controller and states the analysis' numbers
    v = verdict(d)
    rho = a["frequency"]["spectral_radius"]
    assert v.startswith(f"The H-infinity controller is nominally stable (largest pole modulus of the whole closed loop "
                        f"on the identified models {rho:.6g} < 1); robustly stable for "
                        f"{a['robust']['robust_margin']:.3g} times the identified uncertainty"), v
    assert "cascade" not in v
    assert v in " ".join(Page(html).all_text.split())


def test_mu_controller_shows_its_d_k_iterations(synthesized):
    # a mu document: the D-K block of each part (peaks per iteration, best, why it stopped), as the
    # document gives them; the verdict names it
    d, _ = synthesized
    ctl = copy.deepcopy(d["controller.json"])
    ctl["preset"] = ctl["synthesis"]["method"] = "mu"
    peaks = [2.75, 2.5, 2.49]
    ctl["synthesis"]["forward"]["dk"] = {"iterations": [{"mu_peak": p, "gamma": p} for p in peaks], "best": 2,
                                         "stop": "the mu peak stopped falling", "dscale_order": 2}
    html = render_report({**d, "controller.json": ctl}, {})
    text = section_text(html, "controller", "analysis")
    assert "The mu (D-K iteration) controller (preset mu" in text and "the D-K iteration's best controller" in text
    assert "D-K iterationmu peak (robust performance) per iterationbeststopped" in text
    assert "forward2.75, 2.5, 2.492the mu peak stopped falling" in text
    assert verdict({**d, "controller.json": ctl}).startswith("The mu (D-K iteration) controller is nominally stable")
    ctl["nominal_forward_loop_max_pole_modulus"] = 1.02
    bad = _without(d, "analysis.json")
    bad["controller.json"] = ctl
    assert verdict(bad).startswith("The mu (D-K iteration) controller is NOT nominally stable")


def test_comparison_table(synthesized, docs):
    # truth: the rows given; rendered in the controller's section as a table, values escaped, a
    # note in place of the numbers, extra keys as columns; without rows no table
    d, _ = synthesized
    rows = [{"controller": "cascade derived", "mu_upper": 0.412, "mu_lower": 0.405, "robust_margin": 2.43,
             "overshoot": 0.031, "settling_time": 3.21, "peak_u": 21.7, "order": 23, "twin": "yes / yes"},
            {"controller": "cascade paper", "note": "not designable: <b>no</b>"},
            {"controller": "hinf", "mu_upper": np.float64(0.2), "mu_lower": 0.19, "robust_margin": 5.0,
             "overshoot": 0.0, "settling_time": None, "peak_u": 9.5, "order": 9}]
    html = render_report(d, {}, comparison=rows)
    text = section_text(html, "controller", "analysis")
    assert 'id="comparison"' in html and "The cascade and the synthesised controllers on the same models" in text
    table = text[text.index("controllermu peak upper / lower"):]
    assert table.startswith("controllermu peak upper / lowerrobust marginovershootsettling timepeak |u|ordertwin")
    assert "cascade derived0.412 / 0.4052.43 3.1 % 3.21 s 21.723 yes / yes" in table
    assert "cascade papernot designable: <b>no</b>" in table and "<b>no</b>" not in html  # escaped
    assert "hinf0.2 / 0.195 0 % - 9.59" in table
    assert 'id="comparison"' not in render_report(d, {}) and 'id="comparison"' not in render_report(docs, {})
    with pytest.raises(InputError, match="comparison: each row must be a mapping"):
        render_report(d, {}, comparison=[["hinf", 0.2]])


def test_anti_windup_demonstration_in_the_time_responses(synthesized):
    # truth: windup_demonstration's own runs of the synthesised controller, placed in analysis.json
    # as the CLI places them; the table and the figure sit in the time-response section
    from sysid.report.html import ANTI_WINDUP_FIGURE
    from sysid.synthesis import windup_demonstration

    d, s = synthesized
    demo = windup_demonstration(s, overdrive=(1.02,), seconds=8.0)
    a = {**d["analysis.json"], "anti_windup": demo.to_dict()}
    png = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg==")
    html = render_report({**d, "analysis.json": a}, {ANTI_WINDUP_FIGURE: png})
    time_section = html[html.index('<section id="time">'):]
    time_section = time_section[:time_section.index("</section>")]
    text = " ".join(Page(time_section).all_text.split())
    assert f"Anti-windup under saturation ({demo.anti_windup})" in text
    assert f"({demo.linear_step_limit:.3g} rad)" in text and "the synthesised controller's observer-based anti-windup" in text
    sc = demo.scenarios[0]
    for label, r in (("on", sc.on), ("off", sc.off)):
        outcome = "bounded" if r.bounded else "diverged"
        assert f"{sc.overdrive:g} × ({sc.step:.3g} rad){label}{outcome}" in text, text
    assert ANTI_WINDUP_FIGURE in Page(time_section).images
    assert "Anti-windup under saturation" not in render_report(d, {})


def test_the_design_allowance_and_whether_the_design_meets_it(synthesized):
    # truth: controller.json's design_uncertainty (asked, achieved, the design's own robust-stability
    # mu for it); mu >= 1 says the allowance is not met, mu < 1 that it is
    d, _ = synthesized
    du = d["controller.json"]["synthesis"]["derivation"]["design_uncertainty"]
    for mu, says in ((2.5, "above 1, so the allowance is a design target the controller does not meet"),
                     (0.8, "the controller is robustly stable for the whole allowance")):
        ctl = copy.deepcopy(d["controller.json"])
        ctl["synthesis"]["derivation"]["design_uncertainty"]["robust_stability_mu"] = mu
        text = section_text(render_report({**d, "controller.json": ctl}, {}), "controller", "analysis")
        a = du["achieved"]
        assert (f"up to {a['delay_samples']:g} samples of extra delay with a gain within 1 ± {a['gain_spread']:g}"
                in text), text
        assert f"robust-stability mu for it is {mu:g}: {says}" in text

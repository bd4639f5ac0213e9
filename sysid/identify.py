"""The identification stage of the workbench: which model is fitted on which logs.

From a :class:`~sysid.data.Dataset`:

- ``balance`` logs: the tilt model, ARMAX ``u -> phi_dot`` (paper: na = nb = nc = 7, nk = 3),
  and the wheel model, BJ ``phi_dot -> theta_dot`` (paper: nb = 3, nc = 3, nd = 3, nf = 7, nk = 1);
  and the motor model, first-order ``u -> theta_dot`` with an estimated delay (what the
  ``"derived"`` controller design uses for the ``theta_dot`` loop; see
  :mod:`sysid.design.presets`);
- ``yaw`` logs: first-order process models ``theta1_u1`` (``u1 -> theta1_dot``),
  ``theta2_u2`` (``u2 -> theta2_dot``) and one two-input fit
  ``theta1_dot, theta2_dot -> psi_dot`` giving ``psi_theta1`` and ``psi_theta2``.

The signal levels of the balance logs (standard deviations of ``u``, ``phi_dot`` and
``theta_dot`` after detrending) are kept for the design's Bryson weights.  What the logs do not
support is skipped with the reason.  Every fitted model is validated
on its estimation data (one-step fit, residual tests).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import DataError, InputError
from .estimate import PEMOptions, armax, bj, process_model
from .models import PolynomialModel, ProcessModel
from .validate import compare, resid

__all__ = ["IdentifyOptions", "Identification", "identify", "load_models", "load_models_from_identification",
           "load_signal_levels", "signal_levels",
           "validate_models", "UncertaintyOptions",
           "model_weights", "weights_document"]


@dataclass(frozen=True)
class IdentifyOptions:
    """Orders and search options of the identification stage (the paper's orders by default).

    Attributes
    ----------
    armax : (na, nb, nc, nk)
    bj : (nb, nc, nd, nf, nk)
    yaw_delay : float or "estimate"
        Input delay of the first-order yaw models, seconds.
    tilt_zero_at_one : bool
        Fit the tilt ARMAX with its known zero at z = 1 held fixed (``B = (1 - q^-1) B'``, still
        ARMAX(na, nb, nc, nk) with one constraint): a balancing robot's tilt rate returns to zero
        under a constant duty.  Default True; False fits every coefficient freely.
    motor_delay : float or "estimate"
        Input delay of the ``u -> theta_dot`` motor model, seconds (default: estimated on whole
        samples up to 50 ms).
    detrend : {"constant", "linear", "none"}
        What is removed from every signal of every segment before fitting.  Default ``"none"``:
        the fits estimate a constant offset per segment jointly with the model instead
        (``pem.offsets="estimate"``; gyro biases and operating points are not dynamics), which
        costs no accuracy, whereas a short closed-loop segment's mean is partly response
        (``"constant"``, MATLAB's ``detrend(data, 0)``, is kept for those who want it).
        Fit % and the signal levels are computed on each segment's deviations from its mean.
    pem : PEMOptions
        Search options (default ``PEMOptions(offsets="estimate")``).
    """

    armax: tuple = (7, 7, 7, 3)
    bj: tuple = (3, 3, 3, 7, 1)
    yaw_delay: object = 0.0
    tilt_zero_at_one: bool = True
    motor_delay: object = "estimate"
    detrend: str = "none"
    pem: PEMOptions = field(default_factory=lambda: PEMOptions(offsets="estimate"))

    def __post_init__(self):
        from .errors import check_choice

        check_choice("detrend", self.detrend, ("constant", "linear", "none"))
        if len(self.armax) != 4 or len(self.bj) != 5:
            raise InputError(f"armax needs (na, nb, nc, nk) and bj (nb, nc, nd, nf, nk); got {self.armax}, {self.bj}")

    def to_dict(self):
        return {"armax": list(self.armax), "bj": list(self.bj), "yaw_delay": self.yaw_delay,
                "tilt_zero_at_one": self.tilt_zero_at_one, "motor_delay": self.motor_delay, "detrend": self.detrend,
                "max_iter": self.pem.max_iter, "tol": self.pem.tol, "initial": self.pem.initial,
                "focus": self.pem.focus, "offsets": self.pem.offsets}


@dataclass(frozen=True)
class FittedModel:
    """One identified model with its validation on the estimation data."""

    key: str
    label: str
    result: object
    fit_1step: float
    fit_sim: float | None
    verdict: str
    files: tuple
    refit: object = None  # the fitting function for refits on single logs (warm-started from ``result``)


@dataclass(frozen=True)
class Identification:
    """All models identified from a dataset, and what was skipped."""

    Ts: float
    fitted: tuple
    skipped: tuple
    options: IdentifyOptions
    levels: dict | None = None  # standard deviations of u, phi_dot, theta_dot in the balance logs

    def table(self):
        head = ("model", "structure", "signals", "N", "fit 1-step %", "fit sim %", "iter", "residuals")
        unconverged = []
        rows = []
        for f in self.fitted:
            r = f.result
            if hasattr(r, "spec"):
                o = r.model.orders
                struct = {"armax": f"ARMAX({o['na']},{o['nb']},{o['nc']},{o['nk']})",
                          "bj": f"BJ({o['nb']},{o['nc']},{o['nd']},{o['nf']},{o['nk']})"}.get(r.spec.structure,
                                                                                           r.spec.structure)
                sig = f"{r.model.input_name} -> {r.model.output_name}"
            else:
                struct = "K/(Tp+1)"
                sig = f"{', '.join(r.model.input_names)} -> {r.model.output_name}"
            sim = "unstable" if f.fit_sim is None else f"{f.fit_sim:.1f}"
            done = r.termination.startswith("converged")
            if not done:
                unconverged.append(f"  {f.label}: the search did not converge ({r.termination}); the model is "
                                   "where it stopped")
            rows.append((f.label, struct, sig, str(r.n_samples), f"{f.fit_1step:.1f}", sim,
                         str(r.iterations) + ("" if done else "*"), f.verdict))
        if not rows:
            return "no models fitted"
        widths = [max(len(x[i]) for x in [head, *rows]) for i in range(len(head))]
        fmt = "  ".join(f"{{:<{w}}}" for w in widths)
        lines = [fmt.format(*head), fmt.format(*("-" * w for w in widths))] + [fmt.format(*r) for r in rows]
        lines.append("  iter: iterations of the search, restarts from models without a near pole-zero "
                     "cancellation included" + ("; * not converged:" if unconverged else ""))
        lines += unconverged
        for f in self.fitted:
            r = f.result
            if hasattr(r, "K"):
                for i, name in enumerate(r.model.input_names):
                    lines.append(f"  {f.label}: {name}: K = {r.K[i]:.4g} +- {r.K_std[i]:.2g}, "
                                 f"T = {r.T[i]:.4g} +- {r.T_std[i]:.2g} s, delay {r.delay[i]:g} s")
        return "\n".join(lines)

    def to_dict(self):
        """The models.json document."""
        models = {}
        for f in self.fitted:
            r = f.result
            if f.key in ("tilt", "wheel"):
                d = r.to_dict()
                d.update(fit_percent=f.fit_1step, fit_simulation_percent=f.fit_sim, residuals=f.verdict,
                         files=list(f.files))
                models[f.key] = d
            elif f.key == "motor":
                e = r.model.entry(0, fit_percent=f.fit_1step)
                e.update(residuals=f.verdict, files=list(f.files), iterations=r.iterations)
                models["motor"] = e
            else:
                yaw = models.setdefault("yaw", {})
                names = ("psi_theta1", "psi_theta2") if f.key == "psi" else (f.key,)
                for i, name in enumerate(names):
                    e = r.model.entry(i, fit_percent=f.fit_1step)
                    e.update(residuals=f.verdict, files=list(f.files), iterations=r.iterations)
                    if f.key == "psi":
                        e["joint_fit"] = "theta1_dot, theta2_dot -> psi_dot (one two-input fit)"
                        e["covariance_joint"] = r.model.cov.tolist() if r.model.cov is not None else None
                    yaw[name] = e
        return {"Ts": self.Ts, "models": models, "skipped": [{"model": m, "reason": why} for m, why in self.skipped],
                "signal_levels": self.levels, "options": self.options.to_dict()}


def _validate(result, data):
    """Fit % (1-step, simulation) and the residual verdict, all on the same data (``data``)."""
    c = compare(result.model, data, horizon=1)
    r = resid(result.model, data)
    try:
        sim = float(np.mean(compare(result.model, data, horizon=np.inf).fits))
    except InputError:  # an unstable model is not simulated
        sim = None
    return float(np.mean(c.fits)), sim, r.verdict


def _warm_refit(fit, result, pem):
    """The refit on single logs: from ``result`` without restarts for polynomial models (a warm
    start, as MATLAB's ``pem(data, sys)``), ``fit`` itself for the fast first-order fits."""
    if not hasattr(result, "start_parameters"):
        return fit
    start = result.start_parameters()
    return lambda d: fit(d, theta0=start, options=replace(pem, restarts=0))


def identify(dataset, *, options=None):
    """Fit every model the dataset supports.

    Parameters
    ----------
    dataset : Dataset
    options : IdentifyOptions, optional

    Returns
    -------
    Identification

    Raises
    ------
    DataError
        A model's logs exist but cannot support it (too short, no excitation, ...);
        the message names the files.
    """
    o = options or IdentifyOptions()
    fitted, skipped = [], []
    kinds = dataset.experiments()

    def _absent(kind):
        short = [lg.path for lg in dataset.logs if lg.experiment == kind]
        return (f"{kind} log too short ({', '.join(short)}: no segment long enough to use)" if short
                else f"no {kind} logs")

    def files(kind):
        return tuple(lg.path for lg in dataset.logs if lg.experiment == kind and any(s.used for s in lg.segments))

    def run(key, label, kind, fit, data):
        try:
            _check_signals(data)  # on the logged values: detrended, a constant would read as 0
            result = fit(data if o.detrend == "none" else data.detrend(o.detrend))
            f1, fs, verdict = _validate(result, deviations(data, o.detrend))
        except InputError as exc:
            raise type(exc)(f"{label} model from {', '.join(files(kind))}: {exc}") from None
        fitted.append(FittedModel(key, label, result, f1, fs, verdict, files(kind), _warm_refit(fit, result, o.pem)))

    if "balance" in kinds:
        na, nb, nc, nk = o.armax
        factor = (1.0, -1.0) if o.tilt_zero_at_one else None
        run("tilt", "tilt", "balance",
            lambda d, theta0=None, options=o.pem: armax(d, na=na, nb=nb, nc=nc, nk=nk, b_factor=factor,
                                                        options=options, theta0=theta0),
            dataset.select(inputs="u", outputs="phi_dot", experiment="balance"))
        bnb, bnc, bnd, bnf, bnk = o.bj
        run("wheel", "wheel", "balance",
            lambda d, theta0=None, options=o.pem: bj(d, nb=bnb, nc=bnc, nd=bnd, nf=bnf, nk=bnk, options=options,
                                                     theta0=theta0),
            dataset.select(inputs="phi_dot", outputs="theta_dot", experiment="balance"))
        run("motor", "motor", "balance", lambda d: process_model(d, delay=o.motor_delay, options=o.pem),
            dataset.select(inputs="u", outputs="theta_dot", experiment="balance"))
        levels = signal_levels(dataset, detrend=o.detrend)
    else:
        why = _absent("balance")
        skipped += [("tilt", why), ("wheel", why), ("motor", why)]
        levels = None
    if "yaw" in kinds:
        def pm(d):
            return process_model(d, delay=o.yaw_delay, options=o.pem)

        run("theta1_u1", "theta1_u1", "yaw", pm, dataset.select(inputs="u1", outputs="theta1_dot", experiment="yaw"))
        run("theta2_u2", "theta2_u2", "yaw", pm, dataset.select(inputs="u2", outputs="theta2_dot", experiment="yaw"))
        run("psi", "psi_theta1,2", "yaw", pm,
            dataset.select(inputs=["theta1_dot", "theta2_dot"], outputs="psi_dot", experiment="yaw"))
    else:
        skipped += [("yaw", _absent("yaw"))]
    return Identification(dataset.Ts, tuple(fitted), tuple(skipped), o, levels)


PLAUSIBLE_MAGNITUDE = (1e-100, 1e100)
"""Largest absolute value a logged signal may have, in its own units: outside it the squares the
estimators form over- or underflow (a log multiplied by 1e200 or 1e-300 is a unit or scale error,
not data)."""


def _check_signals(data):
    """Refuse a signal that is constant in every segment (naming its logged value(s)), or whose
    magnitude is outside :data:`PLAUSIBLE_MAGNITUDE`.

    Detrending turns a constant signal into zeros, and the estimators' own check (which sees only
    what they fit) would report it as constant 0 instead of the level the log holds.
    """
    for arrays, names in ((data.outputs, data.output_names), (data.inputs, data.input_names)):
        for j, name in enumerate(names):
            columns = [a[:, j] for a in arrays if len(a)]
            peak = max((float(np.max(np.abs(c))) for c in columns), default=0.0)
            if peak > PLAUSIBLE_MAGNITUDE[1] or 0 < peak < PLAUSIBLE_MAGNITUDE[0]:
                raise DataError(f"signal {name!r} reaches {peak:.3g}: not a plausible magnitude (check the "
                                "log's units or the schema's scale)")
            if columns and all(np.ptp(c) == 0 for c in columns):
                levels = sorted({float(c[0]) for c in columns})
                value = (f"{levels[0]:g}" if len(levels) == 1 else
                         f"in every segment, at levels from {levels[0]:g} to {levels[-1]:g}")
                raise DataError(f"signal {name!r} is constant ({value}): nothing to identify")


def deviations(data, detrend):
    """``data`` as fit % and signal levels see it: each segment's deviations from its mean (or from
    its linear trend with ``detrend="linear"``), whatever the fits removed or estimated."""
    return data.detrend("linear" if detrend == "linear" else "constant")


def signal_levels(dataset, *, detrend="none"):
    """Standard deviations of ``u`` (duty), ``phi_dot`` and ``theta_dot`` (rad/s) over the balance logs.

    Deviations of each segment from its mean (:func:`deviations`); the deviation pools every segment.
    """
    d = deviations(dataset.select(inputs="u", outputs=["phi_dot", "theta_dot"], experiment="balance"), detrend)
    u = np.concatenate([a[:, 0] for a in d.inputs])
    y = np.vstack(d.outputs)
    return {"u": float(np.std(u)), "phi_dot": float(np.std(y[:, 0])), "theta_dot": float(np.std(y[:, 1]))}


def load_models_from_identification(ident):
    """The model objects of an :class:`Identification`, keyed as :func:`load_models` keys them."""
    return {f.key: f.result.model for f in ident.fitted}


def _read_models_json(path):
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(doc, dict) or "models" not in doc:
        raise InputError(f"{path}: expected a models.json with a 'models' key")
    return doc


def load_models(path):
    """Read a models.json: ``{"tilt": PolynomialModel, "wheel": ..., "theta1_u1": ProcessModel, ...}``."""
    doc = _read_models_json(path)
    out = {}
    m = doc["models"]
    for key in ("tilt", "wheel"):
        if key in m:
            out[key] = PolynomialModel.from_dict(m[key])
    if "motor" in m:
        out["motor"] = ProcessModel.from_dict(m["motor"])
    yaw = m.get("yaw", {})
    for key in ("theta1_u1", "theta2_u2"):
        if key in yaw:
            out[key] = ProcessModel.from_dict(yaw[key])
    if "psi_theta1" in yaw and "psi_theta2" in yaw:
        a, b = yaw["psi_theta1"], yaw["psi_theta2"]
        cov = a.get("covariance_joint")
        out["psi"] = ProcessModel(K=(a["K"], b["K"]), T=(a["T"], b["T"]), delay=(a["delay"], b["delay"]),
                                  Ts=a["Ts"], noise_variance=a.get("noise_variance", 0.0),
                                  cov=None if cov is None else np.asarray(cov),
                                  input_names=(a["input"], b["input"]), output_name=a["output"])
    return out


def load_signal_levels(path):
    """The ``signal_levels`` of a models.json (None when it has none, e.g. no balance logs)."""
    return _read_models_json(path).get("signal_levels")


_SIGNALS = {"tilt": ("u", "phi_dot", "balance"), "wheel": ("phi_dot", "theta_dot", "balance"),
            "motor": ("u", "theta_dot", "balance"),
            "theta1_u1": ("u1", "theta1_dot", "yaw"), "theta2_u2": ("u2", "theta2_dot", "yaw"),
            "psi": (["theta1_dot", "theta2_dot"], "psi_dot", "yaw")}


def validate_models(models, dataset, *, detrend="none"):
    """Fit % (1-step and simulation) and residual verdicts of saved models on (new) logs.

    Returns
    -------
    list of dict
        One row per model that the dataset has logs for.
    """
    rows = []
    kinds = dataset.experiments()
    for key, model in models.items():
        ins, out, kind = _SIGNALS[key]
        if kind not in kinds:
            rows.append({"model": key, "skipped": f"no {kind} logs"})
            continue
        data = deviations(dataset.select(inputs=ins, outputs=out, experiment=kind), detrend)
        f1 = compare(model, data, horizon=1).fit
        try:
            fs = compare(model, data, horizon=np.inf).fit
        except InputError:
            fs = None
        rows.append({"model": key, "N": data.N, "fit_1step": f1, "fit_simulation": fs,
                     "residuals": resid(model, data).verdict})
    return rows


@dataclass(frozen=True)
class UncertaintyOptions:
    """Options of the uncertainty stage (see :mod:`sysid.uncertainty`).

    Attributes
    ----------
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    kind : {"multiplicative", "additive"}
    confidence : float
    n_samples : int
    seed : int
    refits : bool
        Also fit every model on each log separately when there are several logs of its kind,
        or on each segment of a single log; only data sets with at least ``min_refit_samples``
        used samples are refitted.
    min_refit_samples : int
    structure : bool
        Add the structural part: a model error model fitted to each model's residuals on its
        estimation data (:func:`sysid.uncertainty.model_error_model`).  False: the parameter
        spread alone, as before.
    error_criterion : {"bic", "aic"}
        Order selection of the model error model.
    """

    order: int = 2
    domain: str = "continuous"
    kind: str = "multiplicative"
    confidence: float = 0.95
    n_samples: int = 200
    seed: int = 0
    refits: bool = True
    min_refit_samples: int = 2000
    structure: bool = True
    error_criterion: str = "bic"

    def __post_init__(self):
        from .errors import check_choice

        check_choice("error_criterion", self.error_criterion, ("bic", "aic"))

    def to_dict(self):
        return dict(order=self.order, domain=self.domain, kind=self.kind, confidence=self.confidence,
                    n_samples=self.n_samples, seed=self.seed, refits=self.refits,
                    min_refit_samples=self.min_refit_samples, structure=self.structure,
                    error_criterion=self.error_criterion)


def _refit_units(dataset, ins, outp, kind, files, min_samples):
    """The separate data sets for refits: each log when there are several, else each long segment."""
    if len(files) > 1:
        units = [dataset.select(inputs=ins, outputs=outp, experiment=kind, source=path) for path in files]
    else:
        whole = dataset.select(inputs=ins, outputs=outp, experiment=kind)
        units = [whole.experiment(i) for i in range(whole.n_experiments)] if whole.n_experiments > 1 else []
    return [u for u in units if u.N >= min_samples]


def model_weights(ident, dataset, *, options=None):
    """Uncertainty weights of every identified model.

    Each weight covers the parameter spread (sampled parameters, refits) plus, with
    ``options.structure``, the structural error that a model error model finds in the model's
    residuals on its estimation data (the same logs, signals and detrending as the fit).  A model
    whose residuals cannot be modelled (an unstable predictor, too few samples) keeps the
    variance part and says why in ``weight.structure["skipped"]``.

    Returns
    -------
    dict
        ``key -> (UncertaintyWeight, errors, n_refits)`` with keys ``tilt``, ``wheel``, ``motor``,
        ``theta1_u1``, ``theta2_u2``, ``psi_theta1``, ``psi_theta2``.
    """

    from .uncertainty import model_error_model, uncertainty

    o = options or UncertaintyOptions()
    detrend = ident.options.detrend
    out = {}
    for f in ident.fitted:
        ins, outp, kind = _SIGNALS[f.key]
        refits = []
        if o.refits:
            for data in _refit_units(dataset, ins, outp, kind, f.files, o.min_refit_samples):
                if detrend != "none":
                    data = data.detrend(detrend)
                try:
                    refits.append(f.refit(data))
                except InputError:
                    continue  # a log too poor to fit alone does not enter the spread
        mem, skipped = None, None
        if o.structure:
            data = dataset.select(inputs=ins, outputs=outp, experiment=kind)
            if detrend != "none":
                data = data.detrend(detrend)
            try:
                mem = model_error_model(f.result, data, criterion=o.error_criterion)
            except InputError as exc:  # the variance part stands alone; the reason is reported
                skipped = str(exc)
        inputs = [0, 1] if f.key == "psi" else [0]
        for i in inputs:
            key = {"psi": ("psi_theta1", "psi_theta2")[i]}.get(f.key, f.key)
            w, errs = uncertainty(f.result, refits=refits, model_error=mem, order=o.order, domain=o.domain,
                                  kind=o.kind, confidence=o.confidence, n_samples=o.n_samples, seed=o.seed,
                                  input=i)
            if skipped is not None:
                w = replace(w, structure={"skipped": skipped})
            out[key] = (w, errs, len(refits))
    return out


def weights_document(weights, options):
    """The uncertainty.json document, keyed like models.json."""
    models = {}
    for key, (w, _, _) in weights.items():
        d = w.to_dict()
        if key in ("tilt", "wheel", "motor"):
            models[key] = d
        else:
            models.setdefault("yaw", {})[key] = d
    return {"models": models, "options": options.to_dict()}

"""models.json: the document the identification stage writes, and reading it back.

The document (:func:`models_document`)::

    {"Ts": 0.005,
     "models": {"tilt": {...}, "wheel": {...}, "motor": {...},
                "yaw": {"theta1_u1": {...}, "theta2_u2": {...}, "psi_theta1": {...}, "psi_theta2": {...}}},
     "skipped": [{"model": "yaw", "reason": "no yaw logs"}, ...],
     "signal_levels": {"u": ..., "phi_dot": ..., "theta_dot": ...},
     "options": {...}}

Where each model stands and what it is come from :data:`sysid.model_table.MODEL_TABLE`: a
polynomial model is its :meth:`~sysid.models.PolynomialModel.to_dict`, a process model one
:meth:`~sysid.models.ProcessModel.entry` per input (a joint fit of several inputs adds its joint
covariance to each), both with their validation on the estimation data.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model_table import MODEL_TABLE
from ..models import PolynomialModel, ProcessModel
from .jsondoc import (
    DocumentError,
    describe,
    integer,
    mapping,
    matrix,
    number,
    numbers,
    read_json,
    text,
)

__all__ = [
    "MAX_COEFFICIENTS",
    "MAX_DELAY_SAMPLES",
    "load_models",
    "load_models_from_identification",
    "load_signal_levels",
    "load_terminations",
    "models_document",
    "read_models_document",
]

_COUNT = {2: "two", 3: "three"}


def _entries(fitted):
    """The models.json entries of one :class:`~sysid.identify.FittedModel`: entry name -> dict."""
    row, r = fitted.row, fitted.result
    validation = {"residuals": fitted.verdict, "files": list(fitted.files)}
    if row.polynomial:
        d = r.to_dict()
        d.update(fit_percent=fitted.fit_1step, fit_simulation_percent=fitted.fit_sim, **validation)
        return {row.entries[0]: d}
    out = {}
    for i, name in enumerate(row.entries):
        e = r.model.entry(i, fit_percent=fitted.fit_1step)
        e.update(**validation, iterations=r.iterations)
        if len(row.entries) > 1:
            e["joint_fit"] = f"{row.signals} (one {_COUNT.get(len(row.entries), len(row.entries))}-input fit)"
            e["covariance_joint"] = r.model.cov.tolist() if r.model.cov is not None else None
        out[name] = e
    return out


def models_document(ident):
    """The models.json document of an :class:`~sysid.identify.Identification`."""
    models = {}
    for f in ident.fitted:
        f.row.section(models, create=True).update(_entries(f))
    return {"Ts": ident.Ts, "models": models, "skipped": [s.to_dict() for s in ident.skipped],
            "signal_levels": ident.levels, "options": ident.options.to_dict()}


MAX_DELAY_SAMPLES = 200
"""Longest input delay of a process model read from a models.json, in samples (identify's own
grid stops at 50 ms; each sample of delay is a state of the design and of the simulation)."""
MAX_COEFFICIENTS = 200
"""Most coefficients of one polynomial of a models.json model (identify's orders are at most 30; as the
longest delay, each coefficient is a state of the design)."""
TS_RANGE = (1e-6, 10.0)
"""The sampling intervals a models.json may have (as identify's --Ts)."""
WHAT = "a models.json written by identify"
_POLY_STRUCTURES = ("arx", "armax", "oe", "bj", "poly")
_NAME = re.compile(r"([abcdf])([1-9][0-9]*)")


_POLY_KEYS = frozenset(("structure", "input", "output", "Ts", "nk", "orders", "A", "B", "C", "D", "F",
                        "noise_variance", "parameters", "fit_percent", "fit_simulation_percent", "loss", "fpe", "aic",
                        "bic", "n_samples", "iterations", "termination", "condition_number", "initial", "focus",
                        "fixed_factor_B", "residuals", "files"))
_PROCESS_KEYS = frozenset(("structure", "input", "output", "K", "T", "K_std", "T_std", "delay", "Ts",
                           "noise_variance", "fit_percent", "residuals", "files", "iterations", "joint_fit",
                           "covariance_joint"))
_TOP_KEYS = frozenset(("Ts", "models", "skipped", "signal_levels", "options"))


def _unknown_keys(path, where, d, known):
    """A key the document does not have (a typo such as 'dealy' would otherwise leave its default)."""
    for key in d:
        if key not in known:
            close = [k for k in sorted(known) if k.lower() == key.lower()] or \
                difflib.get_close_matches(key, sorted(known), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise DocumentError(path, f"{where}.{key}" if where else key,
                                f"is not a key of a models.json {'entry' if where else 'document'}{hint}")


def _same_ts(a, b):
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b))


class _Checker:
    """The checks of one models.json document (the file named in every message)."""

    def __init__(self, path, doc):
        self.path, self.doc = path, doc

    def fail(self, where, message):
        raise DocumentError(self.path, where, message)

    def number(self, d, key, where, **kw):
        if key not in d:
            self.fail(where, "is missing")
        return number(d[key], f"{where}.{key}", path=self.path, **kw)

    def ts(self):
        d = self.doc
        if "Ts" not in d:
            self.fail("Ts", "is missing (the sampling interval of the models, seconds)")
        return number(d["Ts"], "Ts", path=self.path, low=TS_RANGE[0], high=TS_RANGE[1])

    def entry_ts(self, e, where):
        return self.number(e, "Ts", where, low=TS_RANGE[0], high=TS_RANGE[1])

    def signals(self, e, where, row, i):
        """The entry's input and output names must be the row's (``i``: which input)."""
        for key, want in (("input", row.inputs[i]), ("output", row.output)):
            if key in e and text(e[key], f"{where}.{key}", path=self.path) != want:
                self.fail(f"{where}.{key}", f"is {e[key]!r}; the {row.label} model is {row.signals}")

    def polynomial(self, e, where, row):
        mapping(e, where, path=self.path)
        _unknown_keys(self.path, where, e, _POLY_KEYS)
        for key in ("A", "B", "C", "D", "F", "Ts", "noise_variance"):
            if key not in e:
                self.fail(where, f"lacks the key {key!r} (a polynomial model has A, B, C, D, F, Ts, noise_variance)")
        if "structure" in e:
            text(e["structure"], f"{where}.structure", path=self.path, choices=_POLY_STRUCTURES)
        self.signals(e, where, row, 0)
        polys = {k: numbers(e[k], f"{where}.{k}", path=self.path, max_len=MAX_COEFFICIENTS) for k in "ABCDF"}
        for k in "ACDF":
            if polys[k][0] != 1.0:
                self.fail(f"{where}.{k}[0]", f"must be 1 (the polynomial is monic), got {polys[k][0]!r}")
        B = polys["B"]
        if not np.any(B):
            self.fail(f"{where}.B", "is all zero (the model has no input response)")
        nk = int(np.flatnonzero(B)[0])
        if "nk" in e and integer(e["nk"], f"{where}.nk", path=self.path, low=0) != nk:
            self.fail(f"{where}.nk", f"is {e['nk']!r} but B starts with {nk} zero(s): the delay nk is B's leading "
                                     f"zeros")
        orders = {"na": len(polys["A"]) - 1, "nb": len(B) - nk, "nc": len(polys["C"]) - 1,
                  "nd": len(polys["D"]) - 1, "nf": len(polys["F"]) - 1, "nk": nk}
        if "orders" in e:
            given = mapping(e["orders"], f"{where}.orders", path=self.path)
            for k, v in given.items():
                if k not in orders:
                    self.fail(f"{where}.orders.{k}", "is not an order (na, nb, nc, nd, nf, nk)")
                if integer(v, f"{where}.orders.{k}", path=self.path, low=0) != orders[k]:
                    self.fail(f"{where}.orders.{k}", f"is {v!r} but the polynomials give {orders[k]}")
        noise = self.number(e, "noise_variance", where, low=0.0)
        Ts = self.entry_ts(e, where)
        par = e.get("parameters")
        names, cov = (), None
        if par is not None:
            mapping(par, f"{where}.parameters", path=self.path)
            raw = par.get("names", [])
            if not isinstance(raw, list):
                self.fail(f"{where}.parameters.names", f"must be an array of names, got {describe(raw)}")
            names = tuple(text(n, f"{where}.parameters.names[{i}]", path=self.path) for i, n in enumerate(raw))
            if len(set(names)) != len(names):
                self.fail(f"{where}.parameters.names", "names a parameter twice")
            length = {"a": len(polys["A"]) - 1, "b": len(B) - nk, "c": len(polys["C"]) - 1,
                      "d": len(polys["D"]) - 1, "f": len(polys["F"]) - 1}
            for i, n in enumerate(names):
                m = _NAME.fullmatch(n)
                if m is None or int(m.group(2)) > length[m.group(1)]:
                    self.fail(f"{where}.parameters.names[{i}]", f"is {n!r}, not a coefficient of the polynomials "
                                                              f"(a1..a{length['a']}, b1..b{length['b']}, ...)")
            if par.get("values") is not None:
                values = numbers(par["values"], f"{where}.parameters.values", path=self.path, min_len=0)
                if len(values) != len(names):
                    self.fail(f"{where}.parameters.values", f"has {len(values)} values for {len(names)} names")
                coef = np.array([polys[n[0].upper()][int(n[1:]) + (nk - 1 if n[0] == "b" else 0)] for n in names])
                bad = np.flatnonzero(~np.isclose(values, coef, rtol=1e-9, atol=1e-12))
                if len(bad):
                    j = int(bad[0])
                    self.fail(f"{where}.parameters.values[{j}]",
                              f"is {float(values[j])!r} but {names[j]} of the polynomials is {float(coef[j])!r} "
                              "(the values must be the polynomials' coefficients)")
            if par.get("covariance") is not None:
                cov = self.covariance(par["covariance"], f"{where}.parameters.covariance", len(names))
        model = PolynomialModel(A=polys["A"], B=B, C=polys["C"], D=polys["D"], F=polys["F"], Ts=Ts,
                                noise_variance=noise, structure=e.get("structure", "poly"), parameter_names=names,
                                cov=cov, input_name=e.get("input", row.inputs[0]),
                                output_name=e.get("output", row.output))
        return model

    def covariance(self, value, where, n):
        c = matrix(value, where, path=self.path, shape=(n, n))
        if not np.allclose(c, c.T, rtol=1e-6, atol=1e-300):
            self.fail(where, "is not symmetric")
        if np.any(np.diag(c) < 0):
            self.fail(f"{where}[{int(np.flatnonzero(np.diag(c) < 0)[0])}]", "has a negative variance on its diagonal")
        return c

    def process(self, entries, where, row):
        Ks, Ts_, delays, stds = [], [], [], []
        Ts = None
        for i, (w, e) in enumerate(zip(where, entries)):
            mapping(e, w, path=self.path)
            _unknown_keys(self.path, w, e, _PROCESS_KEYS)
            if e.get("structure", "process_first_order") != "process_first_order":
                self.fail(f"{w}.structure", f"must be 'process_first_order' (the {row.label} model is K/(Tp+1)), "
                                            f"got {describe(e['structure'])}")
            self.signals(e, w, row, i)
            for key in ("K", "T", "delay", "Ts"):
                if key not in e:
                    self.fail(w, f"lacks the key {key!r} (a process model has K, T, delay, Ts)")
            Ks.append(self.number(e, "K", w))
            Ts_.append(self.number(e, "T", w, low=0.0, low_open=True))
            ts = self.entry_ts(e, w)
            Ts = ts if Ts is None else Ts
            d = self.number(e, "delay", w, low=0.0) if "delay" in e else 0.0
            if d > MAX_DELAY_SAMPLES * ts:
                self.fail(f"{w}.delay", f"is {d:g} s, more than {MAX_DELAY_SAMPLES} samples "
                                        f"({MAX_DELAY_SAMPLES * ts:g} s at Ts = {ts:g} s): not an actuation delay of a "
                                        "balancing robot")
            delays.append(d)
            stds.append([None if e.get(k) is None else self.number(e, k, w, low=0.0, allow_nan=True)
                         for k in ("K_std", "T_std")])
        noises = [self.number(e, "noise_variance", w, low=0.0) if "noise_variance" in e else 0.0
                  for w, e in zip(where, entries)]
        if len(set(noises)) > 1:
            self.fail(where[1] + ".noise_variance", f"is {noises[1]!r} but {where[0]}.noise_variance is {noises[0]!r} "
                                                    "(one joint fit has one noise variance)")
        if len(entries) > 1:
            cj = entries[0].get("covariance_joint")
            cov = None if cj is None else self.covariance(cj, f"{where[0]}.covariance_joint", 2 * len(entries))
        else:
            s = stds[0]
            cov = None if any(v is None or np.isnan(v) for v in s) else np.diag([s[0] ** 2, s[1] ** 2])
        names = tuple(e.get("input", row.inputs[i]) for i, e in enumerate(entries))
        return ProcessModel(K=tuple(Ks), T=tuple(Ts_), delay=tuple(delays), Ts=Ts, noise_variance=noises[0], cov=cov,
                            input_names=names, output_name=entries[0].get("output", row.output))

    def models(self):
        """key -> model of every model the document holds, checked; one Ts for all of them."""
        Ts = self.ts()
        models = self.doc["models"]
        known = {}
        for row in MODEL_TABLE.values():
            for name in row.entries:
                known[name if row.group is None else f"{row.group}.{name}"] = row
        groups = {row.group for row in MODEL_TABLE.values() if row.group}
        listed = ", ".join(known)
        for key, value in models.items():
            if key in groups:
                mapping(value, f"models.{key}", path=self.path)
                for sub in value:
                    if f"{key}.{sub}" not in known:
                        self.fail(f"models.{key}.{sub}",
                                  f"is not a model of the workbench (models.json holds {listed})")
            elif key not in known:
                self.fail(f"models.{key}", f"is not a model of the workbench (models.json holds {listed})")
        out = {}
        for key, row in MODEL_TABLE.items():
            section = row.section(models)
            prefix = "models." if row.group is None else f"models.{row.group}."
            present = [name for name in row.entries if name in section]
            if not present:
                continue
            if len(present) != len(row.entries):
                missing = [prefix + n for n in row.entries if n not in section]
                self.fail(prefix + present[0], f"is one input of the joint {row.label} fit, but {', '.join(missing)} "
                                               "is missing")
            where = [prefix + n for n in row.entries]
            if row.polynomial:
                out[key] = self.polynomial(section[row.entries[0]], where[0], row)
            else:
                out[key] = self.process([section[n] for n in row.entries], where, row)
        odd = [(k, m.Ts) for k, m in out.items() if not _same_ts(m.Ts, Ts)]
        if odd:
            listed = ", ".join(f"{MODEL_TABLE[k].label} Ts = {ts:g} s" for k, ts in odd)
            raise InputError(f"{self.path}: the models do not share the document's Ts = {Ts:g} s ({listed}): models "
                             "of different sampling periods cannot be validated or designed together")
        return out

    def levels(self):
        lv = self.doc.get("signal_levels")
        if lv is None:
            return None
        mapping(lv, "signal_levels", path=self.path)
        return {k: (None if v is None else number(v, f"signal_levels.{k}", path=self.path, low=0.0, low_open=True))
                for k, v in lv.items()}


def read_models_document(path):
    """The models.json at ``path`` checked against its schema: ``(models, signal_levels, Ts)``
    (see :func:`load_models`).

    Raises
    ------
    InputError
        The file cannot be read or is not JSON (:func:`~sysid.io.jsondoc.read_json`), or a value is
        not what the document holds (a :class:`~sysid.io.jsondoc.DocumentError` naming its JSON
        path): numbers that are strings or booleans, values that are not finite or out of range
        (a negative variance, a time constant <= 0, a delay beyond :data:`MAX_DELAY_SAMPLES`), an
        ``nk`` or ``orders`` that the polynomials do not have, parameter values that are not the
        polynomials' coefficients, an unknown model, models whose Ts differ.
    """
    path = Path(path)
    doc = read_json(path, what=WHAT)
    if not isinstance(doc, dict) or "models" not in doc:
        raise InputError(f"{path}: expected a models.json with a 'models' key")
    if not isinstance(doc["models"], dict):
        raise InputError(f"{path}: not a models.json written by identify ('models' must be an object, got "
                         f"{describe(doc['models'])})")
    _unknown_keys(path, "", doc, _TOP_KEYS)
    check = _Checker(path, doc)
    models = check.models()
    return models, check.levels(), check.ts()


def load_models(path):
    """Read a models.json: ``{"tilt": PolynomialModel, "wheel": ..., "theta1_u1": ProcessModel, ...,
    "psi": ProcessModel (two inputs)}``, keyed as :data:`~sysid.model_table.MODEL_TABLE`; every value
    checked where it is read (:func:`read_models_document`)."""
    return read_models_document(path)[0]


def load_models_from_identification(ident):
    """The model objects of an :class:`~sysid.identify.Identification`, keyed as :func:`load_models` keys them."""
    return {f.key: f.result.model for f in ident.fitted}


def load_terminations(path):
    """key -> how each polynomial model's search ended (its ``termination`` in the models.json; for
    :func:`sysid.models.checks.design_blockers`); models without one are left out."""
    models = read_json(path, what=WHAT).get("models", {})
    out = {}
    for key, row in MODEL_TABLE.items():
        entry = row.section(models).get(row.entries[0]) if isinstance(models, dict) else None
        if isinstance(entry, dict) and isinstance(entry.get("termination"), str):
            out[key] = entry["termination"]
    return out


def load_signal_levels(path):
    """The ``signal_levels`` of a models.json (None when it has none, e.g. no balance logs)."""
    return read_models_document(path)[1]

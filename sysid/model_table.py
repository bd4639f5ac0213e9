"""The workbench's models, one row each: which signals of which logs, which structure, how it is
fitted and where models.json and uncertainty.json keep it.

Every stage that goes over "the models" reads this table: :func:`sysid.identify.identify` (what
to fit, and what is skipped without its logs), :func:`sysid.identify.validate_models`,
:func:`sysid.weights.model_weights` and :mod:`sysid.io.models_json` (the models.json document
and :func:`~sysid.io.models_json.load_models`).

=============  ==========================  =========  =========  ==========================
key            signals                     logs       structure  models.json entries
=============  ==========================  =========  =========  ==========================
``tilt``       ``u -> phi_dot``            balance    ARMAX      ``tilt``
``wheel``      ``phi_dot -> theta_dot``    balance    BJ         ``wheel``
``motor``      ``u -> theta_dot``          balance    K/(Tp+1)   ``motor``
``theta1_u1``  ``u1 -> theta1_dot``        yaw        K/(Tp+1)   ``yaw.theta1_u1``
``theta2_u2``  ``u2 -> theta2_dot``        yaw        K/(Tp+1)   ``yaw.theta2_u2``
``psi``        ``theta1_dot, theta2_dot    yaw        K/(Tp+1)   ``yaw.psi_theta1``,
               -> psi_dot``                                      ``yaw.psi_theta2``
=============  ==========================  =========  =========  ==========================

A model of several inputs is one joint fit with one models.json (and uncertainty.json) entry per
input.  The orders and delays come from :class:`sysid.identify.IdentifyOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .estimate import armax, bj, process_model

__all__ = ["ModelRow", "MODEL_TABLE", "ENTRY_ROWS"]


def _fit_tilt(o):
    """ARMAX ``o.armax``, with the tilt's known zero at z = 1 held fixed (``o.tilt_zero_at_one``)."""
    na, nb, nc, nk = o.armax
    factor = (1.0, -1.0) if o.tilt_zero_at_one else None
    return lambda d, *, theta0=None, pem=o.pem: armax(d, na=na, nb=nb, nc=nc, nk=nk, b_factor=factor, options=pem,
                                                      theta0=theta0)


def _fit_wheel(o):
    """BJ ``o.bj``."""
    nb, nc, nd, nf, nk = o.bj
    return lambda d, *, theta0=None, pem=o.pem: bj(d, nb=nb, nc=nc, nd=nd, nf=nf, nk=nk, options=pem, theta0=theta0)


def _fit_process(delay_option):
    """First-order process model(s) with the input delay of the option ``delay_option``."""
    def fitter(o):
        delay = getattr(o, delay_option)
        return lambda d, *, pem=o.pem: process_model(d, delay=delay, options=pem)
    return fitter


@dataclass(frozen=True)
class ModelRow:
    """One model of the workbench.

    Attributes
    ----------
    key : str
        Its name in the dict of models (:func:`sysid.io.models_json.load_models`).
    label : str
        Its name in printed tables and messages.
    inputs : tuple of str
    output : str
    experiment : {"balance", "yaw"}
        The logs it is fitted on.
    structure : {"armax", "bj", "process"}
    fitter : callable
        ``fitter(options)`` with :class:`~sysid.identify.IdentifyOptions` gives the fitting function
        ``f(data, *, pem=options.pem)`` (polynomial structures also take ``theta0``, a start).
    group : str or None
        The object of models.json's ``models`` (and uncertainty.json's) that holds its entries;
        None: ``models`` itself.  A missing group is skipped as a whole, under its name.
    entries : tuple of str
        Its entries in that object, one per input.
    """

    key: str
    label: str
    inputs: tuple
    output: str
    experiment: str
    structure: str
    fitter: Callable
    group: str | None
    entries: tuple

    @property
    def polynomial(self):
        """An ARMAX or BJ model (a :class:`~sysid.models.PolynomialModel`), else a process model."""
        return self.structure in ("armax", "bj")

    @property
    def signals(self):
        """``"u1, u2 -> y"``."""
        return f"{', '.join(self.inputs)} -> {self.output}"

    @property
    def skipped_as(self):
        """The name under which models.json lists it when its logs are missing: its group's, else its own."""
        return self.group or self.key

    def select(self, dataset, *, source=None):
        """Its input-output data from a :class:`~sysid.data.Dataset` (``source``: one file only)."""
        return dataset.select(inputs=self.inputs, outputs=self.output, experiment=self.experiment, source=source)

    def describe_structure(self, model):
        """``"ARMAX(7,7,7,3)"``, ``"BJ(3,3,3,7,1)"``, ``"K/(Tp+1)"`` of a fitted model."""
        if self.structure == "process":
            return "K/(Tp+1)"
        o = model.orders
        orders = (o.na, o.nb, o.nc, o.nk) if self.structure == "armax" else (o.nb, o.nc, o.nd, o.nf, o.nk)
        return f"{self.structure.upper()}({','.join(map(str, orders))})"

    def section(self, models, *, create=False):
        """The dict of a document's ``models`` object that holds its entries (``create``: make its group)."""
        if self.group is None:
            return models
        return models.setdefault(self.group, {}) if create else models.get(self.group, {})


MODEL_TABLE = {row.key: row for row in (
    ModelRow("tilt", "tilt", ("u",), "phi_dot", "balance", "armax", _fit_tilt, None, ("tilt",)),
    ModelRow("wheel", "wheel", ("phi_dot",), "theta_dot", "balance", "bj", _fit_wheel, None, ("wheel",)),
    ModelRow("motor", "motor", ("u",), "theta_dot", "balance", "process", _fit_process("motor_delay"), None,
             ("motor",)),
    ModelRow("theta1_u1", "theta1_u1", ("u1",), "theta1_dot", "yaw", "process", _fit_process("yaw_delay"), "yaw",
             ("theta1_u1",)),
    ModelRow("theta2_u2", "theta2_u2", ("u2",), "theta2_dot", "yaw", "process", _fit_process("yaw_delay"), "yaw",
             ("theta2_u2",)),
    ModelRow("psi", "psi_theta1,2", ("theta1_dot", "theta2_dot"), "psi_dot", "yaw", "process",
             _fit_process("yaw_delay"), "yaw", ("psi_theta1", "psi_theta2")),
)}
"""key -> :class:`ModelRow`, in the order the models are fitted, printed and written."""

ENTRY_ROWS = {name: row for row in MODEL_TABLE.values() for name in row.entries}
"""models.json / uncertainty.json entry name -> its :class:`ModelRow`."""

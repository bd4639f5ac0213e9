"""Modes of a discrete state space: how controllable and observable each is, and which sit at the edge.

The Popov-Belevitch-Hautus (PBH) test measures a mode ``z`` of ``A``: it is uncontrollable from
``B`` when ``[A - zI, B]`` loses rank, unobservable through ``C`` when ``[A - zI; C]`` does.  The
smallest singular value of those matrices, relative to their norm, with ``B`` and ``C`` scaled to
the norm of ``A`` (the units of the input and the output do not count), is the distance (relative)
to a system in which the mode is exactly uncontrollable or unobservable.  A Riccati problem is ill
posed when a mode on or outside the unit circle (that the feedback must move) is nearly
uncontrollable, or when a mode near the unit circle is nearly unseen by the weight: those are the
modes :func:`edge_modes` names in a failure's message.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

__all__ = ["Mode", "modes", "edge_modes", "describe_edge_modes", "eigenvector_condition", "NEAR_EDGE", "WEAK"]

NEAR_EDGE = 0.05  # modes with | |z| - 1 | below this are near the unit circle
WEAK = 1e-6  # relative PBH measure below which a mode is called nearly uncontrollable / unobservable


@dataclass(frozen=True)
class Mode:
    """One eigenvalue ``z`` of ``A`` and its PBH measures (relative, 0 = exactly lost)."""

    z: complex
    controllability: float
    observability: float
    Ts: float | None = None

    @property
    def modulus(self) -> float:
        return float(abs(self.z))

    @property
    def frequency(self) -> float | None:
        """``|log(z)| / Ts`` (rad/s) of the continuous mode it samples; None without Ts or at z = 0."""
        if self.Ts is None or self.z == 0:
            return None
        return float(abs(np.log(complex(self.z))) / self.Ts)

    def describe(self) -> str:
        z = self.z
        zs = f"{z.real:.5g}" if abs(z.imag) < 1e-12 else f"{z.real:.5g}{z.imag:+.5g}j"
        kind = "unstable" if self.modulus > 1 else ("on the unit circle" if self.modulus == 1 else "stable")
        f = self.frequency
        return (f"z = {zs} (|z| = {self.modulus:.5f}, {kind}" + (f", {f:.3g} rad/s" if f is not None else "")
                + f"): controllability {self.controllability:.2g}, observability {self.observability:.2g}")

    def to_dict(self) -> dict:
        return {"z_real": float(self.z.real), "z_imag": float(self.z.imag), "modulus": self.modulus,
                "frequency_rad_s": self.frequency, "controllability": self.controllability,
                "observability": self.observability}


def _pbh(M):
    s = linalg.svdvals(M)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def modes(A, B, C, *, Ts=None) -> list[Mode]:
    """Every eigenvalue of ``A`` (upper half plane and real ones) with its relative PBH measures."""
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    # the input's and the output's units do not make a mode less controllable or observable: B and C are
    # measured at the scale of A (a tilt model whose duty is in 1e-12 of a duty is not nearly uncontrollable)
    scale = max(float(np.linalg.norm(A, 2)), 1e-300)
    nb, nc = float(np.linalg.norm(B, 2)), float(np.linalg.norm(C, 2))
    B = B * (scale / nb) if nb > 0 else B
    C = C * (scale / nc) if nc > 0 else C
    n = A.shape[0]
    out = []
    for z in np.linalg.eigvals(A):
        if z.imag < -1e-12:
            continue
        shifted = A - z * np.eye(n)
        out.append(Mode(complex(z), _pbh(np.hstack((shifted, B))), _pbh(np.vstack((shifted, C))), Ts))
    return sorted(out, key=lambda m: -m.modulus)


def edge_modes(A, B, Q, *, Ts=None) -> list[Mode]:
    """The modes that can make ``DARE(A, B, Q)`` ill posed: on or outside the unit circle, or within
    :data:`NEAR_EDGE` of it, most critical first (weights seen through ``C = Q^(1/2)``)."""
    Q = np.atleast_2d(np.asarray(Q, float))
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    C = (V * np.sqrt(np.clip(w, 0, None))).T
    found = [m for m in modes(A, B, C, Ts=Ts) if m.modulus >= 1 - NEAR_EDGE]
    return sorted(found, key=lambda m: min(m.controllability, m.observability))


def describe_edge_modes(found: list[Mode]) -> str:
    """A sentence for a failure's message: the weak modes, and what to try."""
    if not found:
        return ("No mode lies near the unit circle; the weights or the model's scaling are the likely cause. "
                "Check the models' fit and the design's weights.")
    weak = [m for m in found if min(m.controllability, m.observability) < WEAK]
    listed = "; ".join(m.describe() for m in (weak or found)[:4])
    if weak:
        head = "Nearly uncontrollable or unobservable modes at the edge of the unit circle"
    else:
        head = "Modes at the edge of the unit circle (none exactly lost; the problem is ill-conditioned there)"
    return (f"{head}: {listed}. Try: a model whose poles and zeros do not nearly cancel there (a lower order, "
            "or the tilt model without its held zero: --no-tilt-zero), longer or better excited logs, or the "
            "'paper' preset's weights.")


def eigenvector_condition(A, *, deadbeat=0.05) -> float:
    """Condition number of the unit eigenvectors of ``A``'s modes with ``|z| > deadbeat``: how nearly
    parallel (how sensitive to the realisation's round-off) its dynamic modes are -- 1 for
    orthogonal ones.  The modes at ``z = 0`` of delay samples are a Jordan chain (defective, an
    infinite condition number) whose poles are exact; they are left out."""
    A = np.atleast_2d(np.asarray(A, float))
    if A.size == 0:
        return 1.0
    w, V = np.linalg.eig(A)
    V = V[:, np.abs(w) > deadbeat]
    if not V.shape[1]:
        return 1.0
    V = V / np.linalg.norm(V, axis=0)
    s = linalg.svdvals(V)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")

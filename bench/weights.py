"""Benchmark of the uncertainty weights: fit times, cover tightness, structural part, coverage.

Table 1 (``identify``'s logs, default ``data/*.csv``): for every model's envelope (variance +
structure, as ``identify`` builds it) and every order and domain, the wall time of
``fit_weight`` (linear programs, median of ``--repeat`` runs) and of the finite-difference
least-squares fit it replaced (kept below as ``reference_fit_weight``, same envelope, same
machine), with the tightness (median and max of ``|W| / envelope``) of both.

Table 2: per model, the model error model (orders, time) and the medians of the variance and
structural parts; the time of ``model_weights`` with and without the structural part.

Table 3 (``--coverage``): a first-order fit of a second-order plant (open loop, and closed loop
with coloured noise) and of a first-order plant: fraction of the band 0.5 rad/s .. 0.8 Nyquist
where the true relative error lies under ``|W|``, variance-only vs with structure, per seed.

Table 4 (``--real LOG``, e.g. ``../shared/real/LOG028.csv`` with its drive schema): the motor
models of a real log; no truth there, so the reference is a higher-order fit (BJ(3,3,3,3)) on the
same data (in-sample), and on the log's second half for weights from its first half.

Run:  python bench/weights.py [--logs data/*.csv] [--repeat 3] [--coverage]
      [--real ../shared/real/LOG028.csv --schema data/schemas/minisegway_drive.toml]
"""

from __future__ import annotations

import argparse
import glob
import sys
import time
from pathlib import Path

import numpy as np
from scipy import optimize, signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sysid  # noqa: E402
from sysid.weights import UncertaintyOptions, model_weights  # noqa: E402
from sysid.models.frequency import poly_response, tf_response  # noqa: E402
from sysid.uncertainty import fit_weight, model_error_model, nominal_response, uncertainty  # noqa: E402


def reference_fit_weight(omega, env, *, order=2, domain="continuous", Ts=None):
    """The fit before the linear programs: real corners, finite-difference trust-region least squares
    on the log-magnitude with a one-sided penalty, three starts, then scaled to cover.

    Returns ``(|W| on omega, tightness median, tightness max)``.
    """
    w, e = omega, env
    loge = np.log(e)

    def tf(x):
        k, zs, ps = np.exp(x[0]), np.exp(x[1 : 1 + order]), np.exp(x[1 + order :])
        return k * np.real(np.poly(-zs)) / np.prod(zs), np.real(np.poly(-ps)) / np.prod(ps)

    corners = np.log(np.geomspace(w[0] * 3, w[-1] / 3, 2 * order))
    starts = [np.r_[loge[0], corners[order:], corners[:order]], np.r_[loge[0], corners[:order], corners[order:]],
              np.r_[np.median(loge), corners[0::2], corners[1::2]]]

    def resid(x):
        num, den = tf(x)
        r = np.log(np.abs(tf_response(num, den, w))) - loge
        return np.where(r < 0, 30.0 * r, r)

    lo = np.r_[loge.min() - 20, np.full(2 * order, np.log(w[0] / 100))]
    hi = np.r_[loge.max() + 20, np.full(2 * order, np.log(w[-1] * 100))]
    sols = [optimize.least_squares(resid, np.clip(x0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), method="trf")
            for x0 in starts]
    num, den = tf(min(sols, key=lambda r: r.cost).x)
    if domain == "discrete":
        num, den = signal.bilinear(num, den, fs=1.0 / Ts)
    mag = np.abs(tf_response(num, den, omega, Ts if domain == "discrete" else None))
    mag = mag * np.max(env / mag) * (1 + 1e-9)
    ratio = mag / env
    return mag, float(np.median(ratio)), float(np.max(ratio))


def timed(fn, repeat=1):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def fit_table(weights, Ts, repeat, reference):
    print(f"{'model':<11} {'ord':>3} {'domain':<10} {'new ms':>8} {'new med':>8} {'new max':>8} "
          f"{'old ms':>8} {'old med':>8} {'old max':>8}")
    total_new = total_old = 0.0
    for key, w in weights.items():
        om, env = w.frequencies, w.envelope
        for order in (1, 2, 3):
            for domain in ("continuous", "discrete"):
                fw, t_new = timed(lambda: fit_weight(om, env, order=order, domain=domain, Ts=Ts), repeat)
                total_new += t_new
                line = (f"{key:<11} {order:>3} {domain:<10} {1e3 * t_new:>8.1f} {fw.tightness_median:>8.3f} "
                        f"{fw.tightness_max:>8.2f}")
                if reference:
                    (_, med, mx), t_old = timed(lambda: reference_fit_weight(om, env, order=order, domain=domain,
                                                                             Ts=Ts))
                    total_old += t_old
                    line += f" {1e3 * t_old:>8.1f} {med:>8.3f} {mx:>8.2f}"
                print(line, flush=True)
    n = 6 * len(weights)
    print(f"total over {n} fits: new {total_new:.2f} s ({1e3 * total_new / n:.1f} ms per weight)"
          + (f", old {total_old:.2f} s ({1e3 * total_old / n:.1f} ms per weight)" if reference else ""))


def structure_table(ident, ds, weights):
    print(f"\n{'model':<11} {'MEM ms':>7} {'na':>3} {'fir':>4} {'pass':>4} {'params':>6} {'N':>6} "
          f"{'var med':>9} {'struct med':>10} {'struct>var':>10}")
    for f in ident.fitted:
        d = f.row.select(ds)
        if ident.options.detrend != "none":
            d = d.detrend(ident.options.detrend)
        try:
            mem, t = timed(lambda: model_error_model(f.result, d))
        except sysid.InputError as exc:
            print(f"{f.row.key:<11} skipped: {exc}")
            continue
        for key in f.row.entries:
            p = weights[key].parts()
            print(f"{key:<11} {1e3 * t:>7.0f} {mem.na:>3} {mem.n_fir:>4} {mem.n_rep:>4} {mem.n_parameters:>6} "
                  f"{mem.n_samples:>6} {p.variance_median:>9.3g} {p.structure_median:>10.3g} "
                  f"{100 * p.structure_dominates:>9.0f}%")


def coverage_table(seeds):
    from sysid.models.process import first_order_zoh
    from sysid.sim.generators import closed_loop_poly, prbs

    Ts, n = 0.005, 10_000
    num, den = signal.cont2discrete(([1.5], np.polymul([0.05, 1.0], [0.01, 1.0])), Ts, method="zoh")[:2]
    second = (np.ravel(num), np.ravel(den))
    first = first_order_zoh(1.5, 0.05, 0.0, Ts)

    def make(B, F, loop, seed):
        if loop == "open":
            rng = np.random.default_rng(seed)
            u = prbs(n, seed=seed)
            return sysid.IOData(y=signal.lfilter(B, F, u) + 0.05 * rng.standard_normal(n), u=u, Ts=Ts)
        C, D = ((1.0, 0.5), (1.0, -0.9)) if loop == "closed" else ((1.0,), (1.0,))
        return closed_loop_poly(B=B, F=F, C=C, D=D, controller=([0.0, 0.5], [1.0]), noise_std=0.02, N=n,
                                seed=seed)[0]

    print(f"\n{'plant':<7} {'loop':<13} {'runs >= 95 % (var / +struct)':>29} {'median cover var':>17} "
          f"{'median cover +struct':>21} {'struct/var':>11}")
    for plant, (B, F) in (("2nd", second), ("1st", first)):
        for loop in ("open", "closed", "closed-white"):
            cv, cs, ratio = [], [], []
            for seed in range(seeds):
                d = make(B, F, loop, seed)
                r = sysid.process_model(d)
                w = uncertainty(r, data=d)
                om = w.frequencies
                b = (om >= 0.5) & (om <= 0.8 * np.pi / Ts)
                G0 = nominal_response(r, om)
                rel = np.abs(poly_response(B, F, om, Ts) - G0) / np.abs(G0)
                wv = fit_weight(om, w.variance_envelope, order=2)
                cv.append(np.mean(rel[b] <= wv.magnitude(om)[b]))
                cs.append(np.mean(rel[b] <= w.magnitude(om)[b]))
                p = w.parts()
                ratio.append(p.structure_median / p.variance_median)
            runs = f"{sum(c >= 0.95 for c in cv)}/{seeds} / {sum(c >= 0.95 for c in cs)}/{seeds}"
            print(f"{plant:<7} {loop:<13} {runs:>29} {np.median(cv):>17.2f} {np.median(cs):>21.2f} "
                  f"{np.median(ratio):>11.2f}", flush=True)


def real_table(path, schema):
    ds = sysid.read_logs([path], schema=schema)
    Ts = ds.Ts
    print(f"\n{'model':<10} {'reference':<28} {'cover var-only':>15} {'cover +struct':>14} "
          f"{'median |Gref-G0|/|G0|':>22}")
    for ins, outp, key in (("u1", "theta1_dot", "theta1_u1"), ("u2", "theta2_dot", "theta2_u2")):
        d = ds.select(inputs=ins, outputs=outp, experiment="yaw").detrend("constant")
        y, u = np.concatenate([a[:, 0] for a in d.outputs]), np.concatenate([a[:, 0] for a in d.inputs])
        h = len(y) // 2
        first, second = (sysid.IOData(y=y[s], u=u[s], Ts=Ts) for s in (slice(0, h), slice(h, None)))
        for label, est, ref_data in (("BJ(3,3,3,3), same data", d, d), ("BJ(3,3,3,3), 2nd half", first, second)):
            r = sysid.process_model(est)
            w = uncertainty(r, data=est)
            wv = fit_weight(w.frequencies, w.variance_envelope, order=2)
            ref = sysid.bj(ref_data, nb=3, nc=3, nd=3, nf=3, nk=1)
            om = w.frequencies
            b = (om >= 0.5) & (om <= 0.8 * np.pi / Ts)
            G0 = nominal_response(r, om)
            rel = np.abs(nominal_response(ref, om) - G0) / np.abs(G0)
            print(f"{key:<10} {label:<28} {np.mean(rel[b] <= wv.magnitude(om)[b]):>15.2f} "
                  f"{np.mean(rel[b] <= w.magnitude(om)[b]):>14.2f} {np.median(rel[b]):>22.3f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", nargs="*", default=sorted(glob.glob(str(ROOT / "data" / "*.csv"))))
    ap.add_argument("--schema", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-reference", action="store_true", help="skip the old fit (slow)")
    ap.add_argument("--coverage", action="store_true", help="table 3 (synthetic coverage, about a minute)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--real", default=None, help="a real log for table 4 (e.g. ../shared/real/LOG028.csv)")
    ap.add_argument("--real-schema", default=str(ROOT / "data" / "schemas" / "minisegway_drive.toml"))
    args = ap.parse_args(argv)
    ds = sysid.read_logs(args.logs, schema=args.schema)
    ident = sysid.identify(ds)
    weights, t_struct = timed(lambda: model_weights(ident, ds))
    _, t_plain = timed(lambda: model_weights(ident, ds, options=UncertaintyOptions(structure=False)))
    print(f"logs: {', '.join(Path(p).name for p in args.logs)}\n")
    fit_table(weights, ds.Ts, args.repeat, not args.no_reference)
    structure_table(ident, ds, weights)
    print(f"model_weights: {t_struct:.2f} s with the structural part, {t_plain:.2f} s without "
          "(both include the refits)")
    if args.coverage:
        coverage_table(args.seeds)
    if args.real:
        real_table(args.real, args.real_schema)


if __name__ == "__main__":
    main()

"""Curve fits of share percentage against sharing period (paper section 4).

The paper (Grech et al., "Robot Teams: Sharing Visual Memories", section 4)
fitted five curves to the percentage of memory that came from other robots
against the sharing period, and ranked them by R^2.  This module fits the
same five models:

=========  ==============================  ===============================
name       model                           how it is fitted
=========  ==============================  ===============================
``poly3``  y = a + b x + c x^2 + d x^3     linear least squares
``log``    y = a + b ln(x)                 linear least squares
``power``  y = a x^b                       log-linear start, then NLS
``exp``    y = a e^(b x)                   log-linear start, then NLS
``linear`` y = a + b x                     linear least squares
=========  ==============================  ===============================

Power and exponential fits
--------------------------
Both are first linearised by taking logarithms (``ln y = ln a + b ln x`` and
``ln y = ln a + b x``) and solved by ordinary least squares.  Only points
with ``y > 0`` are used for that start.  If fewer than two distinct x values
have ``y > 0`` but at least two have ``y < 0``, the negated data are
linearised instead and ``a`` is negated (a curve lying entirely below zero).
Otherwise the start is ``a = mean(y)`` (or 1 if that is 0) and ``b = 0``.
The start is then refined by nonlinear least squares on the ORIGINAL scale of
y (``scipy.optimize.curve_fit``, Levenberg-Marquardt, analytic Jacobian,
using all points, including zeros and negatives).  The refined parameters are
kept only if they are finite and do not increase the original-scale sum of
squared residuals; otherwise the start is kept (reported in ``"method"``).
So the reported R^2 is that of an original-scale least-squares fit, not of
the log-linear regression.  Internally x is divided by max(x) during the
refinement for numerical conditioning; the returned parameters are for
unscaled x.

R^2
---
Always ``1 - SS_res / SS_tot`` with ``SS_res = sum((y - yhat)^2)`` and
``SS_tot = sum((y - mean(y))^2)``, on the original scale of y, for every
model.  It can be negative for a fit worse than the mean.  When y is exactly
constant (SS_tot = 0) R^2 is undefined and is reported as ``nan`` (whatever
the residuals); :func:`rank_fits` puts ``nan`` last.

Input rules: x and y are 1-D, same length, at least 5 points, all finite,
x > 0 (needed by log and power), and at least 4 distinct x values (poly3 has
4 parameters).  Violations raise ``ValueError``.  Everything here is
deterministic.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = [
    "MODELS",
    "PARAM_NAMES",
    "FIT_METHOD_NOTE",
    "fit_curves",
    "rank_fits",
    "predict",
    "r_squared",
    "format_formula",
]

#: Model names in the paper's order of quality (also the tie-break order).
MODELS = ("poly3", "log", "power", "exp", "linear")

#: Parameter names of each model, in formula order.
PARAM_NAMES = {
    "poly3": ("a", "b", "c", "d"),
    "log": ("a", "b"),
    "power": ("a", "b"),
    "exp": ("a", "b"),
    "linear": ("a", "b"),
}

FIT_METHOD_NOTE = (
    "Polynomial (order 3), logarithmic (y = a + b ln x) and linear fits are "
    "ordinary linear least squares. Power (y = a x^b) and exponential "
    "(y = a e^(bx)) fits start from the least-squares fit of the log-linearised "
    "model (ln y against ln x, or against x, using only points with y > 0) and "
    "are then refined by nonlinear least squares on the original scale of y "
    "(scipy.optimize.curve_fit, Levenberg-Marquardt, all points). R^2 is "
    "1 - SS_res/SS_tot on the original scale of y for every model."
)

_MIN_POINTS = 5
_MIN_DISTINCT_X = 4


# ---------------------------------------------------------------------------
# validation and helpers
# ---------------------------------------------------------------------------

def _validate_xy(x, y) -> tuple[np.ndarray, np.ndarray]:
    try:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"x and y must be numeric arrays: {exc}") from exc
    if x.ndim != 1 or y.ndim != 1:
        raise ValueError(
            f"x and y must be 1-D; got shapes {x.shape} and {y.shape}"
        )
    if x.shape != y.shape:
        raise ValueError(
            f"x and y must have the same length; got {x.size} and {y.size}"
        )
    if x.size < _MIN_POINTS:
        raise ValueError(
            f"need at least {_MIN_POINTS} points to fit (poly3 has 4 "
            f"parameters); got {x.size}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("x contains NaN or infinite values")
    if not np.all(np.isfinite(y)):
        raise ValueError("y contains NaN or infinite values")
    if np.any(x <= 0):
        raise ValueError(
            "x must be strictly positive (log and power models need ln x); "
            f"min(x) = {x.min()!r}"
        )
    n_distinct = np.unique(x).size
    if n_distinct < _MIN_DISTINCT_X:
        raise ValueError(
            f"need at least {_MIN_DISTINCT_X} distinct x values for poly3; "
            f"got {n_distinct}"
        )
    return x, y


def r_squared(y, yhat) -> float:
    """``1 - SS_res/SS_tot`` on the original scale; ``nan`` if y is constant."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.shape != yhat.shape:
        raise ValueError(f"shape mismatch: {y.shape} vs {yhat.shape}")
    if y.size == 0:
        raise ValueError("empty input")
    if np.ptp(y) == 0:
        return float("nan")
    ss_res = float(np.sum((y - yhat) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if not math.isfinite(ss_res):
        return float("-inf")
    return 1.0 - ss_res / ss_tot


def _lstsq(design: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares with column scaling for better conditioning."""
    norms = np.linalg.norm(design, axis=0)
    norms[norms == 0] = 1.0
    coef, *_ = np.linalg.lstsq(design / norms, y, rcond=None)
    return coef / norms


def _linear_start(u: np.ndarray, y: np.ndarray) -> tuple[float, float] | None:
    """Start (a, b) for y = a * exp(b * u) from ln|y| ~ ln|a| + b u.

    u is ln x for the power model and x for the exponential model.
    Returns None when no usable sign-consistent subset exists.
    """
    for sign in (1.0, -1.0):
        mask = sign * y > 0
        if np.unique(u[mask]).size >= 2:
            design = np.column_stack([np.ones(mask.sum()), u[mask]])
            ln_a, b = _lstsq(design, np.log(sign * y[mask]))
            a = sign * math.exp(ln_a) if ln_a < 700 else sign * math.exp(700)
            return float(a), float(b)
    return None


def _sse(y: np.ndarray, yhat: np.ndarray) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        r = float(np.sum((y - yhat) ** 2))
    return r if math.isfinite(r) else math.inf


def _fit_exp_family(model: str, x: np.ndarray, y: np.ndarray):
    """Fit power (y = a x^b) or exp (y = a e^(bx)); returns (a, b, method)."""
    scale = float(np.max(x))
    xs = x / scale
    # y = A * exp(b * u) with u = ln(xs) (power) or u = xs (exp, b scaled)
    u = np.log(xs) if model == "power" else xs

    start = _linear_start(u, y)
    if start is None:
        m = float(np.mean(y))
        start = (m if m != 0 else 1.0, 0.0)
        start_kind = "fallback start (a = mean(y), b = 0)"
    else:
        start_kind = "log-linear start"

    def f(uu, a, b):
        with np.errstate(over="ignore", invalid="ignore"):
            return a * np.exp(b * uu)

    def jac(uu, a, b):
        with np.errstate(over="ignore", invalid="ignore"):
            e = np.exp(b * uu)
            return np.column_stack([e, a * uu * e])

    a0, b0 = start
    best = (a0, b0)
    best_sse = _sse(y, f(u, a0, b0))
    method = f"{start_kind} only (nonlinear refinement failed)"
    from scipy.optimize import OptimizeWarning, curve_fit  # on first use: 0.6 s of CPU a command without fits saves

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            popt, _ = curve_fit(
                f, u, y, p0=[a0, b0], jac=jac, method="lm",
                maxfev=20000, xtol=1e-14, ftol=1e-14, gtol=1e-14,
            )
        a1, b1 = float(popt[0]), float(popt[1])
        if math.isfinite(a1) and math.isfinite(b1):
            sse1 = _sse(y, f(u, a1, b1))
            if sse1 <= best_sse:
                best, best_sse = (a1, b1), sse1
                method = f"{start_kind}, refined by nonlinear least squares"
            else:
                method = (f"{start_kind} only (nonlinear refinement did not "
                          "reduce SS_res)")
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        pass

    a_s, b_s = best
    # convert back to unscaled x
    if model == "power":
        # a_s (x/s)^b = a_s s^-b x^b
        a = a_s * scale ** (-b_s)
        b = b_s
    else:
        # a_s exp(b_s x / s)
        a = a_s
        b = b_s / scale
    return float(a), float(b), method


# ---------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------

def predict(model: str, params, x):
    """Evaluate a fitted model at x.

    ``params`` is the ``"params"`` dict of a fit (or a sequence in
    :data:`PARAM_NAMES` order).  Returns a float for scalar x, otherwise a
    float ndarray of x's shape.  log and power require x > 0.
    """
    if model not in PARAM_NAMES:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    names = PARAM_NAMES[model]
    if isinstance(params, dict):
        missing = [n for n in names if n not in params]
        if missing:
            raise ValueError(f"params for {model!r} missing {missing}")
        p = [float(params[n]) for n in names]
    else:
        p = [float(v) for v in params]
        if len(p) != len(names):
            raise ValueError(
                f"{model!r} takes {len(names)} params; got {len(p)}"
            )
    scalar = np.ndim(x) == 0
    xa = np.asarray(x, dtype=float)
    if model in ("log", "power") and np.any(xa <= 0):
        raise ValueError(f"model {model!r} needs x > 0")
    with np.errstate(over="ignore"):
        if model == "poly3":
            a, b, c, d = p
            out = a + xa * (b + xa * (c + xa * d))
        elif model == "log":
            out = p[0] + p[1] * np.log(xa)
        elif model == "power":
            out = p[0] * np.power(xa, p[1])
        elif model == "exp":
            out = p[0] * np.exp(p[1] * xa)
        else:  # linear
            out = p[0] + p[1] * xa
    out = np.asarray(out, dtype=float)
    return float(out) if scalar else out


def _num(v: float) -> str:
    return f"{v:.4g}"


def _signed(v: float) -> str:
    return f"- {_num(-v)}" if v < 0 else f"+ {_num(v)}"


def format_formula(model: str, params: dict) -> str:
    """Human-readable formula with the fitted numbers, e.g. ``y = 3 - 2 ln(x)``."""
    if model == "poly3":
        return (f"y = {_num(params['a'])} {_signed(params['b'])} x "
                f"{_signed(params['c'])} x^2 {_signed(params['d'])} x^3")
    if model == "log":
        return f"y = {_num(params['a'])} {_signed(params['b'])} ln(x)"
    if model == "power":
        return f"y = {_num(params['a'])} x^{_num(params['b'])}"
    if model == "exp":
        return f"y = {_num(params['a'])} e^({_num(params['b'])} x)"
    if model == "linear":
        return f"y = {_num(params['a'])} {_signed(params['b'])} x"
    raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")


def fit_curves(x, y) -> dict:
    """Fit all five models to (x, y).

    Returns ``{model: {"params": {name: float}, "r2": float,
    "formula": str, "method": str}}`` for every model in
    :data:`MODELS`.  See the module docstring for methods and input rules.
    """
    x, y = _validate_xy(x, y)
    n = x.size
    fits: dict = {}

    def record(model, values, method):
        params = dict(zip(PARAM_NAMES[model], (float(v) for v in values)))
        r2 = r_squared(y, predict(model, params, x))
        fits[model] = {
            "params": params,
            "r2": float(r2),
            "formula": format_formula(model, params),
            "method": method,
        }

    ones = np.ones(n)
    record("poly3", _lstsq(np.column_stack([ones, x, x**2, x**3]), y),
           "linear least squares")
    record("log", _lstsq(np.column_stack([ones, np.log(x)]), y),
           "linear least squares")
    for model in ("power", "exp"):
        a, b, method = _fit_exp_family(model, x, y)
        record(model, (a, b), method)
    record("linear", _lstsq(np.column_stack([ones, x]), y),
           "linear least squares")
    return {m: fits[m] for m in MODELS}


def rank_fits(fits: dict) -> list[str]:
    """Model names sorted by R^2 descending; nan last; ties in MODELS order."""
    order = {m: i for i, m in enumerate(MODELS)}

    def key(name):
        r2 = fits[name]["r2"]
        is_nan = r2 is None or not (r2 == r2)
        return (is_nan, 0.0 if is_nan else -float(r2),
                order.get(name, len(order)), name)

    return sorted(fits, key=key)

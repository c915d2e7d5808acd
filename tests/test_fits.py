import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from team.experiments import fits as F

X = np.arange(2.0, 41.0, 2.0)  # the paper's 3-robot sweep: 2..40 step 2

TRUE = {
    "poly3": {"a": 45.0, "b": -2.5, "c": 0.06, "d": -0.0005},
    "log": {"a": 60.0, "b": -12.0},
    "power": {"a": 80.0, "b": -0.6},
    "exp": {"a": 40.0, "b": -0.05},
    "linear": {"a": 40.0, "b": -0.7},
}


def model_by_hand(model, p, x):
    """Independent closed-form evaluation (does not use F.predict)."""
    x = np.asarray(x, dtype=float)
    if model == "poly3":
        return p["a"] + p["b"] * x + p["c"] * x**2 + p["d"] * x**3
    if model == "log":
        return p["a"] + p["b"] * np.log(x)
    if model == "power":
        return p["a"] * x ** p["b"]
    if model == "exp":
        return p["a"] * np.exp(p["b"] * x)
    if model == "linear":
        return p["a"] + p["b"] * x
    raise AssertionError(model)


def r2_by_hand(y, yhat):
    ss_res = np.sum((y - yhat) ** 2)
    ss_tot = np.sum((y - np.mean(y)) ** 2)
    return 1.0 - ss_res / ss_tot


@pytest.mark.parametrize("model", F.MODELS)
def test_noise_free_recovers_parameters(model):
    y = model_by_hand(model, TRUE[model], X)
    res = F.fit_curves(X, y)
    got = res[model]["params"]
    assert set(got) == set(TRUE[model])
    for k, v in TRUE[model].items():
        assert got[k] == pytest.approx(v, rel=1e-4, abs=1e-9), (model, k)
    assert res[model]["r2"] == pytest.approx(1.0, abs=1e-9)
    assert res[model]["formula"].startswith("y = ")


@pytest.mark.parametrize("model", F.MODELS)
def test_small_noise_recovers_parameters(model):
    rng = np.random.default_rng(1234)
    clean = model_by_hand(model, TRUE[model], X)
    y = clean + rng.normal(0.0, 0.05, size=X.size)
    res = F.fit_curves(X, y)[model]
    rtol = 0.05 if model == "poly3" else 0.01  # poly3 d is tiny and correlated
    for k, v in TRUE[model].items():
        assert res["params"][k] == pytest.approx(v, rel=rtol), (model, k)
    assert res["r2"] > 0.99


def test_structure_and_r2_matches_independent_computation():
    rng = np.random.default_rng(7)
    y = 30.0 - 6.0 * np.log(X) + rng.normal(0, 1.5, X.size)
    res = F.fit_curves(X, y)
    assert list(res) == list(F.MODELS)
    for model, r in res.items():
        assert set(r) >= {"params", "r2", "formula"}
        assert isinstance(r["r2"], float)
        yhat = model_by_hand(model, r["params"], X)
        assert r["r2"] == pytest.approx(r2_by_hand(y, yhat), abs=1e-12)
        # predict agrees with the closed form
        np.testing.assert_allclose(F.predict(model, r["params"], X), yhat,
                                   rtol=1e-12)
    # nested models: poly3 can never be worse than linear
    assert res["poly3"]["r2"] >= res["linear"]["r2"] - 1e-12


@pytest.mark.parametrize("model", ["power", "exp"])
def test_power_exp_are_original_scale_least_squares(model):
    # multiplicative-looking noise with an additive offset: the log-linear
    # solution is NOT the original-scale optimum, so refinement must matter
    rng = np.random.default_rng(99)
    y = model_by_hand(model, TRUE[model], X) + rng.normal(0, 2.0, X.size) + 1.0
    y = np.abs(y) + 0.1
    res = F.fit_curves(X, y)[model]
    a, b = res["params"]["a"], res["params"]["b"]

    # log-linear fit by hand
    u = np.log(X) if model == "power" else X
    B, A = np.polyfit(u, np.log(y), 1)
    loglin = {"a": math.exp(A), "b": B}
    r2_loglin = r2_by_hand(y, model_by_hand(model, loglin, X))
    assert res["r2"] >= r2_loglin - 1e-12
    assert res["r2"] > r2_loglin + 1e-6  # it actually improved

    # independent original-scale optimiser from a different start agrees
    def resid(p):
        return model_by_hand(model, {"a": p[0], "b": p[1]}, X) - y

    ref = least_squares(resid, x0=[a * 1.2, b * 0.8], xtol=1e-15,
                        ftol=1e-15, gtol=1e-15)
    assert a == pytest.approx(ref.x[0], rel=1e-5)
    assert b == pytest.approx(ref.x[1], rel=1e-5)
    assert "nonlinear" in res["method"]


def test_power_exp_with_zeros_and_negatives():
    rng = np.random.default_rng(3)
    y = model_by_hand("exp", TRUE["exp"], X) - 6.0 + rng.normal(0, 0.3, X.size)
    assert (y <= 0).any() and (y > 0).any()
    res = F.fit_curves(X, y)
    for model in ("power", "exp"):
        r = res[model]
        assert all(np.isfinite(list(r["params"].values())))
        assert np.isfinite(r["r2"])
        yhat = model_by_hand(model, r["params"], X)
        assert r["r2"] == pytest.approx(r2_by_hand(y, yhat), abs=1e-12)

    # entirely negative decaying curve: mirrored start, exact recovery
    y = -model_by_hand("exp", TRUE["exp"], X)
    r = F.fit_curves(X, y)["exp"]
    assert r["params"]["a"] == pytest.approx(-40.0, rel=1e-6)
    assert r["params"]["b"] == pytest.approx(-0.05, rel=1e-6)

    # all zeros except one point: no log-linear start possible -> fallback
    y = np.zeros(X.size)
    y[3] = 5.0
    r = F.fit_curves(X, y)["power"]
    assert np.isfinite(r["r2"])
    assert "fallback" in r["method"]


def test_ranking_log_data_ranks_log_above_linear():
    rng = np.random.default_rng(11)
    y = 50.0 - 12.0 * np.log(X) + rng.normal(0, 0.5, X.size)
    res = F.fit_curves(X, y)
    ranking = F.rank_fits(res)
    assert sorted(ranking) == sorted(F.MODELS)
    assert ranking.index("log") < ranking.index("linear")
    r2s = [res[m]["r2"] for m in ranking]
    assert r2s == sorted(r2s, reverse=True)


def test_rank_fits_nan_last_and_ties_stable():
    fits = {
        "linear": {"r2": 0.5},
        "log": {"r2": float("nan")},
        "power": {"r2": 0.9},
        "exp": {"r2": 0.9},
        "poly3": {"r2": 0.95},
    }
    assert F.rank_fits(fits) == ["poly3", "power", "exp", "linear", "log"]


def test_constant_y_gives_nan_r2():
    y = np.full(X.size, 12.5)
    res = F.fit_curves(X, y)
    for model in F.MODELS:
        assert math.isnan(res[model]["r2"])
        np.testing.assert_allclose(F.predict(model, res[model]["params"], X),
                                   12.5, rtol=1e-8)
    assert F.r_squared(y, y) != F.r_squared(y, y)  # nan


def test_negative_r2_possible():
    y = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert F.r_squared(y, -y) < 0


@pytest.mark.parametrize(
    "x, y, match",
    [
        ([1, 2, 3, 4], [1, 2, 3, 4], "at least 5"),
        ([1, 2, 3, 4, 5], [1, 2, 3, 4], "same length"),
        ([1, 2, np.nan, 4, 5], [1, 2, 3, 4, 5], "NaN"),
        ([1, 2, 3, 4, 5], [1, 2, np.nan, 4, 5], "NaN"),
        ([0, 2, 3, 4, 5], [1, 2, 3, 4, 5], "positive"),
        ([-1, 2, 3, 4, 5], [1, 2, 3, 4, 5], "positive"),
        ([1, 1, 2, 2, 3], [1, 2, 3, 4, 5], "distinct"),
        ([[1, 2, 3, 4, 5]], [[1, 2, 3, 4, 5]], "1-D"),
    ],
)
def test_bad_input_raises(x, y, match):
    with pytest.raises(ValueError, match=match):
        F.fit_curves(x, y)


def test_predict_scalar_and_errors():
    assert F.predict("linear", {"a": 1.0, "b": 2.0}, 3.0) == pytest.approx(7.0)
    assert isinstance(F.predict("log", {"a": 1.0, "b": 2.0}, 1.0), float)
    assert F.predict("exp", [2.0, 0.0], np.array([1.0, 5.0])).tolist() == [2.0, 2.0]
    with pytest.raises(ValueError):
        F.predict("cubic", {"a": 1}, 1.0)
    with pytest.raises(ValueError):
        F.predict("log", {"a": 1.0, "b": 1.0}, 0.0)
    with pytest.raises(ValueError):
        F.predict("power", {"a": 1.0}, 1.0)


def test_deterministic_and_method_note():
    rng = np.random.default_rng(5)
    y = 70.0 * X**-0.4 + rng.normal(0, 1.0, X.size)
    assert F.fit_curves(X, y) == F.fit_curves(X, y)
    note = F.FIT_METHOD_NOTE.lower()
    assert "log" in note and "curve_fit" in note and "original scale" in note


def test_formula_signs():
    s = F.format_formula("log", {"a": 3.0, "b": -2.0})
    assert s == "y = 3 - 2 ln(x)"
    s = F.format_formula("poly3", {"a": 1.0, "b": 2.0, "c": -3.0, "d": 4.0})
    assert s == "y = 1 + 2 x - 3 x^2 + 4 x^3"

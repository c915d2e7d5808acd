import os

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

from team.experiments import fits as F
from team.experiments import plots as P

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PERIODS = np.array([5.0, 15.0, 25.0, 35.0, 45.0, 55.0])


def _check_png(path, tmp_path):
    assert os.path.isfile(path)
    assert os.path.getsize(path) > 5000
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC
    img = plt.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    assert float(np.std(img[..., :3])) > 0.01  # not a blank image
    leftovers = [f for f in os.listdir(os.path.dirname(path))
                 if f.startswith(".") or "tmp" in f]
    assert leftovers == []


def test_backend_is_agg():
    assert matplotlib.get_backend().lower() == "agg"


def test_plot_share_vs_period(tmp_path):
    rng = np.random.default_rng(0)
    curves = {
        f"{k} robots": (PERIODS, 10 * k - 2 * k * np.log(PERIODS)
                        + rng.normal(0, 2, (4, PERIODS.size)))
        for k in (2, 3, 4, 5)
    }
    curves["single"] = (PERIODS, (30 - 5 * np.log(PERIODS))[None, :])
    out = P.plot_share_vs_period(curves, tmp_path / "share.png")
    assert os.fspath(out) == os.fspath(tmp_path / "share.png")
    _check_png(out, tmp_path)


def test_plot_share_single_seed_only_and_nested_dir(tmp_path):
    target = tmp_path / "sub" / "dir" / "fig5.png"
    out = P.plot_share_vs_period({"2 robots": (PERIODS, 20 - PERIODS / 5)},
                                 target, title="one seed")
    _check_png(out, tmp_path)


def test_plot_share_bad_input(tmp_path):
    with pytest.raises(ValueError):
        P.plot_share_vs_period({}, tmp_path / "x.png")
    with pytest.raises(ValueError):
        P.plot_share_vs_period({"a": (PERIODS, np.zeros((2, 3)))},
                               tmp_path / "x.png")
    assert os.listdir(tmp_path) == []


def test_plot_fits(tmp_path):
    rng = np.random.default_rng(1)
    y = 40 - 8 * np.log(PERIODS) + rng.normal(0, 0.5, PERIODS.size)
    fits = F.fit_curves(PERIODS, y)
    out = P.plot_fits(PERIODS, y, fits, tmp_path / "fits.png", title="fits")
    _check_png(out, tmp_path)
    out = P.plot_fits(PERIODS, y, fits, tmp_path / "fits_err.png",
                      yerr=np.full(PERIODS.size, 1.0))
    _check_png(out, tmp_path)


def test_plot_series_and_overwrite(tmp_path):
    series = {f"robot {i}": (np.arange(100), np.sqrt(np.arange(100)) * (i + 1))
              for i in range(3)}
    series["share"] = np.linspace(0, 30, 50)  # y only
    path = tmp_path / "series.png"
    out = P.plot_series(series, path, "round", "value", "series")
    _check_png(out, tmp_path)
    first = os.path.getsize(out)
    many = {f"r{i}": np.arange(10) * i for i in range(12)}
    out = P.plot_series(many, path, "round", "nodes", "many lines")
    _check_png(out, tmp_path)
    assert os.path.getsize(out) != first  # replaced in place
    assert sorted(os.listdir(tmp_path)) == ["series.png"]


# ---------------------------------------------------------------- bands within the scale


@pytest.mark.parametrize("method", ["auto", "t", "bootstrap"])
def test_share_band_of_two_seeds_stays_within_0_and_100(method):
    share = np.array([[1.0, 2.0, 0.0], [40.0, 90.0, 3.0]])
    band = P.share_band(share, method=method)
    assert all(0.0 <= iv.lo <= iv.mean <= iv.hi <= 100.0 for iv in band)
    assert [iv.mean for iv in band] == pytest.approx([20.5, 46.0, 1.5])


def _drawn(monkeypatch, curves, **kw):
    """The figure plot_share_vs_period would save: its error bars' and dots' y values and
    legend title."""
    seen = {}

    def keep(fig, path):
        ax = fig.axes[0]
        seen["bars"] = [seg[:, 1] for c in ax.collections for seg in c.get_segments()]
        seen["dots"] = [line.get_ydata() for line in ax.lines if line.get_marker() == "."]
        seen["legend"] = ax.get_legend().get_title().get_text()
        seen["ylim"] = ax.get_ylim()
        plt.close(fig)
        return str(path)

    monkeypatch.setattr(P, "save_atomic", keep)
    P.plot_share_vs_period(curves, "unused.png", **kw)
    return seen


def test_figure5_of_two_seeds_draws_each_seed_and_no_interval(monkeypatch):
    curves = {"2 robots": (PERIODS, np.array([[1.0] * 6, [40.0] * 6]))}
    seen = _drawn(monkeypatch, curves)
    assert seen["bars"] == []  # no interval from 2 seeds: a t-interval of 1 degree of freedom spans 0-100
    dots = np.concatenate(seen["dots"])
    assert sorted(set(dots.tolist())) == [1.0, 40.0] and dots.size == 12  # each seed's value, at each period
    assert "fewer than 5" in seen["legend"] and "dots: each seed" in seen["legend"]
    assert seen["ylim"][0] >= -2.0  # the axis does not show a negative share either


def test_figure5_of_many_seeds_draws_bootstrap_bars_within_0_and_100(monkeypatch):
    rng = np.random.default_rng(3)
    curves = {"3 robots": (PERIODS, np.clip(20 + rng.normal(0, 5, (6, PERIODS.size)), 0, 100)),
              "5 robots": (PERIODS, np.clip(25 + rng.normal(0, 5, (6, PERIODS.size)), 0, 100))}
    seen = _drawn(monkeypatch, curves, rng=np.random.default_rng(np.random.SeedSequence(1)))
    assert "percentile bootstrap" in seen["legend"] and "fewer than" not in seen["legend"]
    ys = np.concatenate(seen["bars"])
    assert len(seen["bars"]) == 12 and ys.min() >= 0.0 and ys.max() <= 100.0 and seen["dots"] == []
    # reproducible: the default stream is a fixed SeedSequence, not numpy's global state
    a = _drawn(monkeypatch, curves)["bars"]
    np.random.seed(123)
    b = _drawn(monkeypatch, curves)["bars"]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_the_series_stand_side_by_side():
    assert P.dodge(0, 1, PERIODS) == 0.0
    offsets = [P.dodge(k, 4, PERIODS) for k in range(4)]
    assert offsets == sorted(offsets) and offsets[0] == pytest.approx(-offsets[-1]) and offsets[-1] <= 2.0


def test_band_label_names_method_and_small_n():
    assert "fewer than 5" in P.band_label(P.share_band(np.array([[1.0, 2.0], [40.0, 3.0]])))
    text = P.band_label(P.share_band(np.array([[1.0, 2.0]] * 3 + [[40.0, 3.0]] * 3), rng=1))
    assert "percentile bootstrap" in text and "fewer than" not in text
    assert P.band_label(P.share_band(np.array([[1.0, 2.0]]))).startswith("mean over seeds (one seed")


def test_the_command_line_loads_matplotlib_and_scipy_only_when_it_draws_or_fits():
    """``robot-team --help``, a refusal, a sweep's worker: none pays for matplotlib's and
    scipy's imports (about 2 s of CPU of a 3 s start here); the first figure loads pyplot on
    the Agg backend, the first fit scipy.optimize, the first interval scipy.stats."""
    import subprocess
    import sys

    from conftest import ROOT

    code = ("import sys, team.cli, team.experiments.reproduce, team.experiments.compare\n"
            "team.cli.build_parser()\n"
            "heavy = lambda: sorted(m for m in ('matplotlib', 'matplotlib.pyplot', 'scipy.stats', 'scipy.optimize')"
            " if m in sys.modules)\n"
            "print(heavy())\n"
            "from team.experiments import fits, plots, stats\n"
            "print(plots.pyplot().get_backend().lower(), heavy())\n"
            "fits.fit_curves([5, 15, 25, 35, 45, 55], [60, 50, 42, 37, 33, 31]); print(heavy())\n"
            "stats.mean_ci([1.0, 2.0, 4.0]); print(heavy())\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MPLBACKEND": "svg"})
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines() == [
        "[]",
        "agg ['matplotlib', 'matplotlib.pyplot']",
        "['matplotlib', 'matplotlib.pyplot', 'scipy.optimize']",
        "['matplotlib', 'matplotlib.pyplot', 'scipy.optimize', 'scipy.stats']"], res.stdout

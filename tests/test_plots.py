import os

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

from team import fits as F
from team import plots as P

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

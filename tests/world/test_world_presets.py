import pytest

from benchmark.errors import BenchmarkError
from benchmark.world.cities import CITIES, CityStyle
from benchmark.world.generate import default_root, plan_runs
from benchmark.world.presets import PRESETS, preset


@pytest.mark.parametrize("name", list(PRESETS))
def test_plan_follows_the_canonical_partition(name):
    runs = plan_runs(preset(name), 0)
    assert {(r.track, r.precipitation) for r in runs if r.split == "train"} == {("Moscow", "kNoPrecipitation")}
    for split, shifted in (("development", {"Skolkovo", "Innopolis", "Modiin"}), ("evaluation", {"AnnArbor", "TelAviv"})):
        tracks = {r.track for r in runs if r.split == split}
        assert tracks == shifted | {"Moscow"}
        assert {r.precipitation for r in runs if r.split == split and r.track == "Moscow"} == {"kNoPrecipitation"}
        assert {r.precipitation for r in runs if r.split == split} == {"kNoPrecipitation", "kRain", "kSnow"}
    assert len({r.seed for r in runs}) == len(runs)  # train and evaluation Moscow never share a seed
    assert len({r.key for r in runs}) == len(runs)


def test_every_track_has_a_style():
    assert set(CITIES) == {"Moscow", "Skolkovo", "Innopolis", "Modiin", "AnnArbor", "TelAviv"}


def test_bad_fleet_is_rejected():
    base = CITIES["Moscow"]
    with pytest.raises(BenchmarkError, match="fleet probabilities must sum to 1"):
        CityStyle(**{**base.__dict__, "fleet": (("car", 0.5),)})


def test_default_root_honours_xdg(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_root("small") == tmp_path / "shifts-bench" / "small-v2"


def test_unknown_preset_name():
    with pytest.raises(BenchmarkError, match="unknown preset 'x'"):
        preset("x")

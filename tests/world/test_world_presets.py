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


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_planned_run_is_read_back_by_one_canonical_part(name):
    """The world plans from the data layer's partition: each run's scenes land in exactly one part of
    the splits open_split reads (none is simulated and then dropped), shifted exactly when planned so."""
    from benchmark.data.splits import SPLITS

    parts = {part for parts in SPLITS.values() for part in parts}
    for run in plan_runs(preset(name), 0):
        found = [p for p in parts if p.folder == run.split and run.track in p.tracks
                 and run.precipitation in p.precipitation]
        assert len(found) == 1, run
        assert found[0].is_ood == (run.track != "Moscow"), run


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


def _counts(p):
    """Runs and recorded seconds per (split, track, precipitation) of a preset's plan."""
    out = {}
    for split, track, w, _, _, record_s in p.plan():
        runs, seconds = out.get((split, track, w), (0, 0.0))
        out[(split, track, w)] = (runs + 1, seconds + record_s)
    return out


def test_large_is_the_default_25_times_over_in_every_split_city_and_weather():
    default, large = _counts(preset("default")), _counts(preset("large"))
    assert default.keys() == large.keys()
    for key, (runs, seconds) in default.items():
        assert large[key] == (25 * runs, 25 * seconds), key
    big = preset("large")
    assert (big.warmup_s, big.cut, big.shard_size) == (preset("default").warmup_s, preset("default").cut, 1000)
    train = [r for r in plan_runs(big, 0) if r.split == "train"]
    assert {r.district for r in train} == set(range(200))  # every district, five runs each
    assert {sum(r.district == d for r in train) for d in range(200)} == {5}


def test_large_holds_the_default_train_and_in_distribution_runs_and_no_default_evaluation_run_in_train():
    default, large = plan_runs(preset("default"), 0), plan_runs(preset("large"), 0)
    seeds = {r.key: r.seed for r in large}
    moscow = [r for r in default if r.track == "Moscow"]
    assert moscow and all(seeds.get(r.key) == r.seed for r in moscow)  # the same runs, so the same scenes
    large_train = {r.seed for r in large if r.split == "train"}
    assert not large_train & {r.seed for r in default if r.split != "train"}

import dataclasses

import pytest
from typer.testing import CliRunner

from baselines.registry import BASELINES, config_from_dict, config_to_dict, get_baseline
from benchmark.errors import BenchmarkError
from benchmark.registry import Registry, UnknownNameError


def test_unknown_name_answers_with_the_closest_names():
    with pytest.raises(UnknownNameError, match=r"unknown baseline 'cnnn'; did you mean 'cnn'\?"):
        get_baseline("cnnn")


def test_unknown_name_lists_every_baseline():
    with pytest.raises(UnknownNameError, match="known: cnn, constant_velocity, vit_transformer"):
        get_baseline("xyz")


def test_duplicate_registration_names_both_entries():
    first = r"('baselines.cnn:SPEC'|BaselineSpec\('cnn'\))"  # the string until the entry is imported
    with pytest.raises(BenchmarkError, match=rf"baseline 'cnn' is registered twice: {first} and 'other:SPEC'$"):
        BASELINES.register("cnn", "other:SPEC")
    assert get_baseline("cnn").name == "cnn"  # the first entry is kept


def test_duplicate_registration_in_a_fresh_registry():
    registry = Registry("baseline")
    registry.register("a", object())
    with pytest.raises(BenchmarkError, match="registered twice"):
        registry.register("a", object())


def test_unknown_preset_answers_with_the_closest_presets():
    expected = r"unknown preset 'cpu_smal' of baseline 'vit_transformer'; did you mean 'cpu_small'"
    with pytest.raises(BenchmarkError, match=expected):
        get_baseline("vit_transformer").config("cpu_smal")


@pytest.mark.parametrize("name", BASELINES.names())
def test_spec_is_complete(name):
    spec = get_baseline(name)
    assert spec.name == name
    assert spec.default_preset in spec.presets
    assert spec.description and "\n" not in spec.description
    for config in spec.presets.values():
        assert isinstance(config, spec.config_cls)


@pytest.mark.parametrize("name", BASELINES.names())
def test_config_round_trips_through_a_dict(name):
    spec = get_baseline(name)
    for config in spec.presets.values():
        assert config_from_dict(spec.config_cls, config_to_dict(config)) == config


def test_config_from_dict_rejects_unknown_fields():
    spec = get_baseline("cnn")
    data = config_to_dict(spec.config("tiny"))
    data["model"]["widht_mult"] = 2.0
    with pytest.raises(BenchmarkError, match="CNNConfig has no field"):
        config_from_dict(spec.config_cls, data)


def test_presets_are_frozen():
    config = get_baseline("cnn").config("tiny")
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.model.feature_dim = 3


def test_bench_list_baselines_shows_names_presets_and_descriptions():
    from benchmark.cli import _register_commands, app

    _register_commands()
    out = CliRunner().invoke(app, ["list", "baselines"], env={"COLUMNS": "250"})
    assert out.exit_code == 0, out.output
    for name in BASELINES:
        spec = get_baseline(name)
        assert name in out.output
        assert spec.description in out.output
        for preset in spec.presets:
            assert preset in out.output

"""The baseline registry: name -> :class:`BaselineSpec`, each imported only when asked for.

Registering a baseline here enrols it in the contract test (``tests/baselines/test_contract.py``)
and in ``bench list baselines``. Entries are ``"module:attribute"`` strings so that importing this
module never imports torch.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from baselines.prediction import Predictor
from benchmark.errors import BenchmarkError
from benchmark.registry import Registry


@dataclass(frozen=True)
class BaselineSpec:
    """What the registry knows about one baseline.

    Attributes:
        name: registry name, e.g. ``"cnn"``.
        description: one line for ``bench list baselines``.
        config_cls: the frozen config dataclass of the baseline.
        presets: preset name -> config instance.
        default_preset: the preset used when none is named.
        factory: ``(config, seed) -> object``; a :class:`Predictor` when ``trains`` is False, else one
            freshly initialised ``torch.nn.Module`` (one ensemble member) with the interface of
            :mod:`baselines.predict`.
        trains: whether the baseline has to be trained before it predicts.
        needs_raster: whether it reads the raster (False skips drawing them).
    """

    name: str
    description: str
    config_cls: type
    presets: Mapping[str, Any]
    default_preset: str
    factory: Callable[[Any, int], Any]
    trains: bool
    needs_raster: bool = True

    def __repr__(self) -> str:  # short: it appears in registry messages
        return f"BaselineSpec({self.name!r})"

    def config(self, preset: str | None = None) -> Any:
        """The config of ``preset`` (the default preset when None); unknown names get "did you mean"."""
        preset = self.default_preset if preset is None else preset
        if preset not in self.presets:
            close = difflib.get_close_matches(preset, self.presets, n=3, cutoff=0.4)
            hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
            raise BenchmarkError(
                f"unknown preset {preset!r} of baseline {self.name!r}; {hint}known: {', '.join(self.presets)}"
            )
        return self.presets[preset]

    def predictor(self, config: Any, seed: int = 0) -> Predictor:
        """A ready predictor: built directly, or (learned baselines) untrained members seeded from ``seed``."""
        if not self.trains:
            return self.factory(config, seed)
        from baselines.predict import ModelPredictor

        members = [self.factory(config, seed + m) for m in range(config.ensemble.size)]
        return ModelPredictor(members, ensemble=config.ensemble, seed=seed)


BASELINES: Registry[BaselineSpec] = Registry("baseline")
BASELINES.register("constant_velocity", "baselines.constant_velocity:SPEC")
BASELINES.register("cnn", "baselines.cnn:SPEC")
BASELINES.register("vit_transformer", "baselines.vit_transformer:SPEC")


def get_baseline(name: str) -> BaselineSpec:
    """The spec registered as ``name``; an unknown name raises with the closest names."""
    return BASELINES.get(name)


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-able dict of a (nested) config dataclass; tuples become lists."""
    return dataclasses.asdict(config)


def config_from_dict(cls: type, data: Mapping[str, Any]) -> Any:
    """Rebuild a (nested) frozen config dataclass from :func:`config_to_dict` output.

    Raises:
        BenchmarkError: a key the dataclass does not have, or a missing key without a default.
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise BenchmarkError(f"{cls.__name__} has no field(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    values = {}
    for name, value in data.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
            value = config_from_dict(hint, value)
        elif isinstance(value, list):
            value = _to_tuple(value)
        values[name] = value
    try:
        return cls(**values)
    except TypeError as error:
        raise BenchmarkError(f"cannot build {cls.__name__} from {dict(data)!r}: {error}") from error


def _to_tuple(value: Any) -> Any:
    return tuple(_to_tuple(v) for v in value) if isinstance(value, list) else value

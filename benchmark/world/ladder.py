"""The shift-severity ladder: evaluation sets from no shift to severe shift, beside the canonical splits.

Written by ``bench data generate --ladder`` under ``<root>/ladder/``: one folder per level in the
Shifts layout (``<folder>/evaluation_pb``, ``<folder>/evaluation_tags.txt``), whose ground truth is
all of its scenes, and ``ladder.json`` listing the levels in order of severity::

    {"schema_version": 1, "levels": [{"level": 0, "name": "none", "folder": "0-none",
                                      "description": "..."}, ...]}

Every level is simulated afresh (its own seeds; the shifted levels on districts of their own), so no
scene of the ladder is in a canonical split.
"""

from __future__ import annotations

from dataclasses import dataclass

from benchmark.world.presets import EVAL_SHIFTED_TRACKS, IN_DISTRIBUTION_TRACK, Preset

LADDER_DIR = "ladder"
LADDER_FILE = "ladder.json"
LADDER_SCHEMA_VERSION = 1
# shifted levels draw districts from this index on, apart from the canonical splits' districts
FRESH_DISTRICTS = 50


@dataclass(frozen=True)
class Level:
    """One rung of the ladder.

    Attributes:
        level: severity rank, 0 = no shift.
        name: short name; the folder is ``<level>-<name>``.
        description: what the level changes relative to the training data.
        cities: city styles simulated (keys of ``CITIES`` or ``LADDER_CITIES``).
        weathers: precipitations simulated.
        moscow_districts: whether runs use the training districts (else fresh districts of each city).
        runs_factor: multiplies the level's runs per (city, weather) (sparse levels record more).
    """

    level: int
    name: str
    description: str
    cities: tuple[str, ...]
    weathers: tuple[str, ...]
    moscow_districts: bool = False
    runs_factor: int = 1

    @property
    def folder(self) -> str:
        """Folder of the level under ``<root>/ladder``."""
        return f"{self.level}-{self.name}"

    @property
    def split(self) -> str:
        """Name of the level's runs in the generation plan."""
        return f"ladder-{self.folder}"


LEVELS: tuple[Level, ...] = (
    Level(0, "none", "Moscow's training districts at other times, no precipitation (no shift)",
          (IN_DISTRIBUTION_TRACK,), ("kNoPrecipitation",), moscow_districts=True),
    Level(1, "weather", "Moscow's training districts under rain and snow (noisier tracks, slower, "
          "more cautious drivers)", (IN_DISTRIBUTION_TRACK,), ("kRain", "kSnow"), moscow_districts=True),
    Level(2, "cities", "the evaluation's shifted cities (AnnArbor, TelAviv) on districts of their own, "
          "under no precipitation, rain and snow (the default shift)",
          EVAL_SHIFTED_TRACKS, ("kNoPrecipitation", "kRain", "kSnow")),
    Level(3, "severe", "left-hand traffic on tangled sharp-angled streets with very narrow lanes, right "
          "before left and aggressive drivers, under rain and snow (families and rules never seen in training)",
          ("TelAviv-severe",), ("kRain", "kSnow"), runs_factor=3),
)


def ladder_plan(p: Preset) -> list[tuple[str, str, str, int, int, float]]:
    """(split, city, precipitation, district, run index, recorded seconds) of every ladder run.

    Levels on Moscow make ``in_distribution_runs`` runs per weather on the training districts
    (starting past those of development and evaluation); the other levels make ``shifted_runs``
    runs (times the level's ``runs_factor``) per (city, weather), each on a fresh district.
    """
    runs: list[tuple[str, str, str, int, int, float]] = []
    n = p.moscow_districts
    for lv in LEVELS:
        for j, w in enumerate(lv.weathers):
            for c in lv.cities:
                if lv.moscow_districts:
                    count = max(1, p.in_distribution_runs // len(lv.weathers))
                    districts = [(3 * (k + j * count) + 2) % n for k in range(count)]
                    runs += [(lv.split, c, w, d, districts[:k].count(d), p.in_record_s) for k, d in enumerate(districts)]
                else:
                    count = p.shifted_runs * lv.runs_factor
                    runs += [(lv.split, c, w, FRESH_DISTRICTS + j * count + i, 0, p.shifted_record_s)
                             for i in range(count)]
    return runs

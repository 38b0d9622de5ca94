"""The tag vocabulary of the Shifts schema, read from the schema itself (``shifts.proto``).

A ground truth's ``tag_<name>`` columns carry these: scene tags as enum names, trajectory tags as bool.
"""

from __future__ import annotations

from benchmark.formats import shifts_pb2

TRAJECTORY_TAGS: tuple[str, ...] = tuple(shifts_pb2.TrajectoryTag.keys())  # column order = enum value
SCENE_TAG_FIELDS: tuple[str, ...] = tuple(f.name for f in shifts_pb2.SceneTags.DESCRIPTOR.fields)

"""The Shifts ``Submission`` protobuf (``.pb``) as arrays, read and written without per-point objects.

Schema (``proto/shifts.proto``, package ``neurips_dataset``)::

    Submission       { repeated ObjectPrediction predictions = 1; }
    ObjectPrediction { uint64 track_id = 1; string scene_id = 2;
                       repeated WeightedTrajectory weighted_trajectories = 3;
                       float uncertainty_measure = 4; bool is_ood = 5; }
    WeightedTrajectory { Trajectory trajectory = 1; float weight = 2; }
    Trajectory       { repeated Vector3 points = 1; }
    Vector3          { double x = 1; double y = 2; double z = 3; }

Reading (:mod:`benchmark.formats.pb.decode`) follows protobuf semantics: fields in any order, unknown
fields skipped, a repeated scalar's last occurrence wins, a message field given twice is merged (its
points concatenated), omitted fields read as 0 (so an omitted ``uncertainty_measure`` is 0.0). ``z`` is
ignored: the Shifts submission format predicts x and y only. Writing (:mod:`benchmark.formats.pb.encode`)
produces the bytes the generated classes' ``SerializeToString()`` would (fields in number order, zero
values omitted; ``-0.0`` is written), which the tests check.

Requests with different numbers of modes come back padded to the largest count with a ``mode_mask``;
padded modes are zeros. A trajectory that does not have exactly ``T`` points is not an error of the
file but of its content: it is returned in ``DecodedPredictions.point_counts`` for the checker.

A reader can bound what a hostile file costs (:class:`DecodeLimits`, set by
:mod:`benchmark.formats.raw` from :mod:`benchmark.formats.limits`): the number of requests and the
fields of any one message (both checked while scanning, before the arrays are allocated), the modes
kept per request (the arrays are padded to at most that many; the true counts are returned) and the
length of a scene id.
"""

from __future__ import annotations

from benchmark.formats.pb.decode import (
    NO_LIMITS,
    DecodedPredictions,
    DecodeLimits,
    decode_predictions,
    read_predictions,
)
from benchmark.formats.pb.encode import encode_predictions, write_predictions

__all__ = [
    "NO_LIMITS",
    "DecodeLimits",
    "DecodedPredictions",
    "decode_predictions",
    "encode_predictions",
    "read_predictions",
    "write_predictions",
]

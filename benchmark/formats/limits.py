"""What the readers accept before they read: caps that keep a hostile file's cost in line with its size.

A compressed ``.npz`` member can declare (and honestly decompress to) gigabytes from a file of a few
megabytes, and a ``.pb`` of tiny empty messages decodes to tables many times its size. So every
``.npz`` member's header (dtype and shape) is checked against these caps and the expected layout
before its data is read (:mod:`benchmark.formats.npy`), and then read through a reader bounded by
the size the header declares. A ``.pb`` is refused before parsing when the file is larger than the
caps allow, and while scanning when it holds too many requests or a message of too many fields;
modes beyond 25 per request are counted, not decoded, and it is scanned a few megabytes at a time
(:mod:`benchmark.formats.pb`).

The caps are generous for any real submission; a legitimate file above one is refused with a message
that names the cap, which is set here.
"""

from __future__ import annotations

MAX_REQUESTS = 10_000_000  # N of a file read without ground truth to compare with
# with ground truth, a file may hold up to this many times its N requests: a file with duplicated or
# unknown requests is still read, so that the checker can name each of them, and its cost stays
# proportional to the ground truth's
REQUESTS_PER_TRUTH = 2
MAX_ID_CHARS = 256  # characters of one scene id (and of one scene-tag value in ground truth)
MAX_METADATA_CHARS = 1_000_000  # characters of the metadata JSON
MAX_MEMBER_BYTES = 8 * 2**30  # data of one .npz member once decompressed (1.7 M requests of 25 modes)
MAX_PB_BYTES = 8 * 2**30  # size of a .pb file (about 3 M requests of 5 modes, 2.6 kB each written canonically)
# bytes one request may take in a .pb: 25 modes of 25 points with x, y and z set, a 256-byte scene id
# and every scalar field take about 19 kB
MAX_PB_BYTES_PER_REQUEST = 32 * 1024
# fields of one nested .pb message (a request, a mode, a trajectory, a point): a request of 25 modes
# has about 30 and a trajectory 25; decoding costs a pass over the messages per field of the longest
MAX_PB_MESSAGE_FIELDS = 1000


def max_requests(reference_n: int | None) -> int:
    """The most requests a file may hold: ``REQUESTS_PER_TRUTH * reference_n``, else ``MAX_REQUESTS``.

    Args:
        reference_n: N of the ground truth the file will be checked against, or None.
    """
    return MAX_REQUESTS if reference_n is None else REQUESTS_PER_TRUTH * int(reference_n)


def max_pb_bytes(reference_n: int | None) -> int:
    """The largest ``.pb`` file read: ``MAX_PB_BYTES``, and with ground truth at most
    ``MAX_PB_BYTES_PER_REQUEST`` per request it allows (:func:`max_requests`)."""
    if reference_n is None:
        return MAX_PB_BYTES
    return min(MAX_PB_BYTES, max_requests(reference_n) * MAX_PB_BYTES_PER_REQUEST)


def cap_text(reference_n: int | None) -> str:
    """Where the cap of :func:`max_requests` comes from, for messages."""
    if reference_n is None:
        return "MAX_REQUESTS in benchmark/formats/limits.py"
    return f"{REQUESTS_PER_TRUTH} x the ground truth's {reference_n} requests"


def size_text(n_bytes: int) -> str:
    """``n_bytes`` for messages: ``"2.1 GB"``, ``"950 kB"``, ``"17 bytes"``."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes} bytes"

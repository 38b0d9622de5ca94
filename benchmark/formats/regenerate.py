"""Regenerate ``shifts_pb2.py`` from ``proto/shifts.proto``.

Run ``python -m benchmark.formats.regenerate`` (needs ``grpcio-tools``) after editing the schema;
the generated module is committed so that an install needs no protobuf compiler.
"""

from __future__ import annotations

import sys
from pathlib import Path


def main() -> int:
    """Compile the schema next to this file; returns protoc's exit status."""
    from grpc_tools import protoc  # only needed by maintainers

    here = Path(__file__).resolve().parent
    status = protoc.main(
        ["protoc", f"--proto_path={here / 'proto'}", f"--python_out={here}", str(here / "proto" / "shifts.proto")]
    )
    return int(status)


if __name__ == "__main__":
    sys.exit(main())

"""Receiving an upload: the multipart body streamed to disk, its size capped while it is read, then stored
under its content's sha256.

Nothing is buffered whole in memory: each chunk of the body is parsed as it arrives, the file part is
written to a temporary file beside the store (hashed on the way) and the body is refused as soon as it
passes the cap (the temporary file removed). A stored file is fsynced and renamed onto
``files/<sha[:2]>/<sha><suffix>`` before any row names it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from benchmark.formats.limits import size_text
from benchmark.text import clean_text

SUFFIXES = (".npz", ".pb")
MAX_FIELD_BYTES = 4096  # a form field other than the file (the token)
MAX_FILE_NAME_CHARS = 200


class UploadError(Exception):
    """A request whose body is refused: ``status`` is the HTTP status, ``str()`` the one-line reason."""

    def __init__(self, status: int, message: str) -> None:
        self.status = status
        super().__init__(message)


@dataclass
class Upload:
    """A received file part: its cleaned name and suffix, the temporary file, its size and sha256."""

    file_name: str
    suffix: str
    path: Path
    n_bytes: int
    sha256: str
    fields: dict[str, str] = field(default_factory=dict)


def clean_file_name(name: str) -> tuple[str, str]:
    """The last component of an uploaded name (no folders, no ``..``), cleaned, and its lower-case suffix.

    Raises:
        UploadError: 415 for a name that is not ``.npz`` or ``.pb``.
    """
    base = name.replace("\\", "/").rsplit("/", 1)[-1].strip()
    base = clean_text(base, MAX_FILE_NAME_CHARS).lstrip(".") or "submission"
    suffix = Path(base).suffix.lower()
    if suffix not in SUFFIXES:
        raise UploadError(415, f"the uploaded file {base!r} must be a .npz or .pb submission; got "
                          f"{suffix or 'no suffix'}")
    return base, suffix


class _Parts:
    """The callbacks of the multipart parser: small fields kept, the one file part written to ``sink``."""

    def __init__(self, tmp_dir: Path, before_file: Callable[[Mapping[str, str]], None]) -> None:
        self.tmp_dir, self.before_file = tmp_dir, before_file
        self.fields: dict[str, str] = {}
        self.upload: Upload | None = None
        self._headers: dict[str, str] = {}
        self._name, self._value = b"", b""
        self._field: tuple[str, bytearray] | None = None
        self._file = None
        self._digest = hashlib.sha256()

    def on_part_begin(self) -> None:
        self._headers, self._field = {}, None

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._name += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._value += data[start:end]

    def on_header_end(self) -> None:
        self._headers[self._name.decode("latin-1").lower()] = self._value.decode("latin-1")
        self._name, self._value = b"", b""

    def on_headers_finished(self) -> None:
        from python_multipart.multipart import parse_options_header

        _, options = parse_options_header(self._headers.get("content-disposition", ""))
        name = options.get(b"name", b"").decode("utf-8", "replace")
        if b"filename" not in options:
            self._field = (name, bytearray())
            return
        if self.upload is not None:
            raise UploadError(400, "the request holds more than one file; send one submission at a time")
        self.before_file(self.fields)
        file_name, suffix = clean_file_name(options[b"filename"].decode("utf-8", "replace"))
        fd, tmp = tempfile.mkstemp(prefix=".upload.", suffix=suffix, dir=self.tmp_dir)
        self._file = os.fdopen(fd, "wb")
        self.upload = Upload(file_name, suffix, Path(tmp), 0, "", self.fields)

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._field is not None:
            self._field[1].extend(chunk)
            if len(self._field[1]) > MAX_FIELD_BYTES:
                raise UploadError(413, f"the form field {self._field[0]!r} is longer than {MAX_FIELD_BYTES} bytes")
        elif self._file is not None:
            self._file.write(chunk)
            self._digest.update(chunk)
            self.upload.n_bytes += len(chunk)

    def on_part_end(self) -> None:
        if self._field is not None:
            self.fields[self._field[0]] = self._field[1].decode("utf-8", "replace")
            self._field = None
        elif self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None
            self.upload.sha256 = self._digest.hexdigest()

    def discard(self) -> None:
        if self._file is not None:
            self._file.close()
        if self.upload is not None:
            with contextlib.suppress(FileNotFoundError):
                self.upload.path.unlink()


def _boundary(content_type: str) -> bytes:
    from python_multipart.multipart import parse_options_header

    kind, options = parse_options_header(content_type)
    if kind != b"multipart/form-data" or not options.get(b"boundary"):
        raise UploadError(415, "a submission is sent as multipart/form-data with the file in a field 'file'; got "
                          f"Content-Type {content_type or 'none'!r}")
    return options[b"boundary"]


async def receive(stream: AsyncIterator[bytes], content_type: str, content_length: str | None, tmp_dir: Path,
                  max_bytes: int, before_file: Callable[[Mapping[str, str]], None] = lambda fields: None) -> Upload:
    """Read a multipart body holding one submission file into a temporary file under ``tmp_dir``.

    Args:
        stream: the body's chunks; content_type, content_length: the request's headers.
        max_bytes: the largest body accepted; a larger one is refused by its length header before it is
            read, or while it is read.
        before_file: called with the fields read so far when the file part starts; it may raise
            :class:`UploadError` (the web form's token is checked there, before the file is written).

    Raises:
        UploadError: with its status (413 too large, 415 wrong type, 400 malformed or no file); nothing is
            left on disk then.
    """
    from python_multipart.multipart import MultipartParser

    too_large = UploadError(413, f"the upload is larger than this server accepts ({size_text(max_bytes)}); "
                            "nothing was stored")
    if content_length and content_length.isdigit() and int(content_length) > max_bytes:
        raise too_large
    parts = _Parts(tmp_dir, before_file)
    callbacks = {name: getattr(parts, name) for name in ("on_part_begin", "on_header_field", "on_header_value",
                                                         "on_header_end", "on_headers_finished", "on_part_data",
                                                         "on_part_end")}
    parser = MultipartParser(_boundary(content_type), callbacks)
    received = 0
    try:
        async for chunk in stream:
            received += len(chunk)
            if received > max_bytes:
                raise too_large
            parser.write(chunk)
        parser.finalize()
    except UploadError:
        parts.discard()
        raise
    except Exception as error:  # noqa: BLE001 (the parser's own errors on a malformed body)
        parts.discard()
        raise UploadError(400, f"the multipart body cannot be read: {type(error).__name__}: {error}") from error
    if parts.upload is None or not parts.upload.sha256:
        parts.discard()
        raise UploadError(400, "the request holds no complete file: send the submission in a field 'file'")
    return parts.upload


def store(upload: Upload, files_dir: Path) -> Path:
    """Move the received file onto its content address (atomically; a file already there is kept)."""
    final = files_dir / upload.sha256[:2] / f"{upload.sha256}{upload.suffix}"
    final.parent.mkdir(parents=True, exist_ok=True)
    if final.is_file():
        upload.path.unlink()
    else:
        os.replace(upload.path, final)
        directory = os.open(final.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)
    upload.path = final
    return final

"""Atomic file writes (a reader sees the old file or the complete new one, never a part), the rule every
output path meets, folder locks and file hashes."""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from benchmark.errors import BenchmarkError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto exactly ``path``.

    Missing parent folders are created. On an exception the temporary file is removed and ``path`` is
    left as it was. The temporary name ends in the final suffix in lower case, so that writers which
    dispatch on it or add their own (``np.savez`` appends ``.npz`` to any other ending) write the
    temporary file itself, for ``out.NPZ`` as for ``out.npz``.

    Raises:
        BenchmarkError: ``path`` is a folder, or its folder cannot be made or written in (one line
            naming the path and the reason).

    Example:
        >>> with atomic_path("out/result.json") as tmp:  # doctest: +SKIP
        ...     tmp.write_text("{}")
    """
    final = Path(path)
    if final.is_dir():
        raise BenchmarkError(f"cannot write {os.fspath(final)}: it is a folder; expected a file")
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".tmp{final.suffix.lower()}",
                                    dir=final.parent)
    except OSError as error:
        raise BenchmarkError(f"cannot write {os.fspath(final)}: {_reason(error)}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        # mkstemp makes the file private (0600); give it the mode an ordinary new file would get
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        try:
            os.replace(tmp, final)
        except OSError as error:  # made a folder meanwhile, or the folder's permissions changed
            raise BenchmarkError(f"cannot write {os.fspath(final)}: {_reason(error)}") from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _reason(error: OSError) -> str:
    """The reason of an OSError in words, without the path (the message names it once)."""
    if isinstance(error, IsADirectoryError):
        return "it is a folder; expected a file"
    if isinstance(error, (FileExistsError, NotADirectoryError)):  # a file where its folder would be
        return f"{error.filename} is a file, not a folder"
    return (error.strerror or str(error)).lower()


def check_output_file(path: str | os.PathLike[str], suffixes: Sequence[str] = (), *,
                      make_parents: bool = False) -> Path:
    """The absolute path of an output file, checked before any work is done.

    The rule every command's output file meets: its suffix is one of ``suffixes`` (compared in lower
    case; any when empty); it is not a folder; its folder exists (or, with ``make_parents``, the
    nearest existing folder above it does) and this process may write in it.

    Raises:
        BenchmarkError: naming the path and each problem found.
    """
    given = os.fspath(path)
    out = Path(os.path.abspath(given))
    problems = []
    suffix = out.suffix.lower()
    if suffixes and suffix not in suffixes:
        problems.append(f"must end in {' or '.join(suffixes)}; got {suffix or 'no suffix'!r}")
    if out.is_dir():
        problems.append("it is a folder; expected a file")
    problems += _folder_problems(out.parent, make_parents)
    if problems:
        raise BenchmarkError(f"output {given}: {'; '.join(problems)}")
    return out


def check_output_folder(path: str | os.PathLike[str], *, make_parents: bool = False) -> Path:
    """The absolute path of an output folder, checked before any work is done.

    It is a folder this process may write in, or does not exist yet and its parent (or, with
    ``make_parents``, the nearest existing folder above it) is one.

    Raises:
        BenchmarkError: naming the path and the problem found.
    """
    given = os.fspath(path)
    out = Path(os.path.abspath(given))
    if out.exists() and not out.is_dir():
        problems = ["it is a file; expected a folder"]
    elif out.is_dir():
        problems = [] if os.access(out, os.W_OK | os.X_OK) else [f"permission denied: cannot write in {out}"]
    else:
        problems = _folder_problems(out.parent, make_parents)
    if problems:
        raise BenchmarkError(f"output folder {given}: {'; '.join(problems)}")
    return out


def _folder_problems(folder: Path, make_parents: bool) -> list[str]:
    """Why files cannot be made in ``folder`` (made first when ``make_parents``); empty when they can."""
    existing = folder
    while make_parents and not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.exists():
        return [f"folder {existing} does not exist"]
    if not existing.is_dir():
        return [f"{existing} is a file, not a folder"]
    if not os.access(existing, os.W_OK | os.X_OK):
        return [f"permission denied: cannot write in {existing}"]
    return []


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


@contextlib.contextmanager
def exclusive_lock(path: str | os.PathLike[str], on_wait: Callable[[str], None] | None = None) -> Iterator[None]:
    """Hold an exclusive advisory lock (``flock``) on ``path`` for the ``with`` block.

    When another process holds it, ``on_wait`` is called once with that holder's description (its
    pid, written into the file by whoever holds the lock) and the call blocks until the lock is free;
    an ``on_wait`` that raises refuses to wait (the exception leaves the call, no lock taken).
    The lock goes with the process: a killed holder releases it.
    """
    import fcntl

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "a+", encoding="utf-8") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            held = True
        except BlockingIOError:
            held = False
        if not held:
            f.seek(0)
            holder = f.read().strip() or "another process"
            if on_wait is not None:
                on_wait(holder)
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            f.seek(0)
            f.truncate()
            f.write(f"process {os.getpid()}")
            f.flush()
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()

"""Reusable memory for whole batches, and its passage from a DataLoader worker to the main process.

A batch of 32 rasters of 17 x 128 x 128 float32 is 36 MB. Drawn into a fresh array and sent from a
worker the usual way (torch moves each tensor into a new shared-memory segment), every batch costs
one zero-filled page fault per 4 KiB on the worker side, another per 4 KiB when the main process
reads it, and the creation and removal of the segments: about as much CPU as drawing the rasters.

Here a process keeps a few *slots*, each one block of memory that holds every array of a batch. A
worker's slots are memory files (``memfd``) mapped once by the worker and once by the main process,
so after the first batches no page is faulted or zeroed again. A slot is reused only when nothing
can still see its previous batch:

* in the process that filled it, the arrays handed out all keep one small owner object
  (:class:`_Region`) alive; the slot is busy while that object lives;
* a batch sent to the main process marks the slot busy in the slot's header (a byte in the shared
  memory itself) when it is pickled; the main process clears the byte when the last array of the
  batch it rebuilt is garbage collected (pinned copies, views, ``.numpy()`` results all count).

When every slot is busy (a user keeping many batches) the pool hands out fresh memory instead, so
correctness never depends on how the batches are used; only the speed does. A batch that is sent
but never received (a loader dropped mid-epoch) leaves its slot busy for good; the pool then works
with fewer slots.

The main process keeps its mappings of worker slots in a module-level table, a cache only: a
mapping is found again by the memory file's identity and a random token in its header, and the
mappings of workers that have exited are dropped when a new slot is first seen.
"""

from __future__ import annotations

import mmap
import os
import secrets
import weakref
from collections import OrderedDict
from collections.abc import Sequence
from multiprocessing.reduction import DupFd
from typing import Any

import numpy as np
import torch

_HEADER = 64  # bytes before the arrays: busy flag (byte 0), owner pid (8..16), slot token (16..32)
_ALIGN = 64  # each array starts on a 64-byte boundary
_MAPPED: OrderedDict[tuple[int, int], mmap.mmap] = OrderedDict()  # main process: slots of workers, mapped once
_MAX_MAPPED = 16  # enough for 4 workers' slots; beyond, a slot is mapped again (slower, still correct)


class _Region:
    """Owner of one batch's view of a slot: numpy arrays made from it keep it (and the memory) alive,
    and their views too, so its death means no array of the batch is left."""

    def __init__(self, buffer: Any, address: int, nbytes: int) -> None:
        self._buffer = buffer  # keeps the mapping alive
        self.__array_interface__ = {"shape": (nbytes,), "typestr": "|u1", "data": (address, False), "version": 3}


def _address(buffer: Any) -> int:
    return np.frombuffer(buffer, dtype=np.uint8).ctypes.data


def _layout(specs: Sequence[tuple[str, tuple[int, ...], np.dtype]]) -> tuple[list[int], int]:
    """Byte offsets of the arrays of ``specs`` after the header, and the bytes needed in all."""
    offsets, end = [], _HEADER
    for _, shape, dtype in specs:
        offsets.append(end)
        end += -(-int(np.prod(shape)) * np.dtype(dtype).itemsize // _ALIGN) * _ALIGN
    return offsets, end


def _views(region: _Region, specs, offsets) -> dict[str, np.ndarray]:
    base = np.asarray(region)  # base is the region object, which every view below keeps
    return {key: base[off : off + int(np.prod(shape)) * np.dtype(dtype).itemsize].view(dtype).reshape(shape)
            for (key, shape, dtype), off in zip(specs, offsets)}


class _Slot:
    """One block of memory: anonymous in the main process, a memory file in a worker."""

    def __init__(self, nbytes: int, shared: bool) -> None:
        self.nbytes, self.fd = nbytes, None
        if shared:
            self.fd = os.memfd_create("benchmark-batch", os.MFD_CLOEXEC)
            os.ftruncate(self.fd, nbytes)
            self.memory: Any = mmap.mmap(self.fd, nbytes)
            header = np.frombuffer(self.memory, dtype=np.uint8, count=_HEADER)
            header[8:16] = np.frombuffer(np.int64(os.getpid()).tobytes(), np.uint8)
            header[16:32] = np.frombuffer(secrets.token_bytes(16), np.uint8)
        else:
            self.memory = np.empty(nbytes, dtype=np.uint8)
        self.header = np.frombuffer(self.memory, dtype=np.uint8, count=_HEADER)
        if not shared:
            self.header[0] = 0  # not busy (np.empty leaves the byte undefined)
        self.address = _address(self.memory)
        self.region: weakref.ref | None = None

    def free(self) -> bool:
        # the local owner first: once it is gone, a pickling that marked the header has happened
        return (self.region is None or self.region() is None) and self.header[0] == 0

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class BatchPool:
    """A few reusable slots for the arrays of one batch (see the module docstring).

    Args:
        shared: slots in memory files that a batch can be sent through to another process (for a
            DataLoader worker); otherwise ordinary memory.
        max_slots: slots kept; more batches alive at once get fresh memory.
    """

    def __init__(self, shared: bool, max_slots: int = 4) -> None:
        self.shared = shared and hasattr(os, "memfd_create")
        self.max_slots = max_slots
        self.pid = os.getpid()
        self._slots: list[_Slot] = []

    def take(self, specs: Sequence[tuple[str, tuple[int, ...], np.dtype]]) -> PooledArrays:
        """Uninitialised arrays of the given (key, shape, dtype), all in one free slot."""
        offsets, nbytes = _layout(specs)
        slot = next((s for s in self._slots if s.nbytes >= nbytes and s.free()), None)
        if slot is None:
            small = next((k for k, s in enumerate(self._slots) if s.free()), None)
            if small is not None:  # a free slot too small for this batch: replace it
                self._slots.pop(small).close()
            keep = len(self._slots) < self.max_slots
            slot = _Slot(nbytes, self.shared and keep)  # not kept: ordinary memory, sent the usual way
            if keep:
                self._slots.append(slot)
        region = _Region(slot.memory, slot.address, nbytes)
        slot.region = weakref.ref(region)
        return PooledArrays(_views(region, specs, offsets), slot if slot.fd is not None else None, specs, offsets)


class PooledArrays:
    """The arrays of one batch in a slot (``arrays``: key -> array); :meth:`batch` makes the batch dict."""

    def __init__(self, arrays: dict[str, np.ndarray], slot: _Slot | None, specs, offsets) -> None:
        self.arrays, self._slot, self._specs, self._offsets = arrays, slot, specs, offsets

    def batch(self, extra: dict[str, Any], order: Sequence[str], in_slot: Sequence[str]) -> dict[str, Any]:
        """A batch dict with keys in ``order``: the arrays named in ``in_slot`` as tensors sharing the
        slot, the other arrays as tensors of their own (copies), plus ``extra`` (lists, ...). From a
        worker's shared slot it is a :class:`SlotBatch`, which pickles as a reference to the slot.

        Only the large arrays should stay in the slot: any tensor sharing it keeps the whole slot
        busy, so a caller that keeps a small array of every batch (the futures, say) would otherwise
        keep every batch's rasters alive."""
        tensors = {key: torch.from_numpy(a) for key, a in self.arrays.items() if key in in_slot}
        copies = {key: torch.from_numpy(a.copy()) for key, a in self.arrays.items() if key not in in_slot}
        values = {**tensors, **copies, **extra}
        values = {key: values[key] for key in order}
        return values if self._slot is None else SlotBatch(values, tensors, self)


class SlotBatch(dict):
    """A batch dict whose tensors live in a worker's shared slot. Pickled (to go to the main process),
    the tensors still unchanged travel as the slot's file descriptor and their places in it; the
    other values (or tensors replaced since) are pickled as usual."""

    def __init__(self, values: dict[str, Any], tensors: dict[str, torch.Tensor], pooled: PooledArrays) -> None:
        super().__init__(values)
        self._tensors, self._pooled = tensors, pooled

    def __reduce_ex__(self, protocol):
        pooled, slot = self._pooled, self._pooled._slot
        kept = [k for k, spec in enumerate(pooled._specs)
                if spec[0] in self._tensors and self.get(spec[0]) is self._tensors[spec[0]]]
        specs = [pooled._specs[k] for k in kept]
        offsets = [pooled._offsets[k] for k in kept]
        rest = {key: value for key, value in self.items() if key not in {s[0] for s in specs}}
        order = list(self)
        slot.header[0] = 1  # busy until the main process lets go of the batch
        token = bytes(slot.header[16:32])
        return _rebuild, (DupFd(slot.fd), slot.nbytes, token, specs, offsets, rest, order)


def _mapping(fd: int, nbytes: int, token: bytes) -> mmap.mmap:
    """The main process's mapping of a worker's slot, made on first sight and kept."""
    info = os.fstat(fd)
    key = (info.st_dev, info.st_ino)
    memory = _MAPPED.get(key)
    if memory is not None and len(memory) == nbytes and memory[16:32] == token:
        _MAPPED.move_to_end(key)
        return memory
    memory = mmap.mmap(fd, nbytes)
    _MAPPED[key] = memory
    for old in [k for k, m in _MAPPED.items() if k != key and not _alive(int.from_bytes(m[8:16], "little"))]:
        del _MAPPED[old]  # slots of workers that have exited
    while len(_MAPPED) > _MAX_MAPPED:
        _MAPPED.popitem(last=False)
    return memory


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _release(memory: mmap.mmap) -> None:
    memory[0] = 0


def _rebuild(dup: DupFd, nbytes: int, token: bytes, specs, offsets, rest: dict[str, Any],
             order: list[str]) -> dict[str, Any]:
    fd = dup.detach()
    try:
        memory = _mapping(fd, nbytes, token)
    finally:
        os.close(fd)
    region = _Region(memory, _address(memory), nbytes)
    weakref.finalize(region, _release, memory)
    arrays = _views(region, specs, offsets)
    values = {**{key: torch.from_numpy(a) for key, a in arrays.items()}, **rest}
    return {key: values[key] for key in order}

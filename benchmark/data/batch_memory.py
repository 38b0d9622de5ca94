"""Reusable memory for the batches of a DataLoader worker, handed to the main process without a copy.

Sent the usual way, a batch drawn in a worker costs a new shared-memory segment per batch: one
zero-filled page fault per 4 KiB in the worker and another in the main process: about 1 ms of CPU per
request of 17 x 128 x 128, half as much again as drawing it. Measured in the training loop on 2 cores (``benchmarks/bench_loader.py``, figures
in docs/training.md), this memory gives a worker's loader about 1.4x the requests per CPU-second, and
the training loop with one worker about 1.1x the samples per second. In the main process itself fresh
memory is as fast, so there a batch simply gets arrays of its own (:meth:`BatchArrays.fresh`).

A worker keeps up to ``max_blocks`` *blocks* (:class:`BatchBlocks`): memory files (``memfd``), each
mapped once by the worker and holding every array of one batch. A batch from a block is pickled as
the block's file descriptor and the arrays' places in it; the main process maps the block, and the
batch's tensors view it. Who may write a block is decided by two things:

* byte 0 of the block, its state: 1 from the moment the worker pickles a batch of it until the main
  process has let go of every tensor of that batch (garbage collected: views, ``.numpy()`` results and
  pinned copies' sources count), 0 otherwise. The worker sets it, the main process clears it, each
  under an ``fcntl`` lock on that byte of the memory file, which orders the two processes' reads and
  writes and which the kernel drops if its holder dies;
* in the worker, one owner object that every array handed out keeps alive; the block is busy while
  it lives.

When every block is busy (a consumer keeping many batches) the worker draws into fresh memory, sent
the usual way: correctness never depends on how the batches are used, only the speed does. A batch
pickled but never received (a loader dropped mid-epoch) keeps its block busy until the worker exits.
The main process keeps nothing between batches: each received batch maps its block and unmaps it
when released.
"""

from __future__ import annotations

import mmap
import os
import weakref
from collections.abc import Sequence
from multiprocessing.reduction import DupFd
from typing import Any

import numpy as np
import torch

try:
    import fcntl
except ImportError:  # not POSIX: no blocks (BLOCKS_SUPPORTED is False), every batch gets fresh memory
    fcntl = None  # type: ignore[assignment]

BLOCKS_SUPPORTED = fcntl is not None and hasattr(os, "memfd_create")

Specs = Sequence[tuple[str, tuple[int, ...], np.dtype]]

_HEADER = 64  # bytes before the arrays; byte 0 is the block's state
_ALIGN = 64  # each array starts on a 64-byte boundary
_FREE, _SENT = 0, 1


class _Region:
    """Owner of one batch's view of a block: numpy arrays made from it keep it (and the memory) alive,
    and their views too, so its death means no array of the batch is left."""

    def __init__(self, memory: Any, nbytes: int) -> None:
        self._memory = memory  # keeps the mapping alive
        address = np.frombuffer(memory, dtype=np.uint8).ctypes.data
        self.__array_interface__ = {"shape": (nbytes,), "typestr": "|u1", "data": (address, False), "version": 3}


def _layout(specs: Specs) -> tuple[list[int], int]:
    """Byte offsets of the arrays of ``specs`` after the header, and the bytes needed in all."""
    offsets, end = [], _HEADER
    for _, shape, dtype in specs:
        offsets.append(end)
        end += -(-int(np.prod(shape)) * np.dtype(dtype).itemsize // _ALIGN) * _ALIGN
    return offsets, end


def _views(region: _Region, specs: Specs, offsets: Sequence[int]) -> dict[str, np.ndarray]:
    base = np.asarray(region)  # base is the region object, which every view below keeps
    return {key: base[off : off + int(np.prod(shape)) * np.dtype(dtype).itemsize].view(dtype).reshape(shape)
            for (key, shape, dtype), off in zip(specs, offsets)}


def _state(fd: int, new: int | None = None) -> int:
    """The block's state byte, read (and set to ``new``) under the lock on that byte of its file."""
    fcntl.lockf(fd, fcntl.LOCK_EX, 1, 0)
    try:
        old = os.pread(fd, 1, 0)[0]
        if new is not None:
            os.pwrite(fd, bytes([new]), 0)
        return old
    finally:
        fcntl.lockf(fd, fcntl.LOCK_UN, 1, 0)


class _Block:
    """One memory file of a worker, mapped once."""

    def __init__(self, nbytes: int) -> None:
        self.nbytes = nbytes
        self.fd = os.memfd_create("benchmark-batch", os.MFD_CLOEXEC)
        os.ftruncate(self.fd, nbytes)  # a new memory file reads as zeros: the state starts free
        self.memory = mmap.mmap(self.fd, nbytes)
        self.owner: weakref.ref | None = None

    def free(self) -> bool:
        # the local owner first: once it is gone, a pickling that marked the state has happened
        return (self.owner is None or self.owner() is None) and _state(self.fd) == _FREE

    def close(self) -> None:
        self.memory.close()
        os.close(self.fd)


class BatchBlocks:
    """A loader worker's reusable blocks (see the module docstring). Make one per worker process.

    Args:
        max_blocks: blocks kept; a batch finding none free gets fresh memory.
    """

    def __init__(self, max_blocks: int = 4) -> None:
        self.max_blocks = max_blocks
        self.pid = os.getpid()
        self._blocks: list[_Block] = []

    def take(self, specs: Specs) -> BatchArrays:
        """Uninitialised arrays of the given (key, shape, dtype), all in one free block (or fresh memory)."""
        if not BLOCKS_SUPPORTED:
            return BatchArrays.fresh(specs)
        offsets, nbytes = _layout(specs)
        block = next((b for b in self._blocks if b.nbytes >= nbytes and b.free()), None)
        if block is None:
            small = next((k for k, b in enumerate(self._blocks) if b.free()), None)
            if small is not None:  # a free block too small for this batch: replace it
                self._blocks.pop(small).close()
            if len(self._blocks) >= self.max_blocks:
                return BatchArrays.fresh(specs)
            block = _Block(nbytes)
            self._blocks.append(block)
        region = _Region(block.memory, nbytes)
        block.owner = weakref.ref(region)
        return BatchArrays(_views(region, specs, offsets), block, specs, offsets)


class BatchArrays:
    """The arrays of one batch (``arrays``: key -> array), in a worker's block or in memory of their own;
    :meth:`batch` makes the batch dict."""

    def __init__(self, arrays: dict[str, np.ndarray], block: _Block | None = None, specs: Specs = (),
                 offsets: Sequence[int] = ()) -> None:
        self.arrays, self._block, self._specs, self._offsets = arrays, block, specs, offsets

    @classmethod
    def fresh(cls, specs: Specs) -> BatchArrays:
        """Uninitialised arrays of their own."""
        return cls({key: np.empty(shape, dtype) for key, shape, dtype in specs})

    def batch(self, extra: dict[str, Any], order: Sequence[str], in_block: Sequence[str]) -> dict[str, Any]:
        """A batch dict with keys in ``order``: the arrays named in ``in_block`` as tensors sharing this
        memory, the other arrays as tensors of their own (copies), plus ``extra`` (lists, ...). From a
        block it is a :class:`BlockBatch`, which pickles as a reference to the block.

        Only the large arrays should stay in a block: any tensor sharing it keeps the whole block busy,
        so a consumer that keeps a small array of every batch (the futures, say) would otherwise keep
        every batch's rasters alive."""
        tensors = {key: torch.from_numpy(a) for key, a in self.arrays.items() if key in in_block}
        copies = {key: torch.from_numpy(a.copy()) for key, a in self.arrays.items() if key not in in_block}
        values = {**tensors, **copies, **extra}
        values = {key: values[key] for key in order}
        return values if self._block is None else BlockBatch(values, tensors, self)


class BlockBatch(dict):
    """A batch dict whose tensors live in a worker's block. Pickled (to go to the main process), the
    tensors still unchanged travel as the block's file descriptor and their places in it; the other
    values (or tensors replaced since) are pickled as usual."""

    def __init__(self, values: dict[str, Any], tensors: dict[str, torch.Tensor], arrays: BatchArrays) -> None:
        super().__init__(values)
        self._tensors, self._arrays = tensors, arrays

    def __reduce_ex__(self, protocol):
        arrays, block = self._arrays, self._arrays._block
        kept = [k for k, spec in enumerate(arrays._specs)
                if spec[0] in self._tensors and self.get(spec[0]) is self._tensors[spec[0]]]
        specs = [arrays._specs[k] for k in kept]
        offsets = [arrays._offsets[k] for k in kept]
        rest = {key: value for key, value in self.items() if key not in {s[0] for s in specs}}
        _state(block.fd, _SENT)  # busy until the main process lets go of the batch
        return _rebuild, (DupFd(block.fd), block.nbytes, specs, offsets, rest, list(self))


def _release(fd: int) -> None:
    try:
        _state(fd, _FREE)
    finally:
        os.close(fd)


def _rebuild(dup: DupFd, nbytes: int, specs: Specs, offsets: Sequence[int], rest: dict[str, Any],
             order: list[str]) -> dict[str, Any]:
    """The batch in the main process: tensors viewing the block, which is released when the last goes."""
    fd = dup.detach()
    try:
        memory = mmap.mmap(fd, nbytes)
    except BaseException:
        os.close(fd)
        raise
    region = _Region(memory, nbytes)
    weakref.finalize(region, _release, fd)  # the file stays open for the lock until then
    arrays = _views(region, specs, offsets)
    values = {**{key: torch.from_numpy(a) for key, a in arrays.items()}, **rest}
    return {key: values[key] for key in order}

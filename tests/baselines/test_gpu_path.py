"""The parts of the GPU path a CPU can check: collectives on the rank's device, rank slices, RNG, device checks."""

import types

import numpy as np
import pytest
import torch
import torch.distributed as dist

from baselines import distributed
from baselines.checkpoint import restore_cuda_rng
from baselines.distributed import DistributedContext, RankSampler, broadcast_from_rank0, check_device
from baselines.run import predict_checkpoint, run_baseline
from benchmark.errors import BenchmarkError


class _Handed(Exception):
    pass


def test_collectives_hand_torch_distributed_tensors_on_the_rank_device(monkeypatch):
    seen = []

    def record(tensor, *args, **kwargs):
        seen.append(tensor.device)
        raise _Handed  # a meta tensor cannot be read back; what was handed over is the point

    monkeypatch.setattr(dist, "broadcast", record)
    monkeypatch.setattr(dist, "all_reduce", record)
    meta = torch.device("meta")
    with pytest.raises(_Handed):
        broadcast_from_rank0(3, DistributedContext(0, 2, meta))
    with pytest.raises(_Handed):
        distributed.mean_over_ranks(torch.zeros(3, dtype=torch.float64, device=meta))
    assert seen == [meta, meta]


def _scenes(n_scenes=40, per_scene=8):
    """An index of ``n_scenes`` scenes of ``per_scene`` requests each."""
    return types.SimpleNamespace(request_scene=np.repeat(np.arange(n_scenes), per_scene), n=n_scenes * per_scene)


class _Dataset:
    def __init__(self, index):
        self.index = index

    def __len__(self):
        return self.index.n


@pytest.mark.parametrize("world", [2, 4])
def test_rank_slices_make_the_single_process_global_batches_and_keep_scenes_together(world):
    index = _scenes()
    data, batch = _Dataset(index), 32
    single = list(RankSampler(data, seed=5, global_batch=batch))
    ranks = [list(RankSampler(data, seed=5, rank=r, world_size=world, global_batch=batch)) for r in range(world)]
    b = batch // world
    assert all(len(r) == len(single) // world for r in ranks)
    for j in range(len(single) // batch):  # step j of all ranks together is step j of one process, in order
        assert sum((r[j * b:(j + 1) * b] for r in ranks), []) == single[j * batch:(j + 1) * batch]
    scenes_single = len(set(index.request_scene[single[:64]]))
    scenes_rank = len(set(index.request_scene[ranks[0][:64]]))
    assert scenes_rank <= scenes_single + world  # a rank reads about as few scenes as one process does
    strided = list(RankSampler(data, seed=5, rank=0, world_size=world))  # the old every-W-th share
    assert len(set(index.request_scene[strided[:64]])) > scenes_rank


def test_a_global_batch_that_does_not_split_over_the_ranks_is_refused():
    index = _scenes()
    with pytest.raises(BenchmarkError, match="does not split over 3 ranks"):
        RankSampler(_Dataset(index), seed=0, world_size=3, global_batch=32)


def test_gpu_rng_states_of_another_machine_restore_for_the_gpus_present(tmp_path):
    saved = [torch.zeros(16, dtype=torch.uint8)] * 8  # a checkpoint from 8 GPUs
    present = torch.cuda.device_count() if torch.cuda.is_available() else 0
    assert restore_cuda_rng(saved, tmp_path / "last.pt") == min(8, present)
    assert restore_cuda_rng([], tmp_path / "last.pt") == 0


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without a GPU")
def test_cuda_on_a_machine_without_one_fails_at_once_before_any_data(tmp_path):
    missing = tmp_path / "no such folder"
    with pytest.raises(BenchmarkError, match="torch sees no CUDA device") as error:
        run_baseline("cnn", data_dir=missing, device="cuda")
    assert "no such folder" not in str(error.value)
    with pytest.raises(BenchmarkError, match="torch sees no CUDA device"):
        predict_checkpoint("cnn", tmp_path / "best.pt", data_dir=missing, device="cuda")
    with pytest.raises(BenchmarkError, match="must be cpu or cuda"):
        check_device("tpu")

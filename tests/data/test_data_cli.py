import subprocess
import sys

import cv2
import numpy as np
import pytest

from benchmark.data import RasterConfig, write_dataset_split
from benchmark.data.preview import picture
from synthetic_scenes import random_scene


def bench(*args):
    return subprocess.run([sys.executable, "-m", "benchmark", "data", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    rng = np.random.default_rng(3)
    scenes = [random_scene(rng, f"c{i}", n_vehicles=4, n_lanes=5, tags={"track": 1 + (i % 2) * 2, "precipitation": 1})
              for i in range(4)]
    write_dataset_split(root, "development", scenes)
    return root


def test_info_counts_scenes_and_requests(root):
    out = bench("info", root)
    assert out.returncode == 0, out.stderr
    assert "development" in out.stdout and "dev_shifted" in out.stdout and "Innopolis" in out.stdout
    assert "incomplete_future" in out.stdout and "kMoveLeft" in out.stdout


def test_render_writes_a_picture_and_the_raw_raster(root, tmp_path):
    out = bench("render", root, "--scene", "c1", "--out", tmp_path / "x.png", "--raw", tmp_path / "x.npy",
                "--size", 64, "--scale", 3)
    assert out.returncode == 0, out.stderr
    image = cv2.imread(str(tmp_path / "x.png"))
    assert image.shape == (192, 192, 3) and len(np.unique(image.reshape(-1, 3), axis=0)) >= 4
    raw = np.load(tmp_path / "x.npy")
    expected = picture(root, "c1", config=RasterConfig(height_px=64, width_px=64))
    assert raw.dtype == np.float32 and raw.shape == (17, 64, 64)
    np.testing.assert_array_equal(raw, expected.raster)
    assert f"track {expected.request.track_id}" in out.stdout
    assert (expected.rgb[::-1][expected.raster[0] > 0] != 18).any()  # vehicles show in the picture


def test_errors_are_one_message_and_exit_code_2(root, tmp_path):
    out = bench("render", root, "--scene", "nope", "--out", tmp_path / "y.png")
    assert out.returncode == 2 and "error: scene 'nope' not found in development" in out.stderr
    assert "Traceback" not in out.stderr


def test_skip_invalid_counts_what_it_leaves_out(tmp_path):
    rng = np.random.default_rng(4)
    write_dataset_split(tmp_path, "train", [random_scene(rng, f"t{i}", n_vehicles=3, n_lanes=2) for i in range(3)])
    bad = tmp_path / "train_pb" / "0000" / "0000001.pb"
    bad.write_bytes(bad.read_bytes()[:100])
    out = bench("info", tmp_path)
    assert out.returncode == 2 and "0000001.pb: not a valid Scene protobuf" in out.stderr
    assert "--skip-invalid" in out.stderr and "Traceback" not in out.stderr
    out = bench("info", tmp_path, "--skip-invalid")
    assert out.returncode == 0, out.stderr
    assert "corrupt_scene: 1" in out.stdout


@pytest.mark.parametrize("suffix", [".npz", ".pb"])
def test_ground_truth_file_matches_the_library(root, tmp_path, suffix):
    from benchmark.data import ground_truth_for
    from benchmark.formats import load_ground_truth

    out = bench("ground-truth", root, "--split", "dev", "-o", tmp_path / f"gt{suffix}")
    assert out.returncode == 0, out.stderr
    loaded = load_ground_truth(tmp_path / f"gt{suffix}")
    expected = ground_truth_for(root, "dev")
    assert loaded.scene_id.tolist() == expected.scene_id.tolist()
    assert loaded.track_id.tolist() == expected.track_id.tolist()
    assert loaded.is_ood.tolist() == expected.is_ood.tolist() and loaded.is_ood.any()
    np.testing.assert_array_equal(loaded.trajectory, expected.trajectory)
    if suffix == ".npz":
        assert loaded.tags["track"].tolist() == expected.tags["track"].tolist()
        assert loaded.tags["kMoveLeft"].tolist() == expected.tags["kMoveLeft"].tolist()
    assert f"wrote {expected.n} requests" in out.stdout


def test_render_names_of_any_suffix_for_the_raw_raster_and_png_only_for_pictures(root, tmp_path):
    out = bench("render", root, "--scene", "c0", "--raw", tmp_path / "x.raw")
    assert out.returncode == 0, out.stderr
    assert np.load(tmp_path / "x.raw").shape == (17, 128, 128)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.raw"]  # no stray temporary or suffixed file
    out = bench("render", root, "--scene", "c0", "--out", tmp_path / "x.gif")
    assert out.returncode == 2 and out.stderr.startswith("error: output ") and "must end in .png; got '.gif'" in out.stderr

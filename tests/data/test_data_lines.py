import cv2
import numpy as np
import pytest

from benchmark.data.lines import line8_pixels


@pytest.mark.parametrize("size", [(128, 128), (37, 21)], ids=["square", "odd"])
def test_pixels_equal_opencv_lines_on_random_segments(size):
    width, height = size
    rng = np.random.default_rng(width)
    for trial in range(1500):
        reach = (3, 30, 400, 5000)[trial % 4]  # inside, near, far outside (clipped), very far
        p0 = rng.integers(-reach, width + reach, 2)
        p1 = p0 + rng.integers(-4, 5, 2) if trial % 5 == 0 else rng.integers(-reach, height + reach, 2)
        expected = np.zeros((height, width), np.uint8)
        cv2.line(expected, (int(p0[0]), int(p0[1])), (int(p1[0]), int(p1[1])), 1, 1, cv2.LINE_8, 0)
        segment, x, y = line8_pixels(p0[None], p1[None], width, height)
        got = np.zeros((height, width), np.uint8)
        got[y, x] = 1
        assert np.array_equal(got, expected), f"segment {p0.tolist()} -> {p1.tolist()}"
        assert len(set(zip(x.tolist(), y.tolist()))) == len(x) and (segment == 0).all()


def test_segments_are_returned_in_order_with_shared_end_points():
    p = np.array([[0, 0], [5, 0], [5, 3]])
    segment, x, y = line8_pixels(p[:-1], p[1:], 10, 10)
    assert segment.tolist() == [0] * 6 + [1] * 4
    assert list(zip(x.tolist(), y.tolist()))[5:7] == [(5, 0), (5, 0)]

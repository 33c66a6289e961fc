"""Depth-camera noise (clue_drake.perception.depth_noise): the in-place forms give the
bits of the plain ones."""

import zlib

import cv2
import numpy as np

from clue_drake.perception.depth_noise import DepthNoiseParams, add_depth_noise, depth_edges


def _scene(seed):
    # Boxes at random depths over a 3 m wall, no-return holes (0) and an out-of-range band.
    rng = np.random.default_rng(seed)
    depth = np.full((120, 160), 3.0, np.float32)
    for r, c, z in zip(rng.integers(0, 110, 12), rng.integers(0, 150, 12), rng.uniform(0.5, 5.0, 12)):
        depth[r:r + 15, c:c + 20] = z
    depth[rng.random(depth.shape) < 0.01] = 0.0
    depth[:, :5] = np.inf
    return depth


def test_depth_edges_is_the_morphological_gradient_test():
    # The spread is dilate - erode as MORPH_GRADIENT computes it, borders included.
    for seed in range(5):
        depth = _scene(seed)
        valid = np.isfinite(depth) & (depth > 0)
        far = np.where(valid, depth, np.float32(1e6))
        spread = cv2.morphologyEx(far, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
        expected = valid & (spread > 0.05 * depth)
        assert expected.sum() > 1000  # the boxes' outlines, the holes' rims, the band's edge
        np.testing.assert_array_equal(depth_edges(depth, 0.05), expected)
        np.testing.assert_array_equal(depth_edges(depth, 0.05, valid), expected)


def test_noise_seed_reads_the_image_bytes():
    # The image enters the seed by the crc32 of its C-order bytes, also for a strided view
    # (a Drake image's single channel): a view and its copy give the same noisy image.
    p = DepthNoiseParams()
    image = np.repeat(_scene(1)[:, :, None], 2, axis=2)
    view = image[:, :, 0]
    assert not view.flags["C_CONTIGUOUS"]
    assert zlib.crc32(np.ascontiguousarray(view)) == zlib.crc32(view.tobytes())
    np.testing.assert_array_equal(add_depth_noise(view, p, 1.0, seed=4),
                                  add_depth_noise(view.copy(), p, 1.0, seed=4))

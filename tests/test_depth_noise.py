"""Depth-camera noise (clue_drake.perception.depth_noise): the in-place forms give the
bits of the plain ones."""

import zlib

import cv2
import numpy as np
import pytest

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


def _plain_noise(depth, p, scale, seed, shiny):
    # The model written out with whole-array expressions and fresh arrays: what the
    # in-place form must give bit for bit.
    rng = np.random.default_rng([seed, zlib.crc32(depth.tobytes())])
    valid = np.isfinite(depth) & (depth > 0)
    bank = np.random.default_rng(12).standard_normal(1 << 21, dtype=np.float32)
    start = int(rng.integers(0, bank.size - depth.size + 1))
    z = np.where(valid, depth, np.float32(p.axial_z0))
    sigma = np.float32(scale) * (np.float32(p.axial_a) + np.float32(p.axial_b) * np.square(z - np.float32(p.axial_z0)))
    noisy = np.where(valid, depth + sigma * bank[start:start + depth.size].reshape(depth.shape), depth)
    u = rng.random(depth.shape, dtype=np.float32)
    dropped = (u < min(1.0, scale * p.random_dropout)) | (depth_edges(depth, p.edge_jump)
                                                         & (u < min(1.0, scale * p.edge_dropout)))
    if shiny is not None:
        dropped |= shiny & (u < min(1.0, scale * p.shiny_dropout))
    return np.where(dropped & valid, np.float32(0), noisy)


def test_noise_with_kept_work_arrays_gives_the_plain_bits():
    # One Scratch over a stream of frames (two sizes, with and without shiny pixels,
    # two scales): every frame is what the plain expressions give, whatever the last
    # frame left in the work arrays, and the result lands in `out`.
    from clue_drake.util.scratch import Scratch

    p, work = DepthNoiseParams(), Scratch()
    for seed in range(6):
        depth = _scene(seed) if seed % 3 else np.ascontiguousarray(_scene(seed)[:80, :100])
        shiny = np.random.default_rng(seed).random(depth.shape) < 0.1 if seed % 2 else None
        scale = 1.0 + seed % 2
        out = np.full(depth.shape, np.nan, np.float32)
        noisy = add_depth_noise(depth, p, scale, seed=seed, shiny=shiny, out=out, scratch=work)
        assert noisy is out
        expected = _plain_noise(depth, p, scale, seed, shiny)
        assert np.count_nonzero(expected != depth) > depth.size // 2  # the noise acts
        assert noisy.tobytes() == expected.tobytes()
        assert noisy.tobytes() == add_depth_noise(depth, p, scale, seed=seed, shiny=shiny).tobytes()


def test_noise_out_must_be_a_separate_float32_image():
    depth, p = _scene(0), DepthNoiseParams()
    for out, what in ((np.empty((10, 10), np.float32), r"float32 \(10, 10\)"),
                      (np.empty(depth.shape), "float64"), (depth, r"float32 \(120, 160\)")):
        with pytest.raises(ValueError, match="out must be .* got " + what):
            add_depth_noise(depth, p, 1.0, seed=0, out=out)

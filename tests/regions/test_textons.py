"""Textons: the filter bank, codebook learning, validated codebook files and the texton block, on
real frames of the bundled sample."""

import numpy as np
import pytest
from rlseg_plugins.feature_blocks import GeometryTextonBlock, TextonBlock

from rlseg_core.cli import main
from rlseg_core.errors import ModelError, ParameterError
from rlseg_core.geometry.gravity import compute_geometry
from rlseg_core.regions.colour import to_lab
from rlseg_core.regions.features import RegionContext, make_extractor
from rlseg_core.regions.textons import (
    DEFAULT_CODEBOOKS,
    N_RESPONSES,
    TextonCodebook,
    filter_responses,
    learn_codebook,
    source_image,
)


@pytest.fixture(scope="module")
def images(sample):
    return [to_lab(sample[i].rgb) for i in range(6)]


@pytest.fixture(scope="module")
def learned(images):
    return learn_codebook(images, k=8, pixels_per_image=500, seed=3)


def test_bank_responds_to_texture_and_not_to_a_flat_image(images):
    flat = filter_responses(np.full((40, 50, 3), (50.0, 10.0, -5.0), np.float32))
    assert flat.shape == (40, 50, N_RESPONSES)
    # Gaussians keep the colour; Laplacians and derivatives of a flat image vanish
    np.testing.assert_allclose(flat[20, 25, :9], [50, 10, -5] * 3, atol=1e-3)
    np.testing.assert_allclose(flat[..., 9:], 0.0, atol=1e-2)
    real = filter_responses(images[0], stride=2)
    assert real.shape == (120, 160, N_RESPONSES)
    assert real[..., 9:].std(axis=(0, 1)).min() > 0.05


def test_learning_is_seeded_and_assigns_pixels_to_their_nearest_centre(images, learned):
    again = learn_codebook(images, k=8, pixels_per_image=500, seed=3)
    assert again.digest == learned.digest
    assert learn_codebook(images, k=8, pixels_per_image=500, seed=4).digest != learned.digest
    responses = filter_responses(images[1], stride=4)
    codes = learned.assign(responses)
    assert codes.shape == responses.shape[:2]
    flat = (responses.reshape(-1, N_RESPONSES) - learned.mean) / learned.scale
    brute = np.linalg.norm(flat[:, None] - learned.centres[None], axis=-1).argmin(axis=1)
    assert (codes.ravel() == brute).mean() > 0.999  # float32 ties aside
    assert len(np.unique(codes)) >= 6  # a real frame uses most of 8 textons


def test_codebook_round_trips_and_bad_files_are_refused_by_name(tmp_path, learned):
    path = tmp_path / "textons.npz"
    learned.save(path)
    assert TextonCodebook.load(path).digest == learned.digest
    bad = tmp_path / "bad.npz"
    arrays = {"centres": learned.centres, "mean": learned.mean, "scale": learned.scale}
    for change, message in (
        ({"scale": -learned.scale}, "'scale' must be positive"),
        ({"centres": learned.centres[:, :5]}, "'centres' must be numbers of shape"),
        ({"mean": np.full(N_RESPONSES, np.nan, np.float32)}, "'mean' holds non-finite"),
        ({"extra": np.zeros(1)}, "holds the arrays"),
    ):
        np.savez(bad, **{**arrays, **change})
        with pytest.raises(ModelError, match=message) as info:
            TextonCodebook.load(bad)
        assert str(bad) in str(info.value)
    np.savez(bad, centres=np.array([object()], dtype=object))
    with pytest.raises(ModelError, match="not a readable"):
        TextonCodebook.load(bad)
    np.savez(bad, **arrays, source=np.array("sound"))
    with pytest.raises(ModelError, match="'source' must name one of colour, geometry"):
        TextonCodebook.load(bad)
    with pytest.raises(ParameterError, match="at least 2 textons"):
        learn_codebook([], k=1)
    with pytest.raises(ParameterError, match="unknown texton source 'sound'"):
        learn_codebook(images_of_nothing(), "sound")


def images_of_nothing():
    return iter(())


def test_texton_block_histograms_regions_with_the_packaged_codebook(registry, sample):
    frame = sample.frame("0154")
    ctx = RegionContext(frame, *make_extractor(registry).superpixels(frame))
    for block in (TextonBlock(), GeometryTextonBlock()):
        source = block.codebook.source
        assert block.config["codebook"] == TextonCodebook.load(DEFAULT_CODEBOOKS[source]).digest
        out = block.compute(ctx)
        assert out.shape == (ctx.n, block.codebook.k) == (ctx.n, len(block.names))
        np.testing.assert_allclose(out.sum(axis=1)[ctx.count >= 4], 1.0)
        # regions differ in texture or shape: the histograms are not all alike
        assert np.unique(out.argmax(axis=1)).size >= 8
    with pytest.raises(ParameterError, match="codebook of colour textons, but this block needs"):
        GeometryTextonBlock(codebook=str(DEFAULT_CODEBOOKS["colour"]))


def test_geometry_image_holds_disparity_height_and_uprightness(sample):
    frame = sample.frame("0154")
    geometry = compute_geometry(frame)
    image = source_image("geometry", frame.rgb, geometry)
    assert image.shape == (*frame.shape, 3) and np.isfinite(image).all()
    ok = geometry.valid
    np.testing.assert_allclose(image[..., 0][ok], 1.0 / frame.depth[ok], rtol=1e-5)
    np.testing.assert_allclose(image[..., 1][ok], geometry.height[ok], atol=1e-6)
    assert image[..., 2].min() >= 0 and image[..., 2].max() <= 1 + 1e-6


@pytest.mark.parametrize(
    "source, block", [("colour", TextonBlock), ("geometry", GeometryTextonBlock)]
)
def test_cli_learns_a_codebook_the_block_can_use(tmp_path, sample_path, capsys, source, block):
    out = tmp_path / "mine.npz"
    argv = ["textons", str(sample_path), "--source", source, "--k", "5", "--pixels", "200"]
    assert main([*argv, "-o", str(out)]) == 0
    assert f"5 {source} textons" in capsys.readouterr().out
    assert len(block(codebook=str(out)).names) == 5

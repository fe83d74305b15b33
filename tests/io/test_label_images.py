"""Label images a person can read: the overlay's legend lists the map's classes."""

import json

import cv2
import numpy as np
import pytest
from PIL import Image

from rlseg_core.io.label_images import overlay_with_legend, write_label_png
from rlseg_core.palette import colour_labels, label_palette


@pytest.fixture(scope="module")
def frame(sample):
    return sample.frame("0154")


def _swatches(panel: np.ndarray, palette: np.ndarray) -> dict:
    """``{class id: (pixels of its exact colour, (column, row) of the first)}`` in ``panel``."""
    found = {}
    for c, colour in enumerate(palette):
        hit = np.all(panel == colour, axis=2)
        if hit.any():
            rows, cols = np.nonzero(hit)
            first = np.lexsort((rows, cols))[0]
            found[c] = (int(hit.sum()), (int(cols[first]), int(rows[first])))
    return found


def test_overlay_lists_every_class_of_the_map_largest_first(registry, frame):
    names = registry.class_names
    label, rgb = frame.label, frame.rgb
    h, w = label.shape
    out = overlay_with_legend(label, rgb, names)
    assert out.shape[0] == h and out.shape[1] > w and out.dtype == np.uint8
    blend = (0.45 * rgb + 0.55 * colour_labels(label, len(names))).astype(np.uint8)
    assert np.array_equal(out[:, :w], blend)
    counts = np.bincount(label.ravel(), minlength=len(names) + 1)
    present = set(np.flatnonzero(counts).tolist())
    # class 0 is black, like unlabelled pixels; the panel itself is dark grey
    swatches = _swatches(out[:, w:], label_palette(len(names)))
    assert set(swatches) == present and len(present) > 3
    by_place = sorted(present, key=lambda c: swatches[c][1])
    assert [counts[c] for c in by_place] == sorted(counts[c] for c in present)[::-1]


def test_a_long_legend_wraps_into_columns_and_scales_with_the_image(registry, frame):
    names = registry.class_names
    every = np.arange(len(names) + 1, dtype=np.uint8)
    palette = label_palette(len(names))
    sizes = {}
    for h, w in ((240, 320), (480, 640)):
        label = np.resize(np.repeat(every, h * w // every.size + 1), (h, w))
        rgb = cv2.resize(frame.rgb, (w, h))
        out = overlay_with_legend(label, rgb, names)
        assert out.shape[0] == h  # columns, not a taller image
        swatches = _swatches(out[:, w:], palette)
        assert set(swatches) == set(every.tolist())
        assert len({place[0] for _, place in swatches.values()}) > 1  # several columns
        sizes[h] = swatches[5][0]
    assert sizes[480] > 3 * sizes[240]  # swatches grow with the image


def test_label_png_overlay_and_legend_files(tmp_path, registry, frame):
    names = registry.class_names
    path = tmp_path / "seg.png"
    write_label_png(path, frame.label, frame.rgb, names)
    assert np.array_equal(np.asarray(Image.open(path)), frame.label)
    overlay = np.asarray(Image.open(tmp_path / "seg_overlay.png").convert("RGB"))
    assert np.array_equal(overlay, overlay_with_legend(frame.label, frame.rgb, names))
    legend = json.loads((tmp_path / "seg_legend.json").read_text())
    ids = np.unique(frame.label)
    assert sorted(int(k) for k in legend) == ids.tolist()
    for c in ids[ids > 0]:
        assert legend[str(c)] == {
            "name": names[c - 1],
            "rgb": label_palette(len(names))[c].tolist(),
        }


def test_palette_colours_are_far_apart_and_keep_their_ids_as_classes_are_added():
    from skimage.color import deltaE_cie76, rgb2lab

    palette = label_palette(40)
    lab = rgb2lab(palette[None].astype(np.float64) / 255.0)[0]
    distance = deltaE_cie76(lab[:, None], lab[None, :])
    np.fill_diagonal(distance, np.inf)
    assert distance.min() > 20  # CIE76: about 2.3 is a just-noticeable difference
    wall, desk, lamp = 1, 14, 35  # once near-identical reds
    assert min(distance[wall, desk], distance[wall, lamp], distance[desk, lamp]) > 20
    assert palette[0].tolist() == [0, 0, 0]
    assert np.array_equal(label_palette(41)[:41], palette)

"""`rlseg labels import`: LabelMe, COCO and per-class mask annotations into label/ PNGs."""

import json
import shutil

import cv2
import numpy as np
import pytest
from pycocotools import mask as coco_mask

from rlseg_core.cli import main
from rlseg_core.io.annotations import class_ids

H, W = 240, 320


@pytest.fixture
def camera(tmp_path, sample_path):
    """A camera folder of two sample frames, without labels."""
    root = tmp_path / "camera"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    shutil.copy(sample_path / "intrinsics.json", root / "intrinsics.json")
    for stem, fid in (("a", "0060"), ("b", "0154")):
        shutil.copy(sample_path / "rgb" / f"{fid}.jpg", root / "rgb" / f"{stem}.jpg")
        shutil.copy(sample_path / "depth" / f"{fid}.png", root / "depth" / f"{stem}.png")
    return root


def _label(root, stem):
    return cv2.imread(str(root / "label" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)


def test_labelme_shapes_are_drawn_with_the_registry_ids_and_new_names_appended(
    tmp_path, camera, capsys
):
    source = tmp_path / "labelme"
    source.mkdir()
    shapes = [
        {"label": "chair", "points": [[10, 20], [50, 60]], "shape_type": "rectangle"},
        {"label": "mug", "points": [[100, 100], [150, 100], [150, 150], [100, 150]]},
        {"label": "mug", "points": [[200, 50], [210, 50]], "shape_type": "circle"},
    ]
    doc = {"shapes": shapes, "imagePath": "../rgb/a.jpg", "imageHeight": H, "imageWidth": W}
    (source / "a.json").write_text(json.dumps(doc))
    argv = ["labels", "import", str(source), "--format", "labelme", "--to", str(camera)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "chair -> class 5\n" in out and "mug -> class 41 (new" in out
    expected = np.zeros((H, W), np.uint8)
    expected[20:61, 10:51] = 5  # both corners inside, as LabelMe draws a rectangle
    expected[100:151, 100:151] = 41
    yy, xx = np.mgrid[:H, :W]
    expected[(xx - 200) ** 2 + (yy - 50) ** 2 <= 100] = 41
    label = _label(camera, "a")
    # the drawn outlines may differ from the exact disc by the rasteriser's edge pixels only
    assert (label != expected).sum() <= 8
    assert np.array_equal(label[20:61, 10:51], np.full((41, 41), 5, np.uint8))
    space = json.loads((camera / "label_space.json").read_text())
    assert space["classes"][-1] == "mug" and len(space["classes"]) == 41
    assert space["categories"] == {
        "mug": {"class": "mug", "segmenter": "boosted_crf", "params": {}}
    }
    # the folder's label space is used by every later command on it
    assert main(["data", "info", str(camera)]) == 0
    assert "mug" in capsys.readouterr().out
    # a second import over existing maps needs --replace
    assert main(argv) == 2
    assert "exists; --over draws the annotations over it" in capsys.readouterr().err
    assert main([*argv, "--replace"]) == 0
    assert np.array_equal(_label(camera, "a"), label)


@pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")
def test_coco_polygons_and_rle_decode_to_the_masks_they_encode(tmp_path, camera):
    mug = np.zeros((H, W), np.uint8)
    mug[30:90, 40:70] = 1
    mug[120:125, :] = 1
    rle = coco_mask.encode(np.asfortranarray(mug))
    rle["counts"] = rle["counts"].decode()
    doc = {
        "images": [{"id": 7, "file_name": "b.jpg", "height": H, "width": W}],
        "categories": [{"id": 1, "name": "mug"}, {"id": 2, "name": "wall"}],
        "annotations": [
            {"image_id": 7, "category_id": 2, "segmentation": [[0, 0, 100, 0, 100, 10, 0, 10]]},
            {"image_id": 7, "category_id": 1, "segmentation": rle, "iscrowd": 1},
        ],
    }
    path = tmp_path / "instances.json"
    path.write_text(json.dumps(doc))
    assert main(["labels", "import", str(path), "--format", "coco", "--to", str(camera)]) == 0
    label = _label(camera, "b")
    assert np.array_equal(label == 41, mug.astype(bool))
    wall = coco_mask.decode(
        coco_mask.merge(coco_mask.frPyObjects([[0, 0, 100, 0, 100, 10, 0, 10]], H, W))
    )
    assert np.array_equal(label == 1, wall.astype(bool) & ~mug.astype(bool))


def test_over_draws_the_annotations_over_an_existing_label_map(tmp_path, camera, sample_path):
    (camera / "label").mkdir()
    shutil.copy(sample_path / "label40" / "0060.png", camera / "label" / "a.png")
    before = _label(camera, "a")
    source = tmp_path / "masks"
    (source / "screen").mkdir(parents=True)
    screen = np.zeros((H, W), np.uint8)
    screen[10:40, 200:260] = 1
    cv2.imwrite(str(source / "screen" / "a.png"), screen)
    argv = ["labels", "import", str(source), "--format", "masks", "--to", str(camera), "--over"]
    assert main(argv) == 0
    after = _label(camera, "a")
    assert np.array_equal(after[screen > 0], np.full(int(screen.sum()), 41, np.uint8))
    assert np.array_equal(after[screen == 0], before[screen == 0])


def test_per_class_masks_are_laid_in_class_folder_order(tmp_path, camera):
    source = tmp_path / "masks"
    for name in ("bed", "pillow"):
        (source / name).mkdir(parents=True)
    bed, pillow = np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)
    bed[100:200, 50:250] = 255
    pillow[90:130, 60:120] = 1
    cv2.imwrite(str(source / "bed" / "a.png"), bed)
    cv2.imwrite(str(source / "pillow" / "a.png"), pillow)
    assert main(["labels", "import", str(source), "--format", "masks", "--to", str(camera)]) == 0
    label = _label(camera, "a")
    expected = np.zeros((H, W), np.uint8)
    expected[bed > 0] = 4
    expected[pillow > 0] = 18
    assert np.array_equal(label, expected)
    assert not (camera / "label_space.json").exists()  # no new class, nothing recorded


def _doc(shapes=(), image="a.jpg", height=H, width=W) -> dict:
    return {"shapes": list(shapes), "imagePath": image, "imageHeight": height, "imageWidth": width}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (_doc(image="zz.jpg"), "no colour image"),
        (_doc(height=480, width=640), "annotated at 640x480"),
        (
            _doc([{"label": "mug", "points": [[1, 1]], "shape_type": "point"}]),
            "shape_type 'point' with 1 points is not an area",
        ),
        (_doc([{"label": "", "points": [[1, 1]]}]), "must be a class name"),
        (_doc(height=True), "image height must be a positive integer"),
    ],
)
def test_bad_annotations_name_the_file_and_what_is_wrong(tmp_path, camera, capsys, doc, message):
    source = tmp_path / "labelme"
    source.mkdir()
    (source / "x.json").write_text(json.dumps(doc))
    assert main(["labels", "import", str(source), "--format", "labelme", "--to", str(camera)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert not (camera / "label").exists()


def test_class_ids_keep_the_label_space_and_append_in_order_met():
    ids, added = class_ids(["mug", "wall", "cup", "mug"], ["wall", "floor"])
    assert ids == {"mug": 3, "wall": 1, "cup": 4} and added == ["mug", "cup"]

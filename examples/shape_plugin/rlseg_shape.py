"""An rlseg plugin kept outside the package, as a third party would write one.

It adds a feature block, ``shape`` (each region's area, bounding-box fill, aspect ratio and
centroid), and a policy, ``largest-first`` (lay the objects whose masks cover the most pixels
first). Install it with ``pip install examples/shape_plugin``; then
``rlseg plugins`` lists it, ``defaults.feature_blocks`` in a registry can name ``shape`` and
``--policy largest-first`` works. ``rlseg_core.testing.check_plugin`` checks it.
"""

from __future__ import annotations

import numpy as np

from rlseg_core import Policy, hookimpl
from rlseg_core.combine.policy import allowed_actions


class ShapeBlock:
    """Region shape: area (fraction of the frame), bounding-box fill, aspect ratio, centroid."""

    names = ["area", "box_fill", "aspect", "centre_x", "centre_y"]

    @property
    def config(self) -> dict:
        return {"name": "shape"}

    def compute(self, context) -> np.ndarray:
        labels = context.superpixels.labels
        h, w = labels.shape
        ys, xs = np.mgrid[0:h, 0:w]
        flat, n = labels.ravel(), context.n
        count = np.bincount(flat, minlength=n).astype(np.float64)
        x0 = np.full(n, w, np.float64)
        y0 = np.full(n, h, np.float64)
        x1 = np.zeros(n)
        y1 = np.zeros(n)
        np.minimum.at(x0, flat, xs.ravel())
        np.minimum.at(y0, flat, ys.ravel())
        np.maximum.at(x1, flat, xs.ravel())
        np.maximum.at(y1, flat, ys.ravel())
        box_w, box_h = x1 - x0 + 1, y1 - y0 + 1
        centre_x = np.bincount(flat, xs.ravel(), n) / np.maximum(count, 1) / w
        centre_y = np.bincount(flat, ys.ravel(), n) / np.maximum(count, 1) / h
        return np.column_stack(
            [count / (h * w), count / (box_w * box_h), box_w / box_h, centre_x, centre_y]
        )


class LargestFirstPolicy(Policy):
    """Objects by decreasing predicted mask area (pixels), the largest first."""

    name = "largest-first"

    def order(self, obs, allowed=None):
        pixels = obs.features.pixel_count
        area = {a: float(pixels[obs.masks[a]].sum()) for a in self.scenario.actions}
        idx = allowed_actions(self.scenario, allowed)
        return sorted(idx, key=lambda i: (-area[self.scenario.actions[i]], i))


@hookimpl
def rlseg_register_feature_blocks(register):
    register("shape", ShapeBlock)


@hookimpl
def rlseg_register_policies(register):
    register(LargestFirstPolicy.name, LargestFirstPolicy)

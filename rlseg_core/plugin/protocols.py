"""The written contracts of what plugins register.

Each hook of :mod:`rlseg_core.plugin.spec` registers objects of one of these shapes. They are
:class:`typing.Protocol` classes: a plugin need not inherit from them (the built-in dataset and
policy base classes, :class:`rlseg_core.io.dataset.Dataset` and
:class:`rlseg_core.combine.policy.Policy`, do the bookkeeping for you), and
:mod:`rlseg_core.testing` checks a plugin against them on real data.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from rlseg_core.combine.mdp import Observation
    from rlseg_core.combine.scenario import Scenario
    from rlseg_core.config.registry import Category
    from rlseg_core.geometry.gravity import Geometry
    from rlseg_core.io.dataset import FrameRecord
    from rlseg_core.io.frame import RGBDFrame
    from rlseg_core.regions.features import FrameFeatures, RegionContext
    from rlseg_core.regions.superpixels import Superpixels


@runtime_checkable
class DatasetReader(Protocol):
    """A dataset reader class (``rlseg_register_datasets``); subclass
    :class:`~rlseg_core.io.dataset.Dataset`, which provides everything but :meth:`can_open` and
    ``_load``.

    ``cls(path, **options)`` opens ``path``; the instance lists its frames in ``records`` (frame
    id, split ``"train"``/``"test"``/None, scene or None) and loads them as
    :class:`~rlseg_core.io.frame.RGBDFrame` by index, by id (:meth:`frame`) or in order.
    """

    records: list[FrameRecord]
    class_names: list[str]
    source: str

    @classmethod
    def can_open(cls, path: Path) -> bool:
        """Whether ``path`` looks like this reader's layout (cheap: no frame is decoded)."""

    def __len__(self) -> int: ...

    def __getitem__(self, i: int) -> RGBDFrame: ...

    def frame(self, frame_id: str) -> RGBDFrame: ...

    def subset(self, split=None, scenes=None, ids=None) -> DatasetReader: ...


@runtime_checkable
class Superpixelizer(Protocol):
    """A superpixelizer (``rlseg_register_superpixelizers``), made as ``cls(**params)``."""

    @property
    def config(self) -> dict:
        """JSON-serialisable parameters (part of the feature-cache key)."""

    def segment(
        self, frame: RGBDFrame, geometry: Geometry, rng: np.random.Generator
    ) -> Superpixels:
        """A partition of ``frame`` into regions; deterministic given ``rng``."""


@runtime_checkable
class FeatureBlock(Protocol):
    """A per-region feature block (``rlseg_register_feature_blocks``), made as ``cls()``."""

    names: Sequence[str]

    @property
    def config(self) -> dict:
        """JSON-serialisable parameters (part of the feature-cache key)."""

    def compute(self, context: RegionContext) -> np.ndarray:
        """``(R, len(names))`` finite features of the frame's ``R`` regions."""


@runtime_checkable
class CategorySegmenter(Protocol):
    """A binary object/background segmenter kind (``rlseg_register_segmenters``).

    ``cls(category, feature_names, **params)`` makes an unfitted model of one category;
    ``params`` are the registry's ``defaults.segmenter_params`` and the category's own.
    Optionally, ``can_fit(frames) -> bool`` says whether labelled frames hold enough to train
    on; categories it refuses are skipped (and listed) instead of failing the whole run.
    Optionally, ``input_rows`` is ``(name, rows)``: the name of the per-region rows a model
    computes from each training frame's features and the function ``rows(frame) -> (R, D)``
    computing them; training computes rows that several categories name alike once per frame
    and hands them to the models as the frames' ``design_rows[name]``
    (:class:`~rlseg_core.regions.frame_store.StoredFrame`). Optionally, ``segment`` takes
    ``mirror=``, the features of the frame's left-right mirror, and averages its unary with
    the mirror's (flip averaging); a segmenter without it refuses a run that asks for that.
    """

    name: ClassVar[str]
    category: Category
    params: dict
    metrics_: dict

    def fit(self, frames: Sequence[FrameFeatures], cooc: np.ndarray) -> CategorySegmenter:
        """Train on labelled frames; ``cooc`` is the class co-occurrence count matrix. A
        ``fit`` that also takes ``progress`` (a callable of a stage's name) gets one, called as
        each stage begins, when a single category job trains."""

    def segment(self, features: FrameFeatures) -> tuple[np.ndarray, np.ndarray]:
        """``(mask, prob)``: the ``(R,)`` bool object mask and ``(R,)`` object probabilities."""

    def presence(self, features: FrameFeatures, mask: np.ndarray, prob: np.ndarray) -> dict:
        """``{"prior": float, "present": float, "components": [float]}`` of one frame."""

    def save(self, folder: Path, feature_hash: str, fingerprint: str) -> None:
        """Write the model folder atomically (plain arrays and JSON, no pickles)."""

    @classmethod
    def load(
        cls, folder: Path, category: Category, feature_names: Sequence[str], feature_hash: str
    ) -> Any:
        """Read a model folder written by :meth:`save`, refusing one of another category,
        kind or feature configuration with a :class:`~rlseg_core.errors.ModelError`."""


@runtime_checkable
class CombinationPolicy(Protocol):
    """A combination policy (``rlseg_register_policies``), made as ``cls(scenario, seed,
    **params)``;
    subclass :class:`~rlseg_core.combine.policy.Policy`.

    ``needs_fitting`` and ``needs_ground_truth`` declare what it needs; ``params`` are its
    constructor's keyword parameters and :meth:`state`/:meth:`load_state` what it learned (both
    stored in policy files as JSON).
    """

    name: ClassVar[str]
    needs_fitting: ClassVar[bool]
    needs_ground_truth: ClassVar[bool]
    scenario: Scenario
    params: dict

    def fit(self, observations: Sequence[Observation]) -> CombinationPolicy: ...

    def order(self, obs: Observation, allowed: Sequence[int] | None = None) -> list[int]:
        """A permutation of ``allowed`` (default: every action index)."""

    def state(self) -> dict: ...

    def load_state(self, state: dict) -> None: ...

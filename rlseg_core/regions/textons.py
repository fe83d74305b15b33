"""Textons: a filter bank, the codebook learned from its responses, and per-pixel assignment.

Every pixel's response to a 17-filter bank on a three-channel image (Gaussians on each channel at
three scales, Laplacians of Gaussian on the first channel at four, x and y Gaussian derivatives of
the first channel at two; Winn et al., ICCV 2005) is standardised and assigned to the nearest of
``K`` centres learned by k-means on train frames. A region's texton histogram then describes its
joint local structure, where the texture block's histograms see one filter at a time. Two
sources feed the bank: ``colour`` (the Lab image) and ``geometry`` (disparity ``1/z``, height
above the floor and ``|n . up|``, in the spirit of Gupta et al.'s HHA encoding).

A codebook is stored as ``.npz`` plain arrays (``centres``, ``mean``, ``scale`` and its
``source`` name) read with ``allow_pickle=False`` and validated; its
:attr:`~TextonCodebook.digest` goes into the feature configuration, so features made with
another codebook never mix with these.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlseg_core.errors import ModelError, ParameterError
from rlseg_core.geometry.gravity import Geometry
from rlseg_core.io.atomic import write_with
from rlseg_core.regions.colour import to_lab
from rlseg_core.regions.filters import gaussian_blur, laplacian, sobel

#: Scales (pixels at 320x240) of the Gaussians, Laplacians and derivatives of the bank.
GAUSSIAN_SIGMAS = (1.0, 2.0, 4.0)
LAPLACIAN_SIGMAS = (1.0, 2.0, 4.0, 8.0)
DERIVATIVE_SIGMAS = (2.0, 4.0)
N_RESPONSES = 3 * len(GAUSSIAN_SIGMAS) + len(LAPLACIAN_SIGMAS) + 2 * len(DERIVATIVE_SIGMAS)

#: The images a codebook can describe.
SOURCES = ("colour", "geometry")

_RESOURCES = Path(__file__).resolve().parent.parent / "resources"
#: The packaged codebooks, learned from the 795 NYUv2 train frames (``rlseg textons``).
DEFAULT_CODEBOOKS = {
    "colour": _RESOURCES / "textons.npz",
    "geometry": _RESOURCES / "textons_geometry.npz",
}


def block_name(source: str) -> str:
    """Name of the feature block that histograms ``source`` textons (also its columns' prefix)."""
    return "texton" if source == "colour" else f"{source}_texton"


def source_image(source: str, rgb: np.ndarray, geometry: Geometry) -> np.ndarray:
    """The (H, W, 3) float32 image the bank filters for ``source``: Lab for ``colour``;
    disparity (1/m), height (m) and ``|n . up|`` for ``geometry`` (0 where unknown)."""
    _check_source(source)
    if source == "colour":
        return to_lab(rgb)
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = 1.0 / geometry.points[..., 2]
    upright = np.abs(geometry.normals @ geometry.up.astype(np.float32))
    image = np.stack([disparity, geometry.height, upright], axis=-1)
    return np.nan_to_num(image, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)


def _check_source(source: str) -> None:
    if source not in SOURCES:
        raise ParameterError(
            f"unknown texton source '{source}'; expected one of {', '.join(SOURCES)}"
        )


def filter_responses(image: np.ndarray, stride: int = 1) -> np.ndarray:
    """Responses of the bank to an (H, W, 3) float image on every ``stride``-th pixel:
    ``(ceil(H / stride), ceil(W / stride), N_RESPONSES)`` float32."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    lead = image[..., 0]
    out = []
    for sigma in GAUSSIAN_SIGMAS:
        out.extend(np.moveaxis(gaussian_blur(image, sigma), -1, 0))
    for sigma in LAPLACIAN_SIGMAS:
        out.append(laplacian(gaussian_blur(lead, sigma)) * sigma**2)
    for sigma in DERIVATIVE_SIGMAS:
        smooth = gaussian_blur(lead, sigma)
        out.append(sobel(smooth, axis=1) * (sigma / 8.0))
        out.append(sobel(smooth, axis=0) * (sigma / 8.0))
    return np.stack([r[::stride, ::stride] for r in out], axis=-1)


@dataclass(frozen=True, eq=False)
class TextonCodebook:
    """``K`` texton centres in the standardised response space.

    Attributes
    ----------
    centres : (K, N_RESPONSES) float32
    mean, scale : (N_RESPONSES,) float32
        Standardisation of the raw responses, ``(r - mean) / scale``.
    source : str
        The image the responses are of (one of :data:`SOURCES`).
    """

    centres: np.ndarray
    mean: np.ndarray
    scale: np.ndarray
    source: str = "colour"

    @property
    def k(self) -> int:
        return int(self.centres.shape[0])

    @property
    def digest(self) -> str:
        """Hash of the arrays (names the codebook in feature configurations)."""
        h = hashlib.sha256()
        for a in (self.centres, self.mean, self.scale):
            h.update(np.ascontiguousarray(a, np.float32).tobytes())
        h.update(self.source.encode())
        return h.hexdigest()[:16]

    def assign(self, responses: np.ndarray) -> np.ndarray:
        """Index of the nearest centre of each response (``responses``: ``(..., N_RESPONSES)``)."""
        flat = (responses.reshape(-1, N_RESPONSES) - self.mean) / self.scale
        dist = (self.centres**2).sum(axis=1) - 2.0 * flat @ self.centres.T
        return dist.argmin(axis=1).reshape(responses.shape[:-1])

    def save(self, path: str | Path) -> None:
        """Write the codebook as an ``.npz`` file, atomically."""
        arrays = {k: np.asarray(getattr(self, k), np.float32) for k in ("centres", "mean", "scale")}
        arrays["source"] = np.array(self.source)
        write_with(path, lambda tmp: np.savez(tmp, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> TextonCodebook:
        """Read and validate a codebook written by :meth:`save`; anything else is a
        :class:`ModelError` naming the file and the array."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                raw = {k: data[k] for k in data.files}
        except Exception as exc:  # noqa: BLE001 - zipfile, numpy and OS errors of a damaged file
            raise ModelError(
                f"{path}: not a readable .npz texton codebook ({type(exc).__name__}: {exc})"
            ) from None
        expected = {"centres": (None, N_RESPONSES), "mean": (N_RESPONSES,), "scale": (N_RESPONSES,)}
        source = raw.pop("source", np.array("colour"))
        if source.dtype.kind != "U" or source.shape != () or str(source) not in SOURCES:
            raise ModelError(
                f"{path}: array 'source' must name one of {', '.join(SOURCES)}, got {source!r}"
            )
        if set(raw) != set(expected):
            raise ModelError(
                f"{path}: a texton codebook holds the arrays {sorted(expected)}, got {sorted(raw)}"
            )
        for name, shape in expected.items():
            a = raw[name]
            if a.dtype.kind not in "fiu" or a.ndim != len(shape) or a.shape[-1] != shape[-1]:
                raise ModelError(
                    f"{path}: array '{name}' must be numbers of shape {shape} (None: any), got "
                    f"{a.dtype} {a.shape}"
                )
            if not np.isfinite(a).all():
                raise ModelError(f"{path}: array '{name}' holds non-finite values")
        if raw["centres"].shape[0] < 2:
            raise ModelError(f"{path}: a texton codebook needs at least 2 centres")
        if (raw["scale"] <= 0).any():
            raise ModelError(f"{path}: array 'scale' must be positive")
        return cls(**{k: raw[k].astype(np.float32) for k in expected}, source=str(source))


def learn_codebook(
    images: Iterable[np.ndarray],
    source: str = "colour",
    k: int = 64,
    pixels_per_image: int = 2000,
    stride: int = 2,
    seed: int = 0,
) -> TextonCodebook:
    """Learn ``k`` textons of ``source`` images (see :func:`source_image`) by k-means on the
    bank's responses at ``pixels_per_image`` seeded random pixels of each image (every
    ``stride``-th pixel eligible)."""
    from sklearn.cluster import MiniBatchKMeans  # imported when learning, not when segmenting

    _check_source(source)
    if k < 2:
        raise ParameterError(f"a texton codebook needs at least 2 textons, got k={k}")
    rng = np.random.default_rng(seed)
    samples = []
    for image in images:
        responses = filter_responses(image, stride).reshape(-1, N_RESPONSES)
        take = rng.choice(len(responses), min(pixels_per_image, len(responses)), replace=False)
        samples.append(responses[take])
    if not samples or sum(len(s) for s in samples) < k:
        raise ParameterError(f"learning {k} textons needs at least {k} pixels of images")
    data = np.concatenate(samples).astype(np.float64)
    mean, scale = data.mean(axis=0), data.std(axis=0)
    scale = np.where(scale > 1e-6, scale, 1.0)
    kmeans = MiniBatchKMeans(
        n_clusters=k, random_state=seed, n_init=3, batch_size=4096, max_iter=200
    ).fit((data - mean) / scale)
    return TextonCodebook(
        kmeans.cluster_centers_.astype(np.float32),
        mean.astype(np.float32),
        scale.astype(np.float32),
        source,
    )

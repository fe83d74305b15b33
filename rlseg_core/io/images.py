"""Decoding image files from strangers: size, pixel count and shape checked from the header
before decoding, the decoder's own complaints about damaged data turned into a warning naming
the file, and EXIF orientation ignored (a registered RGB-D pair is used as stored)."""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.errors import FrameError
from rlseg_core.io.bounded import MAX_IMAGE_FILE_BYTES, read_regular_bytes

#: Most pixels of an image read (a 32-megapixel frame), and the largest ratio of its long
#: side to its short one: frames are resized to a fixed width, so a sliver would grow to
#: gigabytes.
MAX_IMAGE_PIXELS = 2**25
MAX_ASPECT_RATIO = 4.0

#: EXIF tag of the orientation a camera recorded (1: as stored).
_EXIF_ORIENTATION = 0x0112
#: What the image libraries print while decoding damaged data.
_DECODER_MESSAGE = re.compile(r"(Corrupt JPEG|Premature end|Invalid|Bogus|libpng|libtiff|TIFF)")
_JPEG_END, _PNG_END = b"\xff\xd9", b"IEND\xaeB`\x82"
_stderr_lock = threading.Lock()


def check_image_shape(height: int, width: int, where) -> None:
    """Refuse an image of more than :data:`MAX_IMAGE_PIXELS` pixels or a side ratio above
    :data:`MAX_ASPECT_RATIO`."""
    if height < 1 or width < 1:
        raise FrameError(f"{where}: image of {width}x{height} pixels holds no pixels")
    if height * width > MAX_IMAGE_PIXELS:
        raise FrameError(
            f"{where}: image of {width}x{height} pixels, more than the {MAX_IMAGE_PIXELS} read"
        )
    if max(height, width) > MAX_ASPECT_RATIO * min(height, width):
        raise FrameError(
            f"{where}: image of {width}x{height} pixels; a camera frame's sides differ by at "
            f"most a factor of {MAX_ASPECT_RATIO:g}"
        )


def decode_image(path: Path, kind: str, flags: int) -> np.ndarray:
    """Decode the ``kind`` image file ``path`` (``"rgb"``, ``"depth"``, ``"label"``) with
    OpenCV ``flags``; every problem is a :class:`FrameError` naming the file, and damaged data
    that still decodes is a warning naming it."""
    data = read_regular_bytes(path, f"{kind} file", FrameError, MAX_IMAGE_FILE_BYTES)
    if not data:
        raise FrameError(f"{path}: {kind} file is empty (0 bytes)")
    if data[:2] == b"\xff\xd8" and _JPEG_END not in data:
        raise FrameError(f"{path}: truncated JPEG (no end-of-image marker); the file is incomplete")
    if data[:8] == b"\x89PNG\r\n\x1a\n" and _PNG_END not in data:
        raise FrameError(f"{path}: truncated PNG (no IEND chunk); the file is incomplete")
    _check_header(data, path, kind)
    with _decoder_messages() as messages:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), flags | cv2.IMREAD_IGNORE_ORIENTATION)
    said = "; ".join(dict.fromkeys(messages))
    if image is None:
        raise FrameError(f"{path}: cannot decode as an image{f' ({said})' if said else ''}")
    if said:
        warnings.warn(
            f"{path}: the {kind} image is damaged ({said}); parts of it may be wrong",
            RuntimeWarning,
            stacklevel=3,
        )
    return image


def _check_header(data: bytes, path: Path, kind: str) -> None:
    """Size and orientation from the header alone, before any pixel is decoded."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
                orientation = image.getexif().get(_EXIF_ORIENTATION, 1) if kind == "rgb" else 1
    except Image.DecompressionBombError:
        raise FrameError(f"{path}: {kind} image of more than {MAX_IMAGE_PIXELS} pixels") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise FrameError(f"{path}: cannot read the {kind} file as an image ({exc})") from None
    check_image_shape(height, width, path)
    if orientation not in (1, None):
        warnings.warn(
            f"{path}: EXIF orientation {orientation} ignored; an RGB-D frame is read as stored, "
            "so that colour and depth stay registered (rotate both files to turn the frame)",
            RuntimeWarning,
            stacklevel=4,
        )


@contextlib.contextmanager
def _decoder_messages():
    """Collect the lines the image libraries print to the process's standard error while the
    block runs (their warnings about damaged data); anything else printed meanwhile is passed
    on."""
    messages: list[str] = []
    with _stderr_lock:
        sys.stderr.flush()
        saved = os.dup(2)
        with tempfile.TemporaryFile() as capture:
            os.dup2(capture.fileno(), 2)
            try:
                yield messages
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                capture.seek(0)
                text = capture.read().decode("utf-8", "replace")
    for line in text.splitlines():
        if _DECODER_MESSAGE.search(line):
            messages.append(line.strip())
        elif line.strip():
            print(line, file=sys.stderr)

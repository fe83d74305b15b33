"""Readers of files from strangers whose cost is bounded before any work: regular files only,
a size limit checked before reading, and ``.npy`` / ``.npz`` arrays whose declared sizes are
checked against a byte budget before anything is decompressed or allocated.

A FIFO or a device (``/dev/zero``) given in place of a file is refused without reading from
it, so a reader never blocks or runs out of memory on one; a file over its limit is refused
from its size alone.
"""

from __future__ import annotations

import io
import os
import re
import stat
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

from rlseg_core.errors import RlsegError, missing_error

#: Longest integer a JSON or YAML file may hold (an int64 has 19 digits).
MAX_INTEGER_DIGITS = 18
#: Largest JSON or YAML file read (model manifests, policies, packs, registries, intrinsics).
MAX_TEXT_BYTES = 16 * 2**20
#: Largest ``.npz`` or ``.npy`` file read, and the most bytes its arrays may hold once
#: decompressed.
MAX_ARRAY_FILE_BYTES = 256 * 2**20
MAX_ARRAY_BYTES = 1024 * 2**20
#: Largest image file read (colour, depth, label).
MAX_IMAGE_FILE_BYTES = 256 * 2**20


def read_regular_bytes(
    path: str | os.PathLike, what: str, error: type[Exception], limit: int
) -> bytes:
    """The bytes of the regular file ``path`` (a ``what``, e.g. "policy file"), at most
    ``limit`` of them; a folder, FIFO, device or socket, or a larger file, is an ``error``
    naming it, decided before any byte is read."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise missing_error(error)(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, expected a {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{path}: is a folder, expected a {what}")
        if not stat.S_ISREG(info.st_mode):
            raise error(
                f"{path}: is not a regular file (a pipe, device or socket); expected a {what}"
            )
        if info.st_size > limit:
            raise error(f"{path}: {info.st_size} bytes, more than the {limit} a {what} may have")
        with os.fdopen(fd, "rb", closefd=True) as f:
            fd = -1
            data = f.read(limit + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:  # grew while being read
        raise error(f"{path}: more than the {limit} bytes a {what} may have")
    return data


def _read_array(stream, where, what: str, error: type[Exception], budget: int) -> np.ndarray:
    """One ``.npy`` array from ``stream``: its header is read and checked (a plain numeric or
    boolean dtype, a size within ``budget`` bytes) before its data."""
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, EOFError, OSError, zlib.error, zipfile.BadZipFile) as exc:
        raise error(f"{where}: not a plain .npy array in the {what} ({exc})") from None
    if dtype.hasobject or dtype.kind not in "biufU" or dtype.subdtype is not None:
        raise error(f"{where}: array of dtype {dtype} in the {what}; expected plain numbers")
    count = 1
    for n in shape:
        count *= int(n)
    size = count * dtype.itemsize
    if size > budget:
        raise error(
            f"{where}: declares an array of {size} bytes {tuple(shape)}, more than the "
            f"{budget} a {what} may hold"
        )
    try:
        data = stream.read(size)
    except (OSError, EOFError, zlib.error, zipfile.BadZipFile) as exc:
        raise error(f"{where}: damaged data in the {what} ({exc})") from None
    if len(data) != size:
        raise error(f"{where}: the {what} ends before its array's {size} bytes (truncated)")
    array = np.frombuffer(data, dtype=dtype, count=count)
    order = "F" if fortran else "C"
    return array.reshape(shape, order=order).copy(order="C")


def load_npy(path: str | os.PathLike, what: str, error: type[Exception]) -> np.ndarray:
    """A plain ``.npy`` array, its file and declared size bounded (:data:`MAX_ARRAY_FILE_BYTES`,
    :data:`MAX_ARRAY_BYTES`) before its data is read."""
    data = read_regular_bytes(path, what, error, MAX_ARRAY_FILE_BYTES)
    return _read_array(io.BytesIO(data), path, what, error, MAX_ARRAY_BYTES)


def load_npz(
    path: str | os.PathLike,
    what: str,
    error: type[Exception],
    names: Iterable[str] | None = None,
    budget: int = MAX_ARRAY_BYTES,
) -> dict[str, np.ndarray]:
    """The arrays of a ``.npz`` file (those of ``names``, or all), read member by member: each
    member's declared size is checked against what is left of ``budget`` bytes before it is
    decompressed, so a small file that would inflate to gigabytes is refused unread."""
    data = read_regular_bytes(path, what, error, MAX_ARRAY_FILE_BYTES)
    wanted = None if names is None else set(names)
    out = {}
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        members = archive.infolist()
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise error(f"{path}: not a readable .npz {what} ({exc})") from None
    with archive:
        for info in members:
            name = info.filename.removesuffix(".npy")
            if wanted is not None and name not in wanted:
                continue
            if info.file_size > budget:
                raise error(
                    f"{path}: member '{name:.60}' inflates to {info.file_size} bytes, more than "
                    f"the {budget} left for a {what}"
                )
            budget -= info.file_size
            try:
                with archive.open(info) as stream:
                    out[name] = _read_array(stream, f"{path} ({name:.60})", what, error, budget)
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as exc:
                if isinstance(exc, RlsegError):
                    raise
                raise error(f"{path}: damaged member '{name:.60}' of the {what} ({exc})") from None
    return out


#: PyYAML's safe loader, in C where PyYAML was built with libyaml (ten times faster).
SAFE_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: A plain YAML integer (decimal, with optional sign and ``_`` separators).
_PLAIN_INTEGER = re.compile(r"[-+]?[0-9][0-9_]*")


def refuse_costly_yaml(text: str, where, error: type[Exception], kind: str) -> None:
    """Refuse, from the YAML events alone (linear in the text), what would cost more than the
    file's size to build: aliases (a few kilobytes of nested aliases expand to gigabytes) and
    integers longer than :data:`MAX_INTEGER_DIGITS` digits; ``kind`` (e.g. "a registry") names
    the file in the alias's message."""
    for event in yaml.parse(text, Loader=SAFE_YAML_LOADER):
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise error(
                f"{where}, line {line}: YAML alias *{event.anchor:.40}; {kind} spells every "
                "value out (aliases are not read)"
            )
        if (
            isinstance(event, yaml.ScalarEvent)
            and not event.style  # plain: None in PyYAML, "" in libyaml
            and _PLAIN_INTEGER.fullmatch(event.value)
            and len(event.value.lstrip("+-").replace("_", "")) > MAX_INTEGER_DIGITS
        ):
            raise error(f"{where}, line {line}: integer of more than {MAX_INTEGER_DIGITS} digits")


def read_yaml(path: str | os.PathLike, what: str, error: type[Exception]):
    """Parse the YAML file ``path`` (a ``what``) with the safe loader, after
    :func:`refuse_costly_yaml`; anything unreadable raises ``error`` naming the file."""
    raw = read_regular_bytes(path, what, error, MAX_TEXT_BYTES)
    try:
        text = raw.decode("utf-8")
        refuse_costly_yaml(text, path, error, f"a {what}")
        return yaml.load(text, Loader=SAFE_YAML_LOADER)  # noqa: S506 - a safe loader
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text ({exc})") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: not a valid {what} ({exc})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{path}: not a valid {what} ({exc})") from None

"""Atomic file output (write to a temporary file in the target folder, then rename), the check
that an output folder holds nothing but its own kind of output, and the matching JSON reader
with errors that name the file."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from rlseg_core.errors import RlsegError
from rlseg_core.io.bounded import MAX_INTEGER_DIGITS, MAX_TEXT_BYTES, read_regular_bytes


def foreign_entries(
    folder: Path, is_own: Callable[[Path], bool], written: str, error: type = RlsegError
) -> list[str]:
    """The names of ``folder``'s visible entries that ``is_own`` does not claim, sorted (none for
    a folder not made yet); a file at ``folder`` is an ``error`` ("... is a file; ``written``
    into a folder")."""
    if folder.exists() and not folder.is_dir():
        raise error(f"{folder}: is a file; {written} into a folder")
    if not folder.is_dir():
        return []
    return sorted(e.name for e in folder.iterdir() if not e.name.startswith(".") and not is_own(e))


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    Parameters
    ----------
    target : path-like
        Final location. Its parent folder is created when missing.
    suffix : str
        Suffix of the temporary file (some writers, e.g. ``cv2.imwrite`` and ``np.savez``,
        choose the format from it).

    Notes
    -----
    On an exception the temporary file is removed and ``target`` is left untouched, so a
    reader never sees a half-written file.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=suffix or target.suffix
    )
    os.fchmod(fd, 0o666 & ~current_umask())
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def current_umask() -> int:
    """The process's file-creation mask (read without changing it for long)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def make_temp_dir(target: str | os.PathLike) -> Path:
    """A new hidden folder beside ``target`` (to be renamed onto it), with the umask's mode."""
    target = Path(target)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.tmp-"))
    tmp.chmod(0o777 & ~current_umask())
    return tmp


def write_text(target: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``target`` atomically (UTF-8)."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(target: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``target`` atomically (non-finite numbers are refused)."""
    write_text(target, json_text(obj))


def json_text(obj: Any) -> str:
    """``obj`` as the indented JSON text :func:`write_json` writes."""
    return json.dumps(obj, indent=2, sort_keys=True, default=_json_default, allow_nan=False) + "\n"


def write_with(target: str | os.PathLike, writer: Callable[[Path], Any]) -> None:
    """Call ``writer(tmp_path)`` and rename the result onto ``target`` atomically."""
    with atomic_path(target) as tmp:
        writer(tmp)


def _json_default(obj: Any) -> Any:
    """Convert numpy scalars and arrays for :func:`json.dumps`."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot write {type(obj).__name__} as JSON")


def read_json(path: str | os.PathLike, what: str, error: type[Exception]):
    """Parse the JSON file ``path`` (a ``what``, e.g. "policy file"); a missing, oversized or
    malformed file, or one that is not a regular file, raises ``error`` naming it. Every number
    must be finite (``NaN``, ``Infinity`` and ``1e400`` are refused) and every integer at most
    :data:`MAX_INTEGER_DIGITS` digits long."""
    path = Path(path)
    data = read_regular_bytes(path, what, error, MAX_TEXT_BYTES)
    try:
        return json.loads(
            data.decode("utf-8"),
            parse_constant=_refuse_constant,
            parse_float=_finite_float,
            parse_int=_bounded_int,
        )
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not a valid {what} ({exc})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{path}: not a valid {what} ({exc})") from None


def _refuse_constant(name: str):
    """JSON's non-standard NaN and Infinity are refused: every stored number must be finite."""
    raise ValueError(f"non-finite number {name}; every number must be finite")


def _finite_float(text: str) -> float:
    """A JSON number with a fraction or exponent, refused when it overflows to infinity."""
    value = float(text)
    if value in (float("inf"), float("-inf")):
        raise ValueError(f"number {text:.40} overflows; every number must be finite")
    return value


def _bounded_int(text: str) -> int:
    """A JSON integer of at most :data:`MAX_INTEGER_DIGITS` digits."""
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise ValueError(
            f"integer of {len(text.lstrip('-'))} digits; at most {MAX_INTEGER_DIGITS} are read"
        )
    return int(text)

"""Exceptions raised by rlseg. Every one carries a message that names the offending input.

Each also subclasses the built-in exception a Python user would catch for it: bad values and
malformed files are :class:`ValueError`, unknown names :class:`KeyError`, missing files and
folders :class:`FileNotFoundError`, so ``except ValueError`` works as well as
``except RlsegError``.
"""

import difflib
from collections.abc import Iterable


class RlsegError(Exception):
    """Base class of every error rlseg raises on bad input or bad configuration."""

    def __str__(self) -> str:  # KeyError would show its message quoted
        return str(self.args[0]) if len(self.args) == 1 else super().__str__()


class RegistryError(RlsegError, ValueError):
    """``registry.yaml`` (or a dict in its shape) is malformed, or a name in it is unknown."""


class UnknownNameError(RegistryError, KeyError):
    """A category, class or scene name that the registry does not know."""


class FrameError(RlsegError, ValueError):
    """An RGB-D frame or one of its files is unreadable or inconsistent."""


class DatasetError(RlsegError, ValueError):
    """A dataset folder or file cannot be opened as the layout it claims to be."""


class PluginError(RlsegError, RuntimeError):
    """A plugin failed to load, registered something invalid, or raised in a hook."""


class UnknownPluginError(PluginError, KeyError):
    """No installed plugin registered the dataset reader, superpixelizer, feature block,
    segmenter or policy of that name."""


class ModelError(RlsegError, ValueError):
    """A stored model or policy is tampered with or does not fit the current config."""


class ParameterError(RlsegError, ValueError):
    """An option or a plugin parameter is invalid: an unknown choice, out of range, or in
    conflict with another. ``parameter`` names the one parameter at fault, where there is
    one."""

    def __init__(self, message: str, parameter: str | None = None):
        super().__init__(message)
        self.parameter = parameter


class CacheError(RlsegError, ValueError):
    """A feature-cache entry is missing, corrupt, or of another frame or feature configuration."""


class MissingFileError(RlsegError, FileNotFoundError):
    """A file or folder named as input does not exist."""


class MissingFrameFileError(FrameError, MissingFileError):
    """A frame's colour, depth, label or intrinsics file does not exist."""


class MissingDatasetError(DatasetError, MissingFileError):
    """A dataset path does not exist."""


class MissingModelError(ModelError, MissingFileError):
    """A models folder, a category's model folder or a policy file does not exist."""


class MissingRegistryError(RegistryError, MissingFileError):
    """A registry file does not exist."""


def missing_error(family: type[RlsegError]) -> type[RlsegError]:
    """The "does not exist" error of an error family (e.g. :class:`MissingModelError` of
    :class:`ModelError`)."""
    return {
        RegistryError: MissingRegistryError,
        FrameError: MissingFrameFileError,
        DatasetError: MissingDatasetError,
        ModelError: MissingModelError,
    }.get(family, MissingFileError)


#: Most characters of one message printed.
MAX_PRINTED = 2000


def printable(text: str, limit: int = MAX_PRINTED) -> str:
    """``text`` safe to print on a terminal: control characters (escape sequences, newlines)
    written as escapes (``\\x1b``, ``\\n``), and cut after ``limit`` characters with a note of
    how many were left out."""
    text = str(text)
    safe = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text[: limit + 1])
    if len(text) > limit or len(safe) > limit:
        return f"{safe[:limit]}... ({len(text)} characters in all)"
    return safe


def did_you_mean(names: Iterable[str], known: Iterable[str]) -> str:
    """`` (did you mean 'chair'?)`` naming the known names closest to mistyped ``names``
    (empty when none is close), for the messages of unknown names; case and the choice of
    space, ``_`` or ``-`` between words do not count as differences ('TABLE' -> 'table',
    'night_stand' -> 'night stand')."""
    folded = {}
    for name in known:
        folded.setdefault(_folded(name), name)
    close = [
        folded[m[0]]
        for n in names
        if (m := difflib.get_close_matches(_folded(n), list(folded), n=1, cutoff=0.7))
    ]
    if not close:
        return ""
    return f" (did you mean {', '.join(repr(c) for c in dict.fromkeys(close))}?)"


def _folded(name: str) -> str:
    """``name`` in lower case, its words separated by single spaces."""
    return " ".join(name.lower().replace("_", " ").replace("-", " ").split())

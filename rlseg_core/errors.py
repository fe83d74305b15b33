"""Exceptions raised by rlseg. Every one carries a message that names the offending input."""


class RlsegError(Exception):
    """Base class of every error rlseg raises on bad input or bad configuration."""


class RegistryError(RlsegError):
    """``registry.yaml`` (or a dict in its shape) is malformed."""


class FrameError(RlsegError):
    """An RGB-D frame or one of its files is missing, unreadable or inconsistent."""


class DatasetError(RlsegError):
    """A dataset folder or file cannot be opened as the layout it claims to be."""


class PluginError(RlsegError):
    """A plugin failed to load, registered something invalid, or raised in a hook."""


class ModelError(RlsegError):
    """A stored model or policy is missing, tampered with, or does not fit the current config."""

"""Loading, validating and querying plugins (pluggy), with per-plugin error attribution."""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pluggy

from rlseg_core.errors import PluginError, UnknownPluginError, did_you_mean
from rlseg_core.plugin import spec as hookspecs

#: Environment variable holding comma-separated plugin names that must not be loaded.
BLOCK_ENV = "RLSEG_BLOCK_PLUGINS"

#: The built-in plugins, registered in code before any third-party plugin: (name, module). The
#: ``rlseg`` entry-point group is for third-party plugins only.
BUILTIN_PLUGINS = (
    ("builtin_datasets", "rlseg_plugins.datasets"),
    ("builtin_superpixelizers", "rlseg_plugins.superpixelizers"),
    ("builtin_features", "rlseg_plugins.feature_blocks"),
    ("builtin_categories", "rlseg_plugins.categories"),
    ("builtin_policies", "rlseg_plugins.policies"),
)

#: The tables of registered things, the hook that fills each, and what one item is called.
TABLES = {
    "datasets": ("rlseg_register_datasets", "dataset reader"),
    "superpixelizers": ("rlseg_register_superpixelizers", "superpixelizer"),
    "feature_blocks": ("rlseg_register_feature_blocks", "feature block"),
    "segmenters": ("rlseg_register_segmenters", "segmenter"),
    "policies": ("rlseg_register_policies", "policy"),
}


@dataclass(frozen=True)
class Provided:
    """Something a plugin registered: the object, its name, and which plugin provided it."""

    name: str
    obj: Any
    plugin: str


class PluginHost:
    """The loaded plugins and the tables of what they registered.

    Parameters
    ----------
    extra_plugins : iterable of module or object, optional
        Plugins to register in addition to the ``rlseg`` entry points (e.g. in tests).
    blocked : iterable of str, optional
        Plugin (entry-point) names not to load; the names in ``$RLSEG_BLOCK_PLUGINS`` are
        added to these.
    load_entry_points : bool
        Load the built-in plugins (:data:`BUILTIN_PLUGINS`) and the third-party plugins of the
        ``rlseg`` entry-point group.
    """

    def __init__(
        self,
        extra_plugins: Iterable[Any] = (),
        blocked: Iterable[str] = (),
        load_entry_points: bool = True,
    ):
        self.blocked = set(blocked) | {
            n.strip() for n in os.environ.get(BLOCK_ENV, "").split(",") if n.strip()
        }
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self._distributions: dict[str, tuple[str, str]] = {}
        self.pm.add_hookspecs(hookspecs)
        for name in self.blocked:
            self.pm.set_blocked(name)
        if load_entry_points:
            self._load_builtins()
            self._load_entry_points()
        for plugin in extra_plugins:
            name = getattr(plugin, "__name__", None) or type(plugin).__name__
            if name in self.blocked or self.pm.is_registered(plugin):
                continue
            self._register(plugin, name)
        try:
            self.pm.check_pending()
        except pluggy.PluginValidationError as exc:
            name = self.pm.get_name(exc.plugin) if getattr(exc, "plugin", None) is not None else "?"
            raise PluginError(f"plugin '{name}' implements an unknown hook: {exc}") from None
        self.tables = {table: self._collect(hook) for table, (hook, _) in TABLES.items()}

    def _load_builtins(self) -> None:
        from rlseg_core.version import __version__

        for name, module in BUILTIN_PLUGINS:
            if name not in self.blocked:
                self._register(importlib.import_module(module), name)
                self._distributions[name] = ("rlseg", __version__)

    def _load_entry_points(self) -> None:
        for ep in importlib.metadata.entry_points(group=hookspecs.PROJECT):
            if ep.name in self.blocked or self.pm.get_plugin(ep.name) is not None:
                continue
            try:
                module = ep.load()
            except Exception as exc:  # noqa: BLE001 - any import failure of a plugin is reported
                raise PluginError(
                    f"plugin '{ep.name}' ({ep.value}) failed to import: {type(exc).__name__}: {exc}"
                ) from exc
            self._register(module, ep.name, dist=ep.dist)

    def _register(self, plugin: Any, name: str, dist=None) -> None:
        try:
            self.pm.register(plugin, name=name)
        except pluggy.PluginValidationError as exc:
            raise PluginError(f"plugin '{name}' is invalid: {exc}") from None
        except ValueError as exc:
            raise PluginError(f"plugin '{name}' cannot be registered: {exc}") from None
        if dist is not None:
            self._distributions[name] = (dist.metadata["Name"], dist.version)

    def call_hook(
        self, hook_name: str, on_register: Callable[[str, tuple], None], **kwargs
    ) -> None:
        """Call ``hook_name`` through pluggy with a ``register`` callback that tells
        ``on_register(plugin_name, args)`` which plugin registered each item.

        Pluggy orders the implementations (``tryfirst``, ``trylast``, wrappers); the plugin is
        found as the implementation on the call stack. A hook that raises is reported as a
        :class:`PluginError` naming the plugin and the hook.
        """
        hook = getattr(self.pm.hook, hook_name)
        owners = {impl.function.__code__: impl.plugin_name for impl in hook.get_hookimpls()}

        def register(*args) -> None:
            on_register(_caller(owners, sys._getframe(1)), args)

        try:
            hook(register=register, **kwargs)
        except PluginError:
            raise
        except Exception as exc:  # noqa: BLE001 - a plugin's own failure is reported with its name
            plugin = _raiser(owners, exc.__traceback__)
            raise PluginError(
                f"plugin '{plugin}' raised in {hook_name}: {type(exc).__name__}: {exc}"
            ) from exc

    def _collect(self, hook_name: str) -> dict[str, Provided]:
        table: dict[str, Provided] = {}

        def on_register(plugin_name: str, args: tuple) -> None:
            if len(args) != 2:
                raise PluginError(
                    f"plugin '{plugin_name}': {hook_name} must call register(name, cls), got "
                    f"{len(args)} argument(s)"
                )
            name, obj = args
            if not isinstance(name, str) or not name:
                raise PluginError(
                    f"plugin '{plugin_name}': {hook_name} registered a non-string name {name!r}"
                )
            if name in table:
                first, second = sorted((table[name].plugin, plugin_name))
                raise PluginError(
                    f"{hook_name}: '{name}' registered by both plugin '{first}' and plugin "
                    f"'{second}'"
                )
            table[name] = Provided(name, obj, plugin_name)

        self.call_hook(hook_name, on_register)
        return table

    def get(self, table: str, name: str) -> Any:
        """Return the object registered under ``name`` in ``table`` (e.g. ``"policies"``)."""
        found = self.tables[table]
        if name not in found:
            known = ", ".join(sorted(found)) or "none"
            raise UnknownPluginError(
                f"unknown {TABLES[table][1]} '{name}'{did_you_mean([name], found)}; "
                f"installed: {known}"
            )
        return found[name].obj

    def plugins(self) -> list[dict]:
        """Describe every loaded plugin: name, distribution, version and what it registered."""
        out = []
        for name, plugin in self.pm.list_name_plugin():
            if plugin is None:  # a blocked name
                continue
            provides = {
                what: sorted(p.name for p in table.values() if p.plugin == name)
                for what, table in self.tables.items()
            }
            dist, version = self._distributions.get(name, (None, None))
            out.append(
                {
                    "name": name,
                    "module": plugin.__name__
                    if isinstance(plugin, ModuleType)
                    else type(plugin).__name__,
                    "distribution": dist,
                    "version": version,
                    "provides": {k: v for k, v in provides.items() if v},
                }
            )
        return sorted(out, key=lambda p: p["name"])


def _caller(owners: dict, frame) -> str:
    """The plugin whose hook implementation is on the stack at ``frame`` or above it."""
    while frame is not None:
        if frame.f_code in owners:
            return owners[frame.f_code]
        frame = frame.f_back
    raise PluginError("register() was called outside a hook implementation")


def _raiser(owners: dict, tb) -> str:
    """The plugin whose hook implementation is deepest in traceback ``tb``."""
    plugin = "?"
    while tb is not None:
        plugin = owners.get(tb.tb_frame.f_code, plugin)
        tb = tb.tb_next
    return plugin

"""Loading, validating and querying plugins (pluggy), with per-plugin error attribution."""

from __future__ import annotations

import importlib.metadata
import os
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Callable, Iterable

import pluggy

from . import hookspecs
from .errors import PluginError

#: Environment variable holding comma-separated plugin names that must not be loaded.
BLOCK_ENV = "RLSEG_BLOCK_PLUGINS"

#: Hook name of each kind of thing a plugin can register.
KIND_HOOKS = {
    "datasets": "rlseg_register_datasets",
    "superpixelizers": "rlseg_register_superpixelizers",
    "feature_blocks": "rlseg_register_feature_blocks",
    "segmenters": "rlseg_register_segmenters",
    "combiners": "rlseg_register_combiners",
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
        Load the plugins of the ``rlseg`` entry-point group (the built-ins are among them).
    """

    def __init__(self, extra_plugins: Iterable[Any] = (), blocked: Iterable[str] = (), load_entry_points: bool = True):
        self.blocked = set(blocked) | {n.strip() for n in os.environ.get(BLOCK_ENV, "").split(",") if n.strip()}
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self._distributions: dict[str, tuple[str, str]] = {}
        self.pm.add_hookspecs(hookspecs)
        for name in self.blocked:
            self.pm.set_blocked(name)
        if load_entry_points:
            self._load_entry_points()
        for plugin in extra_plugins:
            name = getattr(plugin, "__name__", None) or type(plugin).__name__
            if name in self.blocked:
                continue
            self._register(plugin, name)
        try:
            self.pm.check_pending()
        except pluggy.PluginValidationError as exc:
            name = self.pm.get_name(exc.plugin) if getattr(exc, "plugin", None) is not None else "?"
            raise PluginError(f"plugin '{name}' implements an unknown hook: {exc}") from None
        self.tables = {kind: self._collect(hook) for kind, hook in KIND_HOOKS.items()}

    def _load_entry_points(self) -> None:
        for ep in importlib.metadata.entry_points(group=hookspecs.PROJECT):
            if ep.name in self.blocked or self.pm.get_plugin(ep.name) is not None:
                continue
            try:
                module = ep.load()
            except Exception as exc:  # noqa: BLE001 - any import failure of a plugin is reported
                raise PluginError(f"plugin '{ep.name}' ({ep.value}) failed to import: {type(exc).__name__}: {exc}") from exc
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

    def call_each(self, hook_name: str, make_register: Callable[[str], Callable], **kwargs) -> None:
        """Call every implementation of ``hook_name`` with a ``register`` callback bound to its plugin.

        A hook that raises, or that is called with an argument it does not declare, is
        reported as a :class:`PluginError` naming the plugin and the hook.
        """
        hook = getattr(self.pm.hook, hook_name)
        for impl in hook.get_hookimpls():  # registration order: built-ins first
            args = {"register": make_register(impl.plugin_name), **kwargs}
            unknown = [a for a in impl.argnames if a not in args]
            if unknown:
                raise PluginError(
                    f"plugin '{impl.plugin_name}': {hook_name} asks for unknown argument(s) {', '.join(unknown)}"
                )
            try:
                impl.function(**{a: args[a] for a in impl.argnames})
            except PluginError:
                raise
            except Exception as exc:  # noqa: BLE001 - a plugin's own failure is reported with its name
                raise PluginError(f"plugin '{impl.plugin_name}' raised in {hook_name}: {type(exc).__name__}: {exc}") from exc

    def _collect(self, hook_name: str) -> dict[str, Provided]:
        table: dict[str, Provided] = {}

        def make_register(plugin_name: str):
            def register(name: str, obj: Any) -> None:
                if not isinstance(name, str) or not name:
                    raise PluginError(f"plugin '{plugin_name}': {hook_name} registered a non-string name {name!r}")
                if name in table:
                    raise PluginError(
                        f"{hook_name}: '{name}' registered by both plugin '{table[name].plugin}' and plugin '{plugin_name}'"
                    )
                table[name] = Provided(name, obj, plugin_name)

            return register

        self.call_each(hook_name, make_register)
        return table

    def get(self, kind: str, name: str) -> Any:
        """Return the object registered under ``name`` for ``kind`` (e.g. ``"combiners"``)."""
        table = self.tables[kind]
        if name not in table:
            known = ", ".join(sorted(table)) or "none"
            raise PluginError(f"unknown {kind[:-1].replace('_', ' ')} '{name}'; installed: {known}")
        return table[name].obj

    def plugins(self) -> list[dict]:
        """Describe every loaded plugin: name, distribution, version and what it registered."""
        out = []
        for name, plugin in self.pm.list_name_plugin():
            if plugin is None:  # a blocked name
                continue
            provides = {
                kind: sorted(p.name for p in table.values() if p.plugin == name) for kind, table in self.tables.items()
            }
            dist, version = self._distributions.get(name, (None, None))
            out.append(
                {
                    "name": name,
                    "module": plugin.__name__ if isinstance(plugin, ModuleType) else type(plugin).__name__,
                    "distribution": dist,
                    "version": version,
                    "provides": {k: v for k, v in provides.items() if v},
                }
            )
        return sorted(out, key=lambda p: p["name"])

"""The plugin system: the hooks a plugin implements (:mod:`.spec`), the written contracts of
what it registers (:mod:`.protocols`), the pluggy manager that loads plugins and attributes
everything they register to them (:mod:`.manager`), and the contract checks a plugin author
runs on their own plugin (:mod:`.contract`).
"""

"""Configuration: ``registry.yaml`` (dataset classes, background, scenes and their objects,
defaults) and the categories plugins register against it (:mod:`.registry`).
"""

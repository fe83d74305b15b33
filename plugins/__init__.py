"""Built-in rlseg plugins, registered through the ``rlseg`` entry-point group like any other."""

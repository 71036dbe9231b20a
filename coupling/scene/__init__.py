"""Scenes: the TOML format (``schema``: keys, units and checks; ``spec``: the frozen specs,
one per table), loading them (``load``: a built-in scene by name or a file), the built-in
scenes (``builtin/``), the rotor model a scene builds (``build``) and what it contains in
words (``describe``)."""

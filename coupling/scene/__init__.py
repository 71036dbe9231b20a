"""Scenes: the TOML format (``schema``: keys, units and checks; ``spec``: the frozen specs
and loading), the built-in scenes (``builtin/``), and the rotor model a scene builds
(``build``)."""

"""The ``gears`` command line: ``main`` assembles the sub-commands, one module each
(``check``, ``run``, ``demo``, ``test``, ``measure``, ``compare``, ``modes``, ``export``,
``bench``, ``study``, ``scenes``), and ``common`` holds what they share."""

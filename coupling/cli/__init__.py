"""The ``gears`` command line (``commands``)."""

"""GEARS coupling: the rotor-housing coupling layer and what drives it.

At this package's root, the coupling layer itself: the modal housing as linear DOFs of the
rotor's system and its seats, sensors and motor reaction (``modal_housing``), the
partitioned exchange of bearing forces and seat motion (``partitioned``), where a scene's
housing modes come from (``housing_source``), and the errors GEARS reports (``errors``).

Subpackages, one concern each (the data flows top to bottom):

- ``scene``: the scene format (schema, specs, loading), the built-in scenes, and the model
  a scene builds;
- ``run``: integrating a scene with either engine, the results, plots and ParaView files;
- ``studies``: accuracy, stability, mode count, calibration and contrast, with their
  references (exact clearance solution, solve_ivp);
- ``experiment``: pickups, ``gears measure`` and ``gears compare``;
- ``bench``: ``gears bench``;
- ``cli``: the ``gears`` command line.
"""

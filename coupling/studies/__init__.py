"""Studies over many runs: error against run time (``accuracy``, with the references
``clearance_exact`` and ``ivp_reference``), stiff and extreme cases (``stability``), the
housing's mode count (``modes``), calibration (``calibration``) and the contrast
experiment (``contrast``)."""

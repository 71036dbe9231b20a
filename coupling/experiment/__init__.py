"""The paper's contrast experiment: magnetic pickups and their tooth-pass angles
(``pickups``), S(t) from two pickups (``measure``), and a measurement against a run
(``compare``)."""

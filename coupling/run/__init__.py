"""Runs: a scene integrated by the native or the Python engine (``simulate``), its results
(``results``: the recorder, result.h5, summary.json), plots (``plots``) and ParaView
files (``paraview``)."""

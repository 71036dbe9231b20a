"""The paper's contrast experiment: two magnetic pickups facing the pinion and the gear.

- ``angle``: a member's angle from its pickup's signal (tooth passes, repairs), and S(t)
  from two of them; ``phase``: the angle between passes from the waveform's phase;
- ``synthesis``: the signals a run's motion would give; ``run_pickups``: a run's synthetic
  pickups written beside its results; ``signals``: pickup files (CSV, WAV);
- ``measure``: `gears measure`; ``compare``: `gears compare`, a measurement against a run.
"""

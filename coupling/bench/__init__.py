"""``gears bench``: the engines' performance on this machine (``suite`` runs the parts and
writes bench.json and bench.md): the accuracy ladder against solve_ivp (``ladder``), the
coupled grinder's start-up and native against Python (``startup``), the linear rotor and
the cost's scaling (``scaling``), the table (``report``)."""

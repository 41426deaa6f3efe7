"""The stress suite (issue 11): scenes that push the solver (violent dam breaks, fast solids, a thin
wall, a thrown block, a full tank, columns at rest), each run and measured from the particles and
the geometry: completed, non-finite values, max speed against the scene's speed scale, compression,
particles inside solids / through a thin wall / out of the tank, energy over time.

scenes.py holds the one scene list (tools/stress.py runs it at full size, tests/test_stress.py at
a bounded size), probe.py the per-step measurement kernel, suite.py the runs and the table.
"""

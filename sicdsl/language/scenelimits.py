"""The fixed geometry of every compiled scene that the checker reasons about, and the gripper's defaults.

The simulation layer (`compilers/dmc/scene.py`) builds its scene from these numbers, and the checker compares
the spec's regions and stacks with them, so both read one definition. They live in the language layer because
the checker may not import the simulator. The gripper's values are defaults: `type gripper { ... }` overrides
them per spec (`sicdsl/language/bodies.py`), and a spec that does not keeps these exact numbers.
"""

from __future__ import annotations

TABLE_HALF = (0.45, 0.45, 0.02)      # m, half extents of the table; its top is the plane z = 0
WORKSPACE_LO = (-0.35, -0.35, 0.01)  # m, default limits of the gripper's pinch point; z above the tabletop
WORKSPACE_HI = (0.35, 0.35, 0.45)
TIMESTEP = 0.002                     # s, physics step
N_SUBSTEPS = 20                      # physics steps per control step: 25 Hz control
CONTROL_PERIOD = TIMESTEP * N_SUBSTEPS
MAX_STEP = 0.05                      # m, default pinch-point target travel per control step at |action| = 1
FINGER_RANGE = 0.05                  # m, travel of each finger from the centre line
FINGER_FORCE = 6.0                   # N, default force limit of each finger's position actuator

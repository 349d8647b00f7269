"""The fixed geometry of every compiled scene that the checker reasons about: the table and the gripper's reach.

The simulation layer (`compilers/dmc/scene.py`) builds its scene from these numbers, and the checker compares
the spec's regions and stacks with them, so both read one definition. They live in the language layer because
the checker may not import the simulator.
"""

from __future__ import annotations

TABLE_HALF = (0.45, 0.45, 0.02)      # m, half extents of the table; its top is the plane z = 0
WORKSPACE_LO = (-0.35, -0.35, 0.01)  # m, limits of the gripper's pinch point; z above the tabletop
WORKSPACE_HI = (0.35, 0.35, 0.45)

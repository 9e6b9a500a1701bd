"""Test-only independent references for flexible arms in gravity and fast rotation.

Nothing here imports modelgen: the finite-element model (`fe.py`) reads the robot
description TOML itself, and `exudyn_ref.py` builds the same arms in Exudyn. The
published tables the references are validated against live in `tables.py`.
"""

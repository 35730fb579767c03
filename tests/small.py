"""Small sizes shared by the CPU tests."""

from warpbiped.soil.terrain import TerrainConfig

SMALL = TerrainConfig(length=1.2, width=0.4, behind_fraction=0.5)
"""A 1.2 m x 0.4 m soil window: the robot's footprint reach (0.505 m) behind and ahead of the pelvis."""

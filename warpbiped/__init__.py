"""warpbiped: a GPU-parallel simulator and DDPG trainer for a 7-link biped on deformable SCM soil."""

import warp as wp

wp.config.enable_backward = False  # no gradients anywhere: halves kernel compile time
wp.config.log_level = wp.LOG_WARNING  # no init banner or per-module load lines

__version__ = "0.1.0"

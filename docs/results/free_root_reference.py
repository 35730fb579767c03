"""The reference controller (zero residual) with the free root: when it falls, and which way it tips.

Every joint of the biped turns about the lateral axis, so with the free root nothing actuates roll. Prints,
per ground, the fall times of 16 randomised episodes and the pelvis up axis u at the fall (|u_y| lateral,
|u_x| forward). Run: python docs/results/free_root_reference.py (CPU, about a minute).
"""

import numpy as np
import torch

from warpbiped.env import BipedEnv, EnvConfig

WORLDS, STEPS = 16, 150

for soil in ("rigid", "soft"):
    env = BipedEnv(WORLDS, "cpu", EnvConfig(root="free", gait="residual", soil=soil, seed=1))
    env.reset()
    pelvis = np.asarray(env.indices.pelvis_body)
    fall_s, up_y, up_x = (np.full(WORLDS, np.nan) for _ in range(3))
    for k in range(STEPS):
        x, y, z, w = env.state_0.body_q.numpy()[pelvis, 3:7].T  # before the step that ends the episode
        terminated = env.step(torch.zeros(WORLDS, 7))[2].cpu().numpy()
        new = terminated & np.isnan(fall_s)
        fall_s[new] = (k + 1) * env.config.control_dt
        up_y[new], up_x[new] = (2 * (y * z - w * x))[new], (2 * (x * z + w * y))[new]
    print(
        f"{soil}: {np.isfinite(fall_s).sum()}/{WORLDS} fall within {STEPS * env.config.control_dt:.0f} s, "
        f"median {np.nanmedian(fall_s):.2f} s (min {np.nanmin(fall_s):.2f}, max {np.nanmax(fall_s):.2f}); "
        f"pelvis up axis at the fall: median |u_y| {np.nanmedian(np.abs(up_y)):.2f} (lateral), "
        f"|u_x| {np.nanmedian(np.abs(up_x)):.2f} (forward)"
    )

"""Success rate per soil of the soft-only and the soil-randomised policies: ``four_soils_h100.png``.

Reads the ``warpbiped eval ... --soil soft mid lete_sand soft_half_kphi --episodes 256`` results of the runs
(``runs/<run>/eval_four_soils.json``, ``soils.<name>.success_rate``) and draws one group of bars per soil, one bar
per policy.
Run from anywhere: ``python docs/results/four_soils.py``.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).parent
RUNS = {
    "PPO, soft only": "ppo_residual_soft_seed0",
    "TD3, soft only": "td3_residual_soft_seed0",
    "PPO, random: each parameter drawn": "ppo_residual_random_soil",
    "TD3, random: each parameter drawn": "td3_residual_random_soil",
    "PPO, random: sinkage spread": "ppo_residual_random_sinkage",
    "PPO, random: sinkage spread, k_phi <= 2e6": "ppo_residual_random_sinkage_kphi2e6",
    "PPO, random: sinkage spread, k_phi 5e4...2e6, seed 0": "ppo_residual_random_kphi5e4_seed0",
    "PPO, random: sinkage spread, k_phi 5e4...2e6, seed 1": "ppo_residual_random_kphi5e4_seed1",
}
"""Bar label -> run folder under ``runs/``."""


def main():
    results = {
        label: json.loads((HERE / "runs" / run / "eval_four_soils.json").read_text()) for label, run in RUNS.items()
    }
    soils = list(next(iter(results.values()))["soils"])
    width = 0.8 / len(results)
    fig, ax = plt.subplots(figsize=(11, 4))
    for i, (label, result) in enumerate(results.items()):
        rates = [100.0 * result["soils"][soil]["success_rate"] for soil in soils]
        ax.bar(np.arange(len(soils)) + (i - (len(results) - 1) / 2) * width, rates, width, label=label)
    ax.axhline(90.0, color="k", lw=0.8, ls="--", label="target 90 %")
    ax.set_xticks(np.arange(len(soils)), soils)
    ax.set_ylabel("episodes walking >= 25 m in 30 s [%]")
    ax.set_title("256 randomised episodes per soil, NVIDIA H100")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(HERE / "four_soils_h100.png", dpi=120)
    print(f"wrote {HERE / 'four_soils_h100.png'}")


if __name__ == "__main__":
    main()

"""Write the default biped (:class:`warpbiped.robot.RobotConfig`) as the packaged UsdPhysics asset.

Usage: ``python tools/make_asset.py [OUT]`` (default ``assets/biped7.usda``). The stage's layout is
described in :mod:`warpbiped.robot.asset`; the output is deterministic.
"""

from __future__ import annotations

import sys
from pathlib import Path

from warpbiped.robot import RobotConfig
from warpbiped.robot.asset import make_stage

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "assets" / "biped7.usda"


def main(argv: list[str]) -> None:
    out = Path(argv[0]) if argv else DEFAULT_OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = make_stage(RobotConfig())  # keep the stage alive while its layer is exported
    out.write_text(stage.GetRootLayer().ExportToString())
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])

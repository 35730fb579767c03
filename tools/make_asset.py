"""Write each robot variant's default biped (:class:`warpbiped.robot.RobotConfig`) as a packaged UsdPhysics asset.

Usage: ``python tools/make_asset.py [OUT_FOLDER]`` (default ``assets/``): writes ``<robot>.usda`` for every robot of
:data:`warpbiped.robot.ROBOTS` (``biped7.usda``, ``biped11.usda``). The stage's layout is described in
:mod:`warpbiped.robot.asset`; the output is deterministic.
"""

from __future__ import annotations

import sys
from pathlib import Path

from warpbiped.robot import ROBOTS, RobotConfig
from warpbiped.robot.asset import make_stage

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "assets"


def main(argv: list[str]) -> None:
    folder = Path(argv[0]) if argv else DEFAULT_OUT
    folder.mkdir(parents=True, exist_ok=True)
    for robot in ROBOTS:
        out = folder / f"{robot}.usda"
        stage = make_stage(RobotConfig(name=robot))  # keep the stage alive while its layer is exported
        out.write_text(stage.GetRootLayer().ExportToString())
        print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])

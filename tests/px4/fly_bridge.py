"""``python -m tests.px4.fly_bridge OUT.json FLY-OPTIONS...``: ``vt-offboard fly`` through the
Bridge API in its own process, writing what the ULog analysis needs as JSON.

The options are exactly ``vt-offboard fly``'s (parsed by its own parser, the same settings →
objects path as the CLI), without ``--log``: the flight log's periodic save runs on the control
loop and stalls it for ~0.1–0.8 s under load, which PX4 then sees as missing setpoints. The JSON
holds the anchor (where and when the route started, in PX4's local frame and clock), the
settings that rebuild the reference, and the bridge's report.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import asdict
from pathlib import Path

from vt_offboard.bridge import Bridge
from vt_offboard.cli import _fly_config, _law_settings, _parser, _trajectory_settings
from vt_offboard.config import build_controller, build_trajectory


def main(argv: list[str]) -> int:
    """Fly; 0 when the flight completed (the JSON is written in every case it can be)."""
    out = Path(argv[0])
    args = _parser().parse_args(["fly", *argv[1:]])
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    cfg = _fly_config(args)
    law = _law_settings(args)
    tsettings = _trajectory_settings(args)
    ctrl = build_controller(**{**law, "g_box": tuple(law["g_box"])})
    bridge = Bridge(cfg, ctrl, build_trajectory(**tsettings))
    try:
        report = bridge.run()
    finally:
        anchor = bridge.law.anchor if bridge.law is not None else None
        out.write_text(
            json.dumps(
                {
                    "anchor": asdict(anchor) if anchor is not None else None,
                    "flight": asdict(cfg.flight),
                    "trajectory": tsettings,
                    "controller": law,
                    "report": bridge.report.as_dict(),
                }
            ),
            encoding="utf-8",
        )
    return 0 if report.outcome == "completed" else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Write ``docs/foxglove/vt-offboard.json``, the Foxglove layout of a flight (issue 21).

Made with ``foxglove.layouts`` (the SDK's own layout model) from the topic names of
:mod:`vt_offboard.viewer.channels`, so the layout and the channels cannot drift apart:
``python docs/foxglove/make_layout.py``. Panels: the 3-D scene (world ENU, following the
vehicle's ``base_link``), the tracking error, V_x and W_x with W's bound 0, ξ with its bound ε,
the thrust and the rates sent, and the state transitions of the supervisor's action and the
autopilot's mode.
"""

from __future__ import annotations

import json
from pathlib import Path

import foxglove.layouts as fl

from vt_offboard.viewer.channels import BODY_FRAME, SCENE_TOPIC, TF_TOPIC, WORLD_FRAME


def _plot(title: str, *series: tuple[str, str]) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=v, label=label, enabled=True, timestamp_method="receiveTime")
                for v, label in series
            ]
        ),
    )


def layout() -> fl.Layout:
    """The layout: the 3-D view on the left, the plots and the transitions on the right."""
    three_d = fl.ThreeDeePanel(
        title="vehicle, path, reference, geofence (world: ENU, z up)",
        config=fl.ThreeDeeConfig(
            follow_tf=BODY_FRAME,
            fixed_frame=WORLD_FRAME,
            topics={SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
        ),
    )
    plots = [
        _plot(
            "tracking error (m)",
            ("/law/error.norm_m", "|p|"),
            ("/law/error.p_m[0]", "p_x (E)"),
            ("/law/error.p_m[1]", "p_y (N)"),
            ("/law/error.p_m[2]", "p_z (up)"),
        ),
        _plot(
            "V_x, W_x (W ≥ 0: V non-increasing)",
            ("/law/lyapunov.V", "V"),
            ("/law/lyapunov.W", "W"),
            ("/law/lyapunov.W_bound", "bound of W (0)"),
        ),
        _plot("ξ < ε", ("/law/lyapunov.xi", "ξ"), ("/law/lyapunov.xi_eps", "ε")),
        _plot(
            "commands sent",
            ("/law/command.thrust_norm", "thrust (0..1)"),
            ("/law/command.rate_cmd_frd_rad_s[0]", "roll rate (rad/s)"),
            ("/law/command.rate_cmd_frd_rad_s[1]", "pitch rate (rad/s)"),
            ("/law/command.rate_cmd_frd_rad_s[2]", "yaw rate (rad/s)"),
        ),
    ]
    transitions = fl.StateTransitionsPanel(
        title="supervisor and mode",
        config=fl.StateTransitionsConfig(
            paths=[
                fl.StateTransitionsSeries(value="/supervisor.action", label="action"),
                fl.StateTransitionsSeries(value="/supervisor.reason", label="reason"),
                fl.StateTransitionsSeries(value="/supervisor.mode", label="mode"),
            ]
        ),
    )
    right = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(content=p) for p in (*plots, transitions)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=three_d),
                fl.SplitItem(proportion=2, content=right),
            ],
        )
    )


if __name__ == "__main__":
    assert (TF_TOPIC, SCENE_TOPIC) == ("/tf", "/scene")  # the 3-D panel subscribes to both
    out = Path(__file__).with_name("vt-offboard.json")
    out.write_text(json.dumps(json.loads(layout().to_json()), indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")

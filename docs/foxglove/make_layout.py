"""Write ``docs/foxglove/vt-offboard.json``, the Foxglove layout of a flight (issue 21).

Made with ``foxglove.layouts`` (the SDK's own layout model) from the topic names of
:mod:`vt_offboard.viewer.channels`, so the layout and the channels cannot drift apart:
``python docs/foxglove/make_layout.py``. Panels: the 3-D scene (world ENU, following the
vehicle's ``base_link``), the tracking error, V_x and W_x with W's bound 0, ξ with its bound ε,
the thrust and the rates sent, and the state transitions of the supervisor's action and the
autopilot's mode.

It also writes ``docs/foxglove/vt-offboard.lichtblick.json``: the same layout in the classic
layout format (``configById`` + a binary mosaic tree, as Foxglove Studio exported layouts), the
one Lichtblick (the open-source fork of Foxglove Studio) and older Foxglove apps import. Lichtblick
rejects the SDK's format ("missing or invalid fields: configById, globalVariables,
playbackConfig"), whose panel types are also renamed (``ThreeDee`` there, ``3D`` here).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

from vt_offboard.viewer.channels import BODY_FRAME, SCENE_TOPIC, TF_TOPIC, WORLD_FRAME


def _plot(title: str, *series: tuple[str, str]) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            legend_display="left",  # a floating legend covers the first seconds of the flight
            paths=[
                fl.PlotSeries(value=v, label=label, enabled=True, timestamp_method="receiveTime")
                for v, label in series
            ],
        ),
    )


def layout() -> fl.Layout:
    """The layout: the 3-D view on the left, the plots and the transitions on the right."""
    three_d = fl.ThreeDeePanel(
        title="vehicle, path, reference, geofence (world: ENU, z up)",
        config=fl.ThreeDeeConfig(
            follow_tf=BODY_FRAME,
            follow_mode="follow-position",  # the camera keeps its heading as the vehicle yaws
            fixed_frame=WORLD_FRAME,
            # the frames' axes without their names, which hid the vehicle
            scene=fl.BaseRendererSceneSettings(
                transforms=fl.BaseRendererTransforms(show_label=False)
            ),
            # the whole route (a few metres) in view, seen from above and behind
            camera_state=fl.ThreeDeeCameraState(
                distance=9.0, perspective=True, phi=55.0, theta_offset=45.0, fovy=45.0
            ),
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
        # the transitions get more height: three rows (action, reason, mode) and their labels
        items=[
            *(fl.SplitItem(proportion=1, content=p) for p in plots),
            fl.SplitItem(proportion=1.5, content=transitions),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=5, content=three_d),
                fl.SplitItem(proportion=4, content=right),
            ],
        )
    )


# The SDK's panel types whose classic (Foxglove Studio, Lichtblick) names differ.
_CLASSIC_PANEL_TYPE = {"ThreeDee": "3D"}


def classic(sdk_layout: dict[str, Any]) -> dict[str, Any]:
    """The SDK's layout dict (``Layout.to_json``) in the classic format Lichtblick imports.

    Panels go to ``configById`` under ids ``TYPE!N`` (the title under the keys both apps read);
    an n-ary split becomes nested binary splits whose ``splitPercentage`` keeps each item's
    proportion of its split.
    """
    config_by_id: dict[str, Any] = {}

    def node(content: dict[str, Any]) -> Any:
        if content["type"] == "panel":
            panel_type = _CLASSIC_PANEL_TYPE.get(content["panelType"], content["panelType"])
            panel_id = f"{panel_type}!{len(config_by_id) + 1}"
            config = dict(content.get("config", {}))
            if "title" in content:
                config["foxglovePanelTitle"] = content["title"]  # Foxglove Studio's key
                config["lichtblickPanelTitle"] = content["title"]  # Lichtblick's key
            config_by_id[panel_id] = config
            return panel_id
        if content["type"] != "split":
            raise ValueError(f"no classic form for layout content of type {content['type']!r}")
        items = content["items"]
        weights = [float(item.get("proportion", 1)) for item in items]
        nodes = [node(item["content"]) for item in items]

        def binary(i: int) -> Any:
            if i == len(nodes) - 1:
                return nodes[i]
            return {
                "direction": content["direction"],
                "first": nodes[i],
                "second": binary(i + 1),
                "splitPercentage": 100.0 * weights[i] / sum(weights[i:]),
            }

        return binary(0)

    tree = node(sdk_layout["content"])
    return {
        "configById": config_by_id,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": tree,
    }


def _write(out: Path, data: dict[str, Any]) -> None:
    out.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out}")


if __name__ == "__main__":
    assert (TF_TOPIC, SCENE_TOPIC) == ("/tf", "/scene")  # the 3-D panel subscribes to both
    sdk = json.loads(layout().to_json())
    here = Path(__file__).parent
    _write(here / "vt-offboard.json", sdk)
    _write(here / "vt-offboard.lichtblick.json", classic(sdk))

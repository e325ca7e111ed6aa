"""The Foxglove layouts in ``docs/foxglove/``: both files are what ``make_layout.py`` writes, and
the classic one (for Lichtblick) holds the same panels in the same places as the SDK's one."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

pytest.importorskip("foxglove.layouts")

DOCS = Path(__file__).resolve().parents[2] / "docs" / "foxglove"


def _make_layout() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_layout", DOCS / "make_layout.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_layouts_are_the_generated_ones() -> None:
    mod = _make_layout()
    sdk = json.loads(mod.layout().to_json())
    assert json.loads((DOCS / "vt-offboard.json").read_text(encoding="utf-8")) == sdk
    committed = json.loads((DOCS / "vt-offboard.lichtblick.json").read_text(encoding="utf-8"))
    assert committed == mod.classic(sdk)


def test_classic_layout_passes_lichtblicks_import_checks() -> None:
    """Lichtblick's ``validateLayoutData`` (suite-base/src/util/layout.ts), transcribed: objects
    ``configById`` and ``globalVariables``, a number ``playbackConfig.speed``, an object
    ``userNodes``, a string or object ``layout``. The SDK's own format fails them."""
    classic = json.loads((DOCS / "vt-offboard.lichtblick.json").read_text(encoding="utf-8"))
    sdk = json.loads((DOCS / "vt-offboard.json").read_text(encoding="utf-8"))

    def accepted(d: dict[str, Any]) -> bool:
        return (
            isinstance(d.get("configById"), dict)
            and isinstance(d.get("globalVariables"), dict)
            and isinstance(d.get("playbackConfig"), dict)
            and isinstance(d["playbackConfig"].get("speed"), (int, float))
            and isinstance(d.get("userNodes", {}), dict)
            and isinstance(d.get("layout", ""), (str, dict))
        )

    assert accepted(classic)
    assert not accepted(sdk)


def _leaves(node: Any, share: float, out: dict[str, float]) -> dict[str, float]:
    """Each mosaic leaf's share of the split direction it was last divided in (hand-walked)."""
    if isinstance(node, str):
        out[node] = share
        return out
    p = node["splitPercentage"] / 100.0
    _leaves(node["first"], share * p, out)
    _leaves(node["second"], share * (1.0 - p), out)
    return out


def test_classic_layout_keeps_panels_configs_and_proportions() -> None:
    classic = json.loads((DOCS / "vt-offboard.lichtblick.json").read_text(encoding="utf-8"))
    tree, configs = classic["layout"], classic["configById"]
    # the row: the 3-D view against the column of plots, 5 : 4
    assert tree["direction"] == "row" and tree["first"] == "3D!1"
    assert tree["splitPercentage"] == pytest.approx(100 * 5 / 9)
    # the column: four plots of weight 1 and the transitions of weight 1.5 (of 5.5)
    column = _leaves(tree["second"], 1.0, {})
    assert [k.split("!")[0] for k in column] == ["Plot"] * 4 + ["StateTransitions"]
    for key, share in column.items():
        assert share == pytest.approx((1.5 if key.startswith("State") else 1.0) / 5.5), key
    # every panel's config went over whole, with its title under both apps' keys
    sdk = json.loads((DOCS / "vt-offboard.json").read_text(encoding="utf-8"))
    right = sdk["content"]["items"][1]["content"]["items"]
    panels = [sdk["content"]["items"][0]["content"], *(item["content"] for item in right)]
    assert len(configs) == len(panels)
    for (key, config), panel in zip(configs.items(), panels, strict=True):
        title = config.pop("foxglovePanelTitle")
        assert config.pop("lichtblickPanelTitle") == title == panel["title"], key
        assert config == panel["config"], key
    assert configs["3D!1"]["topics"] == {"/scene": {"visible": True}}

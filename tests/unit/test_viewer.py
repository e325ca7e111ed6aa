"""The Foxglove view's small parts: the channel table, addresses, the missing extra, the
bounded queue, an MCAP that is not ours (issue 21)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vt_offboard.cli import main
from vt_offboard.errors import ConfigError, UnknownLogFormat
from vt_offboard.flightlog import COLUMNS
from vt_offboard.stop import StopRequest
from vt_offboard.viewer import INSTALL_HINT, MissingExtra, require
from vt_offboard.viewer.channels import JSON_TOPICS, json_schema
from vt_offboard.viewer.live import parse_address


def test_the_json_channels_carry_every_flight_log_column_exactly_once() -> None:
    carried = [c for spec in JSON_TOPICS for f in spec.fields for c in f.columns]
    assert sorted(carried) == sorted(COLUMNS)  # the MCAP reader rebuilds the whole log
    keys = [(spec.topic, f.key) for spec in JSON_TOPICS for f in spec.fields]
    assert len(set(keys)) == len(keys)


@pytest.mark.parametrize(
    ("text", "want"),
    [("8765", ("127.0.0.1", 8765)), ("0.0.0.0:0", ("0.0.0.0", 0)), (":9", ("127.0.0.1", 9)),
     ("[::1]:8765", ("::1", 8765))],
)  # fmt: skip
def test_live_addresses(text: str, want: tuple[str, int]) -> None:
    assert parse_address(text) == want


@pytest.mark.parametrize("text", ["host", "host:port", "1:70000", "-1"])
def test_a_bad_live_address_is_a_configuration_error(text: str) -> None:
    with pytest.raises(ConfigError, match="--live"):
        parse_address(text)


def test_fly_with_a_bad_live_address_exits_2_before_connecting(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # the connection is to nothing: exit 2 shows the address was refused before any link
    rc = main(["fly", "--connect", "udpout:127.0.0.1:9", "--no-log", "--live", "nope"],
              stop=StopRequest())  # fmt: skip
    assert rc == 2
    assert "--live wants [HOST:]PORT" in capsys.readouterr().err


def test_a_missing_extra_names_the_install() -> None:
    with pytest.raises(MissingExtra) as exc:
        require("vt_offboard_no_such_module", "--live")
    assert str(exc.value) == f"--live needs vt_offboard_no_such_module: {INSTALL_HINT}"
    assert isinstance(exc.value, ConfigError)  # exit 2


def test_the_queue_drops_its_oldest_rows_and_never_blocks() -> None:
    pytest.importorskip("foxglove")
    from vt_offboard.viewer.live import LiveView

    # a publisher that wakes only at close: the queue fills as behind a slow viewer
    view = LiveView("127.0.0.1:0", queue_rows=3, poll_s=3600.0)
    try:
        view.start_flight({"autopilot": "px4"})
        rows = [[float(k)] + [0.0] * (len(COLUMNS) - 1) for k in range(5)]
        for row in rows:
            view.offer(row, "")
        assert view.dropped_rows == 2
    finally:
        view.close()  # publishes what is queued: the three newest
    assert view.published_rows == 3 and view.errors == 0


def test_an_mcap_we_did_not_write_is_refused_saying_so(tmp_path: Path) -> None:
    pytest.importorskip("mcap")
    from mcap.writer import Writer

    from vt_offboard.replay.readers import detect_format, read_log

    path = tmp_path / "other.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/x", message_encoding="json", schema_id=sid)
        w.add_message(cid, log_time=1, publish_time=1, data=json.dumps({"a": 1}).encode())
        w.finish()
    assert detect_format(path) == "mcap"
    with pytest.raises(UnknownLogFormat, match="not one vt-offboard wrote"):
        read_log(path)


def test_json_schemas_name_one_type_per_field() -> None:
    """Lichtblick's JSON Schema reader (parseJsonSchema, Foxglove Studio's) takes ``type`` as
    one of boolean, string, number, integer, object, array (an array's items likewise) and
    refuses the whole channel otherwise: ``["number", "null"]`` left /law/error, /law/command and
    /law/lyapunov out of every panel in Lichtblick."""
    scalar = {"boolean", "string", "number", "integer"}
    for spec in JSON_TOPICS:
        schema = json_schema(spec)
        assert schema["type"] == "object", spec.topic
        for key, field in schema["properties"].items():
            kind = field["type"]
            assert kind in scalar | {"array"}, (spec.topic, key, kind)
            if kind == "array":
                assert field["items"]["type"] in scalar, (spec.topic, key)

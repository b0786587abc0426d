"""The shipped Foxglove layout ``docs/foxglove/tv.json``: parses, is the generated one, names only
topics the graph publishes, and has the panels issue 14 asks for."""

from __future__ import annotations

import json
from pathlib import Path

from tv_common import topics
from tv_foxglove import layout as lay
from tv_foxglove.channels import DIAGNOSTICS

ROOT = Path(__file__).resolve().parents[2]
FILE = ROOT / "docs" / "foxglove" / "tv.json"
GRAPH_TOPICS = set(topics.TOPIC_TYPES) | {DIAGNOSTICS}


def _load() -> dict:
    return json.loads(FILE.read_text(encoding="utf-8"))


def test_layout_file_parses_and_is_the_generated_one() -> None:
    data = _load()
    assert data == lay.layout(), "regenerate: python -m tv_foxglove.layout docs/foxglove/tv.json"
    assert FILE.read_text(encoding="utf-8") == lay.dumps(lay.layout())
    assert set(data) >= {"configById", "layout", "globalVariables", "userNodes"}


def test_layout_names_only_topics_the_graph_publishes() -> None:
    used = lay.topics_of(_load())
    assert used <= GRAPH_TOPICS, used - GRAPH_TOPICS
    assert {"/tv/cg_forces", "/tv/vehicle_state", "/tv/wheel_torques", "/tv/w_df_applied",
            DIAGNOSTICS} <= used


def test_layout_tree_and_panels_match() -> None:
    data = _load()
    ids = lay.panel_ids(data["layout"])
    assert sorted(ids) == sorted(data["configById"]) and len(set(ids)) == len(ids)
    kinds = {pid.split("!")[0] for pid in ids}
    assert {"Plot", "RawMessages", "DiagnosticSummary"} <= kinds
    paths = lay.message_paths(data["configById"])
    for want in ("/tv/cg_forces.error[0]", "/tv/cg_forces.error[1]", "/tv/cg_forces.error[2]",
                 "/tv/vehicle_state.sideslip.@degrees", "/tv/vehicle_state.yaw_rate.@degrees",
                 "/tv/cg_forces.desired[2]", "/tv/w_df_applied"):
        assert want in paths, want
    for i in range(4):
        assert f"/tv/wheel_torques.torque[{i}]" in paths
        assert f"/tv/w_df_applied.w_df[{i}]" in paths
    assert data["configById"]["RawMessages!w_df_applied"]["topicPath"] == "/tv/w_df_applied"
    for cfg in data["configById"].values():  # live and recorded alike: the log time
        assert all(p["timestampMethod"] == "receiveTime" for p in cfg.get("paths", []))


def test_message_path_fields_exist_in_the_messages() -> None:
    from tv_bag import schema as sch

    for path in lay.message_paths(_load()["configById"]):
        topic = lay.topic_of(path)
        rest = path[len(topic):].lstrip(".")
        if not rest:
            continue
        field = rest.split(".")[0].split("[")[0]
        text = sch.msg_text(topics.TOPIC_TYPES[topic])
        names = {line.split()[1] for line in text.splitlines()
                 if line.strip() and not line.lstrip().startswith("#") and len(line.split()) > 1}
        assert field in names, f"{path}: no field {field!r} in {topics.TOPIC_TYPES[topic]}"

"""The Foxglove layout shipped as ``docs/foxglove/tv.json`` (generated here, checked by a test).

Format: the layout JSON that Foxglove exports and reads with *Layouts → Import from file…*
(``configById`` — panel id ``Type!name`` → panel config —, ``globalVariables``, ``userNodes``,
``playbackConfig`` and ``layout``, the tree of row/column splits). Panels:

- plots of the C.G. force errors e_x, e_y and e_Mz (``/tv/cg_forces.error``), the sideslip β
  and the yaw rate r (``/tv/vehicle_state``, in degrees), the desired yaw moment Gz*
  (``/tv/cg_forces.desired[2]``), the four commanded wheel torques (``/tv/wheel_torques``) and
  W_df (``/tv/w_df_applied``);
- the raw messages of ``/tv/w_df_applied`` (the applied weights and their source);
- the diagnostics summary and detail of ``/diagnostics``.

No message carries the yaw-rate reference r_d: the command interpreter only publishes
Gz* = I_z (r_d − r) / τ_r, which is proportional to r_d − r, so the layout plots r and Gz*
one above the other.

Every series is plotted against the receive (log) time: live, the bridge sets it to the sim time
of ``/clock`` (the same clock as Foxglove's timeline); in a recording it is the recorder's log
time, the file's timeline. So the one layout serves ``tv launch --foxglove`` and ``run.mcap``.

``python -m tv_foxglove.layout [PATH]`` writes the layout (default: stdout).
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterable
from pathlib import Path

WHEELS = ("FL", "FR", "RL", "RR")
WHEEL_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
_TOPIC = re.compile(r"^(/[A-Za-z0-9_/]*[A-Za-z0-9_])")


def series(path: str, label: str, color: str | None = None) -> dict:
    """One plot series against the receive time."""
    out = {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color is not None:
        out["color"] = color
    return out


def plot(title: str, paths: list[dict], y_label: str = "") -> dict:
    """A time-series Plot panel config."""
    cfg = {
        "foxglovePanelTitle": title,
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }
    if y_label:
        cfg["yAxisLabel"] = y_label
    return cfg


def wheel_series(path: str, label: str) -> list[dict]:
    """``path[0..3]`` as four series FL, FR, RL, RR."""
    return [series(f"{path}[{i}]", f"{label} {w}", WHEEL_COLORS[i]) for i, w in enumerate(WHEELS)]


def column(ids: list[str]) -> str | dict:
    """Panels one above the other, equal heights (a chain of column splits)."""
    if len(ids) == 1:
        return ids[0]
    return {"direction": "column", "first": ids[0], "second": column(ids[1:]),
            "splitPercentage": round(100.0 / len(ids), 3)}


def layout() -> dict:
    """The tv layout (see the module docstring)."""
    cg, state = "/tv/cg_forces", "/tv/vehicle_state"
    panels = {
        "Plot!cg_error_xy": plot("C.G. force errors e_x, e_y [N]", [
            series(f"{cg}.error[0]", "e_x", "#1f77b4"),
            series(f"{cg}.error[1]", "e_y", "#ff7f0e")], "N"),
        "Plot!cg_error_mz": plot("Yaw moment error e_Mz [N m]", [
            series(f"{cg}.error[2]", "e_Mz", "#9467bd")], "N m"),
        "Plot!sideslip": plot("Sideslip β [deg]", [
            series(f"{state}.sideslip.@degrees", "β", "#d62728")], "deg"),
        "Plot!yaw_rate": plot("Yaw rate r [deg/s] (its reference r_d is on no topic: see Gz*)", [
            series(f"{state}.yaw_rate.@degrees", "r", "#2ca02c")], "deg/s"),
        "Plot!desired_gz": plot("Desired yaw moment Gz* = I_z (r_d − r)/τ_r [N m]", [
            series(f"{cg}.desired[2]", "Gz*", "#8c564b")], "N m"),
        "Plot!wheel_torques": plot("Wheel torque commands T_cmd [N m]",
                                   wheel_series("/tv/wheel_torques.torque", "T"), "N m"),
        "Plot!w_df": plot("Control weights W_df (applied) [-]",
                          wheel_series("/tv/w_df_applied.w_df", "W_df"), "-"),
        "RawMessages!w_df_applied": {
            "foxglovePanelTitle": "/tv/w_df_applied",
            "topicPath": "/tv/w_df_applied",
            "diffTopicPath": "",
            "diffMethod": "custom",
            "diffEnabled": False,
            "showFullMessageForDiff": False,
            "expansion": "all",
        },
        "DiagnosticSummary!diagnostics": {
            "minLevel": 0,
            "pinnedIds": [],
            "hardwareIdFilter": "",
            "topicToRender": "/diagnostics",
            "sortByLevel": True,
        },
        "DiagnosticStatusPanel!diagnostics": {
            "topicToRender": "/diagnostics",
            "collapsedSections": [],
            "selectedHardwareId": "tv",
            "selectedName": "tv_controller",
            "splitFraction": 0.5,
        },
    }
    tree = {
        "direction": "row",
        "first": {
            "direction": "row",
            "first": column(["Plot!cg_error_xy", "Plot!cg_error_mz", "Plot!sideslip"]),
            "second": column(["Plot!yaw_rate", "Plot!desired_gz", "Plot!wheel_torques",
                              "Plot!w_df"]),
            "splitPercentage": 50,
        },
        "second": column(["RawMessages!w_df_applied", "DiagnosticSummary!diagnostics",
                          "DiagnosticStatusPanel!diagnostics"]),
        "splitPercentage": 72,
    }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": tree,
    }


def panel_ids(tree: str | dict) -> list[str]:
    """The panel ids in a layout tree, left to right / top to bottom."""
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree["first"]) + panel_ids(tree["second"])


def message_paths(panels: dict) -> list[str]:
    """Every message path or topic the panels read (plot series, raw messages, diagnostics)."""
    out: list[str] = []
    for cfg in panels.values():
        out += [p["value"] for p in cfg.get("paths", [])]
        out += [cfg[k] for k in ("topicPath", "topicToRender") if cfg.get(k)]
    return out


def topic_of(path: str) -> str:
    """The topic of a message path: ``/tv/cg_forces.error[0]`` → ``/tv/cg_forces``."""
    m = _TOPIC.match(path)
    if m is None:
        raise ValueError(f"not a message path: {path!r}")
    return m.group(1)


def topics_of(data: dict) -> set[str]:
    """Every topic a layout reads."""
    return {topic_of(p) for p in message_paths(data["configById"])}


def dumps(data: dict) -> str:
    """The file text: indented JSON, UTF-8 characters kept, trailing newline."""
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def main(argv: Iterable[str] | None = None) -> int:
    """``python -m tv_foxglove.layout [PATH]``: write the layout."""
    args = list(sys.argv[1:] if argv is None else argv)
    text = dumps(layout())
    if args:
        Path(args[0]).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

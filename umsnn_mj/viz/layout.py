"""A Foxglove layout for a run: the 3D scene beside plots of the paper's signals.

:func:`layout` returns the layout as the Foxglove app exports it (and imports it
with *Layouts -> Import from file*, or the embed API's ``opaqueLayout``)::

    {"configById": {"3D!scene": {...}, "Plot!q_c": {...}, ...},   # panel id -> config
     "layout": {"first": "3D!scene", "second": {...}, "direction": "row",
                "splitPercentage": 40},                             # the mosaic tree of ids
     "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0}}

A panel id is ``<panel type>!<suffix>``; the panel types are the app's ``3D`` and
``Plot``. Plot series are message paths (``/state.q[0]``, ``/control.tau``) on the
log's topics (:data:`umsnn_mj.log.schema.TOPICS`); the 3D panel shows the scene
topics of :mod:`umsnn_mj.log.scene` in the ``world`` frame. The panels:

* 3D: the plant and its reference ghost, a grid on the table/floor, the camera
  where the video's oblique/side camera is, the plant's frame axes (unlabelled,
  sized to the plant; the ghost's hidden);
* q_c against q_c,d and q_n against q_n,d (one plot each: the cart's are rad and m);
* the errors q_tilde; the torque tau = tau_c + tau_n and the robust term xi (in tau_c);
* chi against chi_hat (``/nn``); eta (``/adaptation``).

Measured signals are orange, references green (the ghost's colour).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from umsnn_mj.log.scene import REF_PREFIX, REFERENCE_SCENE_TOPIC, SCENE_TOPIC, WORLD_FRAME
from umsnn_mj.plants import get_plant

MEASURED = "#f28c28"  # orange, like link 1 / the cart
REFERENCE = "#40ff59"  # the ghost's green
OTHERS = ("#4e9cf5", "#d94fe0", "#e8d44d")

# The camera as the video's: the arm seen obliquely from -y (video camera "oblique" at
# (0, -5.2, 4.4)), the cart from the side (camera "side" at (0, -1.6, 0.35)). In the
# 3D panel, phi is the polar angle from +z and thetaOffset 0 puts the camera on -y.
_CAMERA = {
    "manipulator": {"distance": 7.5, "phi": 50.0, "targetOffset": [0.0, 1.0, 0.0]},
    "vibro-cart": {"distance": 1.6, "phi": 78.0, "targetOffset": [0.0, 0.0, 0.15]},
}
# Frame axes (0.2 m long at scale 1): full size on the 1.5 m links, 5 cm on the 0.3 m pendulum.
_AXIS_SCALE = {"manipulator": 1.0, "vibro-cart": 0.25}
# The grid: 0.5 m cells on the arm's table (top face at z = -0.06), 5 cm on the cart's floor.
_GRID = {
    "manipulator": {"size": 6, "divisions": 12, "position": [0, 0, -0.0595]},
    "vibro-cart": {"size": 2, "divisions": 40, "position": [0, 0, 0.0005]},
}


def _series(path: str, label: str, color: str) -> dict:
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label, "color": color}


def _plot(title: str, series: list[dict], y_label: str | None = None) -> dict:
    cfg = {
        "foxglovePanelTitle": title,
        "paths": series,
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


def _ghost_frames(plant: str) -> list[str]:
    """The reference ghost's frames (``ref/<body>``) of the plant's default model."""
    model = get_plant(plant).load_model()
    return [REF_PREFIX + model.body(b).name for b in range(1, model.nbody) if int(model.body_weldid[b]) != 0]


def _three_d(plant: str) -> dict:
    cam = _CAMERA[plant]
    grid = _GRID[plant]
    axis = _AXIS_SCALE[plant]
    return {
        "foxglovePanelTitle": f"{plant}: plant and reference (green)",
        "followTf": WORLD_FRAME,
        "followMode": "follow-pose",
        "cameraState": {
            "perspective": True,
            "distance": cam["distance"],
            "phi": cam["phi"],
            "thetaOffset": 0.0,
            "targetOffset": cam["targetOffset"],
            "target": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.01,
            "far": 500,
        },
        # frame axes without labels, sized to the plant (the app's key was axisScale, is
        # axisSize in the SDK's layout schema 0.62: both given); the ghost's frames hidden
        "scene": {"enableStats": False, "transforms": {"showLabel": False, "axisScale": axis, "axisSize": axis}},
        "transforms": {f"frame:{f}": {"visible": False} for f in _ghost_frames(plant)},
        "topics": {SCENE_TOPIC: {"visible": True}, REFERENCE_SCENE_TOPIC: {"visible": True}},
        "layers": {
            "grid": {
                "visible": True,
                "frameLocked": True,
                "label": "Grid",
                "instanceId": "grid",
                "layerId": "foxglove.Grid",
                "frameId": WORLD_FRAME,
                "size": grid["size"],
                "divisions": grid["divisions"],
                "lineWidth": 1,
                "color": "#ffffff30",
                "position": grid["position"],
                "rotation": [0, 0, 0],
                "order": 1,
            },
        },
    }


def _column(ids: list[str]) -> dict | str:
    """A column of panels of equal height (a mosaic tree)."""
    if len(ids) == 1:
        return ids[0]
    return {"first": ids[0], "second": _column(ids[1:]), "direction": "column", "splitPercentage": 100.0 / len(ids)}


def layout(plant: str) -> dict:
    """The layout of ``plant``'s runs as the Foxglove app exports it (a JSON-able dict)."""
    p = get_plant(plant)
    (lc, ln), (uc, un) = p.labels, p.units
    plots = {
        "Plot!q_c": _plot(
            f"{lc} against its reference",
            [_series("/state.q[0]", lc, MEASURED), _series("/reference.q_d[0]", f"{lc}_d", REFERENCE)],
            uc,
        ),
        "Plot!q_n": _plot(
            f"{ln} against its reference",
            [_series("/state.q[1]", ln, MEASURED), _series("/reference.q_d[1]", f"{ln}_d", REFERENCE)],
            un,
        ),
        "Plot!errors": _plot(
            "tracking errors q_tilde = q - q_d",
            [
                _series("/errors.q_tilde[0]", f"{lc} error ({uc})", MEASURED),
                _series("/errors.q_tilde[1]", f"{ln} error ({un})", OTHERS[0]),
            ],
        ),
        "Plot!tau": _plot(
            "torque tau = tau_c + tau_n; xi (eq 40c, inside tau_c)",
            [
                _series("/control.tau", "tau", MEASURED),
                _series("/control.tau_c", "tau_c", OTHERS[0]),
                _series("/control.tau_n", "tau_n", OTHERS[1]),
                _series("/control.xi", "xi", OTHERS[2]),
            ],
            "N m",
        ),
        "Plot!chi": _plot(
            "chi against its NN estimate chi_hat",
            [_series("/nn.chi", "chi", MEASURED), _series("/nn.chi_hat", "chi_hat", REFERENCE)],
        ),
        "Plot!eta": _plot("eta (adaptation)", [_series("/adaptation.eta", "eta", MEASURED)]),
    }
    config = {"3D!scene": _three_d(p.name), **plots}
    ids = list(plots)
    mosaic = {
        "first": "3D!scene",
        "second": {"first": _column(ids[:3]), "second": _column(ids[3:]), "direction": "row", "splitPercentage": 50},
        "direction": "row",
        "splitPercentage": 40,
    }
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": mosaic,
    }


def write_layout(path: str | os.PathLike, plant: str) -> Path:
    """Write :func:`layout` of ``plant`` as JSON to ``path`` (folders made); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(layout(plant), indent=2, allow_nan=False) + "\n"
    tmp = path.with_name(path.name + ".partial")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:  # a full disk, a stop: no half-written file left behind
        tmp.unlink(missing_ok=True)
        raise
    return path


def panel_topics(doc: dict) -> dict[str, set[str]]:
    """panel id -> the topics it names (plot series' topics; the 3D panel's topics)."""
    out: dict[str, set[str]] = {}
    for pid, cfg in doc["configById"].items():
        names = set(cfg.get("topics", {}))
        for s in cfg.get("paths", []):
            names.add(s["value"].split(".", 1)[0])
        out[pid] = names
    return out

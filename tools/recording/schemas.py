"""The JSON schemas of the messages we write: Foxglove's well-known types, by the names Foxglove's
3D and plot panels recognise (docs.foxglove.dev, "Message schemas"), plus our own plain records.

Foxglove picks a panel's renderer by the schema *name*; the schema text documents the fields (JSON
Schema, draft 2020-12).  Only the fields we fill are spelt out; the rest take Foxglove's defaults."""

from __future__ import annotations

import json

from quadpath_interfaces.truth import COLUMNS

_NUMBER = {"type": "number"}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VECTOR3 = {"type": "object", "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER}}
_QUATERNION = {"type": "object", "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER, "w": _NUMBER}}
_COLOR = {"type": "object", "properties": {"r": _NUMBER, "g": _NUMBER, "b": _NUMBER, "a": _NUMBER}}
_POSE = {"type": "object", "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


_LINE = {"type": "object", "properties": {
    "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
    "pose": _POSE, "thickness": _NUMBER, "scale_invariant": {"type": "boolean"},
    "points": _array(_VECTOR3), "color": _COLOR, "colors": _array(_COLOR), "indices": _array({"type": "integer"})}}
_SPHERE = {"type": "object", "properties": {"pose": _POSE, "size": _VECTOR3, "color": _COLOR}}
_CUBE = _SPHERE
_ARROW = {"type": "object", "properties": {
    "pose": _POSE, "shaft_length": _NUMBER, "shaft_diameter": _NUMBER, "head_length": _NUMBER,
    "head_diameter": _NUMBER, "color": _COLOR}}
_ENTITY = {"type": "object", "properties": {
    "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _TIME,
    "frame_locked": {"type": "boolean"}, "metadata": _array({"type": "object"}),
    "arrows": _array(_ARROW), "cubes": _array(_CUBE), "spheres": _array(_SPHERE), "cylinders": _array({}),
    "lines": _array(_LINE), "triangles": _array({}), "texts": _array({}), "models": _array({})}}

FOXGLOVE = {
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}},
    "foxglove.FrameTransform": {"type": "object", "properties": {
        "timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VECTOR3, "rotation": _QUATERNION}},
    "foxglove.SceneUpdate": {"type": "object", "properties": {
        "deletions": _array({"type": "object"}), "entities": _array(_ENTITY)}},
    "foxglove.Vector3": _VECTOR3,
}

#: our plain records: every truth column by its log name (NED/FRD, SI units, quadpath_interfaces.truth)
QUADPATH = {
    "quadpath.Truth": {"type": "object", "properties": {name: _NUMBER for name in COLUMNS}},
    "quadpath.FollowerStatus": {"type": "object", "description": "quadpath/<vehicle>/guidance/status as published, "
                                "plus the virtual target in the scene frame", "properties": {
                                    "t": _NUMBER, "phase": {"type": "string"}, "gamma": _NUMBER,
                                    "distance_m": _NUMBER, "gamma_vtp": _NUMBER, "target": _VECTOR3}},
    "quadpath.AutopilotStatus": {"type": "object", "description": "quadpath/<vehicle>/autopilot/status as published",
                                 "properties": {"t": _NUMBER, "mode": {"type": "string"}, "armed": {"type": "boolean"},
                                                "target": {"type": "object"}}},
    "quadpath.Tracking": {"type": "object", "properties": {
        "distance_m": _NUMBER, "yaw_error_deg": _NUMBER, "speed_mps": _NUMBER, "gamma": _NUMBER}},
    "quadpath.Motors": {"type": "object", "properties": {
        **{f"cmd{i}": _NUMBER for i in range(1, 5)}, **{f"rpm{i}": _NUMBER for i in range(1, 5)}}},
    "quadpath.MavlinkMessage": {"type": "object", "description": "one MAVLink message, pymavlink's to_dict()"},
    "quadpath.MavlinkFrame": {"type": "object", "description": "one raw MAVLink frame", "properties": {
        "msgid": {"type": "integer"}, "name": {"type": "string"}, "from_vehicle": {"type": "boolean"},
        "frame_hex": {"type": "string"}}},
    "quadpath.Path": {"type": "object", "description": "the course flown: its spec (guidance.registry)"},
}

SCHEMAS = {**FOXGLOVE, **QUADPATH}


def schema_text(name: str) -> bytes:
    """The schema's JSON text (what an MCAP schema record and a WebSocket advertisement carry)."""
    return json.dumps({"title": name, **SCHEMAS[name]}).encode()

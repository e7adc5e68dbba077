"""A finished flight's MCAP, written from what it left in its run folder (``tools.flight``): the truth
log (every HIL step), the flight record (the course), the GCS link's .tlog and the API link's (the
autopilot writes it only for a recorded flight), plus the statuses a ``StatusCapture`` kept while it
flew.  Writing afterwards costs the flight nothing."""

from __future__ import annotations

import heapq
import json
import logging
from pathlib import Path

from guidance.registry import build_course
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.truth import TruthLog
from tools.recording import API_TLOG
from tools.recording.mavlink_traffic import tlog_messages
from tools.recording.mcap_file import McapFile
from tools.recording.messages import FlightScene

log = logging.getLogger(__name__)


def run_course(run_dir: Path):
    """The course the guidance flew (None without a flight record, or one it cannot rebuild)."""
    record = run_dir / "guidance.json"
    if not record.exists():
        return None
    try:
        return build_course(FlightRecord.read(record).path_spec)
    except (ValueError, KeyError) as exc:
        log.warning("%s: the course is not drawn: %s", record, exc)
        return None


def record_run(run_dir: str | Path, out: str | Path, guidance_statuses=(), autopilot_statuses=(),
               system_id: int = 1) -> dict:
    """Write ``out`` from ``run_dir``; returns the messages written per topic."""
    run_dir = Path(run_dir)
    truth = TruthLog.read(run_dir / "truth.bin")
    scene = FlightScene(run_course(run_dir), columns=truth.header["columns"],
                        airframe=truth.header.get("airframe") or DEFAULT_AIRFRAME)
    t0 = float(truth.data[0, 0]) if len(truth) else 0.0
    rows = (m for row in truth.data.tolist() for m in scene.truth_messages(row))
    statuses = sorted([m for s in guidance_statuses for m in scene.guidance_status(s)] +
                      [m for s in autopilot_statuses for m in scene.autopilot_status(s)], key=lambda m: m.log_time_ns)
    mavlink = []
    for link, name in (("gcs", "gcs.tlog"), ("api", API_TLOG)):  # the API link's when the flight recorded it
        tlog = run_dir / name
        if tlog.exists():
            mavlink += tlog_messages(tlog, link, system_id)
    mavlink.sort(key=lambda m: m.log_time_ns)
    config = run_dir / "config.json"
    metadata = {"truth_header": json.dumps(truth.header)}
    if config.exists():
        metadata["config"] = config.read_text()
    counts: dict[str, int] = {}
    sink = McapFile(out, metadata)
    try:
        for message in heapq.merge(scene.path_messages(t0), rows, statuses, mavlink, key=lambda m: m.log_time_ns):
            sink.write(message)
            counts[message.topic] = counts.get(message.topic, 0) + 1
    finally:
        sink.close()
    return counts

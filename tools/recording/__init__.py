"""Recording and the live view (issue 13): a flight as Foxglove messages.

``messages`` turns the stack's data (truth rows, the guidance's and the autopilot's status, MAVLink
frames, the course) into Foxglove's well-known JSON messages with simulated-time stamps; two sinks
take them: ``mcap_file`` (an MCAP file, the ``mcap`` library's writer) and ``live_view`` (a Foxglove
WebSocket on 127.0.0.1, the ``foxglove-sdk``).  ``bus_source`` feeds either from a running stack over
zenoh; ``run_folder`` builds a file from what a finished ``fly`` left in its run folder.
"""

LIVE_VIEW_PORT = 8765  # Foxglove's own default for a WebSocket connection
FLIGHT_MCAP = "flight.mcap"  # a run folder's recording
API_TLOG = "api.tlog"  # the API link's telemetry log, written only for a recording

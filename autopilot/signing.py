"""The autopilot's signing key: every MAVLink link enforces it, SETUP_SIGNING changes it (PX4 v1.18).

- One key and one clock for every link (gcs, api, extra endpoints); link ids 0, 1, 2 … in that order.
  The HIL link is PX4's simulator interface, not a telemetry link, and is never signed (as PX4).
- SETUP_SIGNING is applied only if addressed to us (or broadcast), never while armed, and never
  forwarded.  With no key the first one is taken unsigned (trust on first use); once there is a key,
  a change — another key, or the all-zero key and timestamp that disables signing — counts only
  if it was signed with the current key (an unsigned one never reaches here: the link refused it).
- The key is kept in the key file (``--signing-key FILE``, which need not exist yet); at exit the
  clock goes back into it, so the next run never signs with an older timestamp.
- A refused frame is counted per link and told once per link (until the key changes) as a STATUSTEXT.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.signing import (
    DISABLED,
    LinkSigning,
    Rejection,
    SigningClock,
    SigningKey,
    is_signed,
    read_key,
    write_key,
)

log = logging.getLogger(__name__)
M = mavlink


class SigningControl:
    def __init__(self, links: list, key: SigningKey | None, key_file: Path | None,
                 notify: Callable[[int, str], None], armed: Callable[[], bool], for_us: Callable[[object], bool]):
        self.links = links
        self.key_file = key_file
        self.notify = notify
        self.armed = armed
        self.for_us = for_us
        self.key: SigningKey | None = None
        self.clock = SigningClock()
        self._told: set[str] = set()
        for link in links:
            link.endpoint.on_rejected = self._rejection_hook(link)
        self._install(key)

    @property
    def active(self) -> bool:
        return self.key is not None

    def _install(self, key: SigningKey | None) -> None:
        previous = self.key
        self.key = key
        self._told.clear()
        if key is None:
            for link in self.links:
                link.endpoint.use_signing(None)
            return
        self.clock.observe(key.timestamp)
        if previous is not None and previous.secret == key.secret:
            return  # the same secret: keep every stream's replay state
        for link_id, link in enumerate(self.links):
            link.endpoint.use_signing(LinkSigning(key.secret, self.clock, link_id))

    def _rejection_hook(self, link):
        def rejected(why: Rejection, msg_id: int) -> None:
            if link.name in self._told:
                return
            self._told.add(link.name)
            self.notify(M.MAV_SEVERITY_WARNING, f"Signing: {link.name} refused {why.words} msg {msg_id}")
        return rejected

    def handle_setup(self, link, msg) -> None:
        """SETUP_SIGNING received on ``link`` (already checked by the link if signing is on)."""
        if not self.for_us(msg):
            return
        if self.active and not is_signed(msg.get_msgbuf()):  # the links refuse this already: belt and braces
            log.warning("SETUP_SIGNING on %s unsigned while a key is set: ignored", link.name)
            return
        if self.armed():
            self.notify(M.MAV_SEVERITY_WARNING, "Signing: SETUP_SIGNING refused while armed")
            return
        new = SigningKey(bytes(msg.secret_key), msg.initial_timestamp)
        if new.disables:
            if self.active:
                self._install(None)
                self._persist(DISABLED)
                self.notify(M.MAV_SEVERITY_NOTICE, "Signing: disabled")
            return
        was_active = self.active
        self._install(new)
        self._persist(SigningKey(new.secret, self.clock.now()))
        self.notify(M.MAV_SEVERITY_NOTICE, "Signing: key changed" if was_active else "Signing: key set")

    def _persist(self, key: SigningKey) -> None:
        if self.key_file is None:
            log.warning("signing key changed for this run only: no --signing-key FILE to keep it in")
            return
        try:
            write_key(self.key_file, key)
        except OSError as exc:
            log.error("cannot write the signing key to %s: %s", self.key_file, exc)

    def save_timestamp(self) -> None:
        """At exit: the key file's timestamp becomes max(stored, ours)."""
        if self.key is None or self.key_file is None:
            return
        try:
            stored = read_key(self.key_file)
        except (OSError, ValueError):
            stored = None
        timestamp = self.clock.now()
        if stored is not None and stored.secret == self.key.secret:
            timestamp = max(timestamp, stored.timestamp)
        self._persist(SigningKey(self.key.secret, timestamp))

    def rejected(self) -> dict[str, dict[str, int]]:
        """link name -> refused frames by reason, for the run summary."""
        return {link.name: dict(link.endpoint.rx_rejected) for link in self.links}

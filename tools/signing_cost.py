"""What a MAVLink 2 signature costs per streamed message: the codec's signed pack (``Record.pack_signed``,
what ``UdpEndpoint.frame`` uses on a signed link) beside pymavlink's signed pack of the same message
and the codec's unsigned pack, in interleaved rounds, best of each (a busy moment of a shared machine
falls on all three alike).

    python tools/signing_cost.py [--rounds 7]
"""

from __future__ import annotations

import argparse
import sys
import timeit

from quadpath_interfaces.codec import Odometry
from quadpath_interfaces.mavlink import mavlink

CALLS = 2000  # packs per timing
SECRET = bytes(range(32))
TIMESTAMP = 10**12  # any 48-bit value: the cost does not depend on it
ODOMETRY_ARGS = (123456, 1, 8, 1.0, 2.0, -3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                 [0.5] + [0.0] * 20, [0.25] + [0.0] * 20, 0, 0, 0)


def packers() -> dict:
    record = Odometry(*ODOMETRY_ARGS)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = SECRET, True, 1

    def pymavlink_signed():
        mav.signing.timestamp = TIMESTAMP
        record.to_pymavlink().pack(mav)

    return {"pymavlink signed": pymavlink_signed,
            "codec signed": lambda: record.pack_signed(5, 1, 1, 1, TIMESTAMP, SECRET),
            "codec unsigned": lambda: record.pack(5, 1, 1)}


def measure(rounds: int) -> dict[str, float]:
    """µs per ODOMETRY, the best round of each packer."""
    best = {}
    for _ in range(rounds):
        for name, pack in packers().items():
            us = min(timeit.repeat(pack, number=CALLS, repeat=3)) / CALLS * 1e6
            best[name] = min(best.get(name, us), us)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/signing_cost.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)
    best = measure(args.rounds)
    for name, us in best.items():
        print(f"ODOMETRY  {name:<17} {us:6.1f} µs")
    print(f"pymavlink signed / codec signed: {best['pymavlink signed'] / best['codec signed']:.1f}×; "
          f"codec signed / unsigned: {best['codec signed'] / best['codec unsigned']:.2f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())

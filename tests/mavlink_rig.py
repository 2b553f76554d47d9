"""Shared by the MAVLink tests: a pymavlink GCS listening, the bridge sending to it (udpout), and the
fake simulation flying in (a multiple of) real time. No tests here."""

from __future__ import annotations

from fourd_cosim.observer import CommandQueue
from mavlink_bridge import attach
from fourd_cosim.testing.mavlink_fakesim import FakeSim
from fourd_cosim.testing.mavlink_gcs import Gcs


class Rig:
    """GCS listening, bridge udpout to it, fake simulation started; ``close()`` ends all three."""

    def __init__(self, speed: float = 1.0, stop_time: float = 300.0, **options) -> None:
        self.gcs = Gcs.listen()
        self.q = CommandQueue()
        self.bridge = attach(f"udpout:127.0.0.1:{self.gcs.port}", self.q, **options)
        self.sim = FakeSim([self.bridge], self.q, stop_time=stop_time, speed=speed).start()
        assert self.gcs.recv("HEARTBEAT", 5.0) is not None, "no heartbeat from the bridge"

    def close(self) -> None:
        self.sim.stop()
        self.bridge.close()
        self.gcs.close()

"""A real ground-station client, MAVProxy (headless, on a pipe), against the real master and FMUs (default
scenario at 15x real time): `setspeed`, `wp set`, `changealt`, `guided` and `mode` change the 4-D flight as
they claim, each checked on the flown trajectory or the plan the guidance took. Loopback only; every wait
bounded; the MAVProxy process ended by its own pid."""

from __future__ import annotations

import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mavlink_bridge.geo import ned_to_lla
from mavlink_bridge.modes import Mode
from support.mavlink_rig import RealFlight, assert_flies_the_new_times, latest, track

REALTIME = 15.0
STOP_TIME = 330.0  # s: the last check ends near 260 s


class MavProxy:
    """mavproxy.py on a pipe: lines out through a reader thread, commands in through stdin."""

    def __init__(self, port: int, home: Path) -> None:
        exe = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
        env = dict(os.environ, HOME=str(home), MAVLINK20="1")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                exe,
                f"--master=udpout:127.0.0.1:{port}",
                "--no-state",
                "--streamrate=-1",
                "--default-modules=link,wp,param,cmdlong,mode,misc",
                "--source-system=250",
                "--nowait",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            cwd=home,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; last lines: {self.seen[-15:]}")

    def close(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def mavproxy_flight(tmp_path_factory):
    flight = RealFlight(realtime=REALTIME, stop_time=STOP_TIME)
    mp = MavProxy(flight.port, tmp_path_factory.mktemp("mavproxy"))
    try:
        mp.expect("Detected vehicle 1:1", timeout=20.0)
        yield flight, mp
    finally:
        mp.close()
        result = flight.close()
        assert result is not None and result.status == "finished", result


def test_mavproxy_setspeed_retimes_the_plan_at_that_airspeed_and_the_aircraft_flies_it(
    mavproxy_flight,
) -> None:
    flight, mp = mavproxy_flight
    flight.wait_until(20.0)
    mp.send("setspeed 230")  # DO_CHANGE_SPEED, airspeed (param1 = 0)
    mp.expect("DO_CHANGE_SPEED: ACCEPTED")
    rec = latest(flight)
    # legs timed from 230 m/s true airspeed and the guidance's wind estimate (the wind triangle itself is tested
    # in test_mavlink_manoeuvres.py): the aircraft flies 230 m/s through the air
    assert_flies_the_new_times(flight, rec, "aircraft.airspeed")


def test_mavproxy_wp_set_makes_that_item_the_next_waypoint(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    mp.send("wp set 3")  # skip item 2
    deadline = time.monotonic() + 10.0
    while flight.bridge.plan[0].seq != 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    rec = latest(flight)
    last = flight.sc.waypoints[3]
    assert len(rec.waypoints) == 2  # present position, then item 3 (degE7: 1 cm)
    assert rec.waypoints[1][:3] == pytest.approx((last.north, last.east, last.altitude), abs=0.02)
    assert flight.bridge.plan[0].seq == 3


def test_mavproxy_changealt_and_guided_change_the_plan(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    before = latest(flight).revision
    # DO_CHANGE_ALTITUDE, 6200 m above home; MAVProxy also sends ArduPilot's guided altitude item (current 3)
    # until it has seen the command accepted: two re-plans to the same altitude
    mp.send("changealt 6200")
    deadline = time.monotonic() + 10.0
    while latest(flight).revision < before + 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    rec = latest(flight)
    assert rec.revision == before + 2
    assert all(w[2] == flight.sc.origin_alt + 6200.0 for w in rec.waypoints[1:])
    assert [w[3] for w in rec.waypoints[2:]] == [p.time for p in flight.bridge.plan[1:]]  # times kept
    row = flight.recorder.at(flight.now())
    n = row["aircraft.north"] + 30000 * math.cos(track(row) - 0.2)
    e = row["aircraft.east"] + 30000 * math.sin(track(row) - 0.2)
    lat, lon, _ = ned_to_lla(flight.bridge.origin, n, e, 0.0)
    mp.send(f"guided {math.degrees(lat):.7f} {math.degrees(lon):.7f} 5500")  # ArduPilot guided item
    deadline = time.monotonic() + 10.0
    while flight.bridge.mode != Mode.GUIDED and time.monotonic() < deadline:
        time.sleep(0.05)
    rec = latest(flight)
    assert flight.bridge.mode == Mode.GUIDED
    target = [w for w in rec.waypoints if math.hypot(w[0] - n, w[1] - e) < 2.0]
    assert target and target[0][2] == pytest.approx(flight.sc.origin_alt + 5500.0)  # MAVProxy: above home


def test_mavproxy_mode_switches_hold_mission_and_rtl(mavproxy_flight) -> None:
    flight, mp = mavproxy_flight
    for name, mode in (("LOITER", Mode.HOLD), ("AUTO", Mode.MISSION), ("RTL", Mode.RTL)):
        mp.send(f"mode {name}")  # DO_SET_MODE with the ArduPlane number
        mp.expect("DO_SET_MODE: ACCEPTED")
        assert flight.bridge.mode == mode, name
    rec = latest(flight)
    assert any(math.hypot(w[0], w[1]) < 0.5 for w in rec.waypoints)  # RTL: a plan through home

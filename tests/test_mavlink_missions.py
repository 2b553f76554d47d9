"""Mission protocol edges with a pymavlink-scripted GCS and the fake simulation: 4-D uploads become
the guidance plan, lost items are re-requested, bad missions are refused with the plan intact,
mission types stay apart, arrivals are reported."""

from __future__ import annotations

import math
import time

import pytest

from support import mavlink_rig
from mavlink_bridge.geo import GeoOrigin, ned_to_lla
from fourd_cosim.testing.mavlink_gcs import mav


class Rig(mavlink_rig.Rig):
    """The shared rig for a 600 s flight, with mission items built relative to the aircraft."""

    def __init__(self, speed: float = 1.0, **options) -> None:
        super().__init__(speed, stop_time=600.0, **options)
        self.origin = GeoOrigin(self.sim.scenario.origin_lat, self.sim.scenario.origin_lon, 0.0)
        time.sleep(0.2)  # first step boundary: the bridge has read the FMU parameters

    def item(
        self,
        seq: int,
        dn: float,
        de: float,
        alt: float,
        rta: float | None,
        base: int = 1,
        frame: int = mav.MAV_FRAME_GLOBAL_INT,
    ) -> tuple:
        """A waypoint dn/de metres from the aircraft now; 4-D (31000) when rta is given."""
        st = self.sim.state()
        lat, lon, _ = ned_to_lla(self.origin, st["aircraft.north"] + dn, st["aircraft.east"] + de, alt)
        cmd = 31000 if rta is not None else mav.MAV_CMD_NAV_WAYPOINT
        return (
            seq,
            frame,
            cmd,
            rta if rta is not None else 0.0,
            float(base),
            0.0,
            0.0,
            int(round(math.degrees(lat) * 1e7)),
            int(round(math.degrees(lon) * 1e7)),
            alt,
        )


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_initial_mission_is_the_scenario_plan_as_4d_waypoints(rig: Rig) -> None:
    items = rig.gcs.download()
    wps = rig.sim.scenario.waypoints
    assert [it.command for it in items] == [31000] * len(wps)
    assert [it.param1 for it in items] == [w.time for w in wps]
    lat, lon, _ = ned_to_lla(rig.origin, wps[1].north, wps[1].east, wps[1].altitude)
    assert (items[1].x, items[1].y) == (round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7))
    assert items[1].z == pytest.approx(wps[1].altitude)
    cur = rig.gcs.recv("MISSION_CURRENT", 2.0)
    assert (cur.seq, cur.total, cur.mission_state) == (1, 2, mav.MISSION_STATE_ACTIVE)


def test_uploaded_4d_mission_becomes_the_guidance_plan(rig: Rig) -> None:
    items = [
        rig.item(0, 10000, 2000, 5200, 60.0),
        (1, 2, 178, 1.0, 210.0, -1.0, 0.0, 0, 0, 0.0),
        rig.item(2, 20000, 8000, 5400, None),
    ]
    ack, _ = rig.gcs.upload(items)
    assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED
    p = rig.sim.ctl.params
    assert p["n_waypoints"] == 3 and p["plan_revision"] == 1
    st = rig.sim.state()
    t_accept = p["wp_time[1]"]  # waypoint 1 = the aircraft at the re-plan
    assert st["time"] - t_accept < 1.0
    assert p["wp_time[2]"] == pytest.approx(t_accept + 60.0, abs=1e-9)
    leg = math.hypot(p["wp_north[3]"] - p["wp_north[2]"], p["wp_east[3]"] - p["wp_east[2]"])
    assert p["wp_time[3]"] == pytest.approx(
        p["wp_time[2]"] + leg / 210.0, rel=1e-9
    )  # DO_CHANGE_SPEED schedule
    assert (p["wp_altitude[2]"], p["wp_altitude[3]"]) == (5200.0, 5400.0)
    assert st["guidance.plan_revision_active"] == 1 and st["guidance.plan_status"] == 1
    back = rig.gcs.download()
    assert [(it.command, it.x, it.y) for it in back] == [(c[2], c[7], c[8]) for c in items]
    assert rig.gcs.recv("MISSION_CURRENT", 2.0, lambda m: m.total == 3).seq == 0


def test_lost_requests_and_out_of_sequence_items_are_recovered_by_retries(rig: Rig) -> None:
    items = [rig.item(i, 8000.0 * (i + 1), 0.0, 5000.0, 45.0 * (i + 1)) for i in range(4)]
    ack, info = rig.gcs.upload(items, drop=lambda seq, n: seq in (1, 3) and n <= 2)  # ignore 2 requests each
    assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED
    assert info["requests"][1] == 3 and info["requests"][3] == 3 and info["requests"][0] == 1
    assert rig.bridge.missions.stats["item_retries"] == 4
    # an item out of sequence is answered by asking again for the expected one
    rig.gcs.conn.mav.mission_count_send(1, 1, 2, 0)
    assert rig.gcs.recv("MISSION_REQUEST_INT", 1.0).seq == 0
    s = items[1]
    rig.gcs.conn.mav.mission_item_int_send(1, 1, 1, s[1], s[2], 0, 1, *s[3:7], s[7], s[8], s[9], 0)
    assert rig.gcs.recv("MISSION_REQUEST_INT", 1.0).seq == 0


def test_a_gcs_that_stops_sending_items_gets_the_upload_cancelled_and_the_plan_kept(rig: Rig) -> None:
    rig.gcs.conn.mav.mission_count_send(1, 1, 3, 0)
    ack = rig.gcs.recv("MISSION_ACK", 8.0)
    assert ack.type == mav.MAV_MISSION_OPERATION_CANCELLED
    requests = [m for m in rig.gcs.seen if m.get_type() == "MISSION_REQUEST_INT" and m.seq == 0]
    assert len(requests) == 1 + 5  # the first request and 5 retries, then cancel
    assert rig.sim.ctl.params["plan_revision"] == 0


@pytest.mark.parametrize(
    "case,result",
    [
        ("too_fast", mav.MAV_MISSION_INVALID_PARAM1),
        ("past", mav.MAV_MISSION_INVALID_PARAM1),
        ("loiter", mav.MAV_MISSION_UNSUPPORTED),
        ("terrain_frame", mav.MAV_MISSION_UNSUPPORTED_FRAME),
        ("bad_latitude", mav.MAV_MISSION_INVALID_PARAM5_X),
        ("too_high", mav.MAV_MISSION_INVALID_PARAM7),
        ("guidance_refuses", mav.MAV_MISSION_INVALID_PARAM1),
        ("empty", mav.MAV_MISSION_DENIED),
    ],
)
def test_bad_missions_are_refused_with_the_right_result_and_the_plan_intact(
    rig: Rig, case: str, result: int
) -> None:
    before = rig.gcs.download()
    items = {
        "too_fast": [rig.item(0, 30000, 0, 5000, 60.0)],  # 500 m/s
        "past": [rig.item(0, 10000, 0, 5000, -30.0)],
        "loiter": [(0, 6, mav.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, 0, 436000000, 14000000, 500.0)],
        "terrain_frame": [rig.item(0, 10000, 0, 5000, 50.0, frame=mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)],
        "bad_latitude": [(0, 5, 31000, 50.0, 1.0, 0, 0, 950000000, 14000000, 5000.0)],
        "too_high": [rig.item(0, 10000, 0, 25000, 50.0)],
        "guidance_refuses": [rig.item(0, 10000, 0, 5000, 50.0)],  # 200 m/s: passes the pre-screen
        "empty": [],
    }[case]
    if case == "guidance_refuses":
        rig.sim.ctl.params["airspeed_max"] = 150.0  # the FMU's envelope changed behind the bridge's back
    ack, _ = rig.gcs.upload(items)
    assert ack is not None and ack.type == result
    assert rig.sim.ctl.params["plan_revision"] == (1 if case == "guidance_refuses" else 0)
    assert rig.sim.state()["guidance.plan_revision_active"] == 0  # the old plan keeps flying
    after = rig.gcs.download()
    assert [(a.command, a.x, a.param1) for a in after] == [(b.command, b.x, b.param1) for b in before]
    assert any("refused" in t or "not cleared" in t for t in rig.gcs.statustexts())


def test_mission_types_are_kept_apart_and_clear_all_keeps_the_flying_plan(rig: Rig) -> None:
    fence = [
        (
            i,
            5,
            mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            3.0,
            0,
            0,
            0,
            436000000 + 1000000 * (i % 2),
            14000000 + 1000000 * (i // 2),
            0.0,
        )
        for i in range(3)
    ]
    ack, _ = rig.gcs.upload(fence, mission_type=mav.MAV_MISSION_TYPE_FENCE)
    assert ack.type == mav.MAV_MISSION_ACCEPTED and ack.mission_type == mav.MAV_MISSION_TYPE_FENCE
    rally = [(0, 5, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 436000000, 14000000, 500.0)]
    ack, _ = rig.gcs.upload(rally, mission_type=mav.MAV_MISSION_TYPE_RALLY)
    assert ack.type == mav.MAV_MISSION_UNSUPPORTED  # not a rally point
    assert len(rig.gcs.download(mav.MAV_MISSION_TYPE_FENCE)) == 3
    assert rig.gcs.download(mav.MAV_MISSION_TYPE_RALLY) == []
    assert len(rig.gcs.download(mav.MAV_MISSION_TYPE_MISSION)) == 2
    assert rig.sim.ctl.params["plan_revision"] == 0
    rig.gcs.conn.mav.mission_clear_all_send(1, 1, mav.MAV_MISSION_TYPE_ALL)
    assert rig.gcs.recv("MISSION_ACK", 2.0).type == mav.MAV_MISSION_DENIED  # the guidance needs a plan
    assert rig.gcs.download(mav.MAV_MISSION_TYPE_FENCE) == []
    assert len(rig.gcs.download(mav.MAV_MISSION_TYPE_MISSION)) == 2
    rig.gcs.conn.mav.mission_request_int_send(1, 1, 7, 0)
    assert rig.gcs.recv("MISSION_ACK", 2.0).type == mav.MAV_MISSION_INVALID_SEQUENCE


def test_home_item_at_seq_0_is_skipped_and_deprecated_float_items_are_accepted(rig: Rig) -> None:
    it = rig.item(1, 10000, 1000, 5100, 55.0)
    rig.gcs.conn.mav.mission_count_send(1, 1, 2, 0)
    for _ in range(2):
        req = rig.gcs.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST"), 2.0)
        if req.seq == 0:  # MAVProxy/ArduPilot convention: home first, as a float MISSION_ITEM
            rig.gcs.conn.mav.mission_item_send(
                1, 1, 0, mav.MAV_FRAME_GLOBAL, 16, 1, 1, 0, 0, 0, 0, 43.6, 1.4, 0.0
            )
        else:
            rig.gcs.conn.mav.mission_item_send(
                1,
                1,
                1,
                mav.MAV_FRAME_GLOBAL,
                31000,
                0,
                1,
                it[3],
                it[4],
                0,
                0,
                it[7] / 1e7,
                it[8] / 1e7,
                it[9],
            )
    assert rig.gcs.recv("MISSION_ACK", 3.0).type == mav.MAV_MISSION_ACCEPTED
    assert rig.sim.ctl.params["n_waypoints"] == 2  # present position + one waypoint


def test_set_current_replans_to_that_waypoint_and_reports_it(rig: Rig) -> None:
    items = [rig.item(i, 9000.0 * (i + 1), 0.0, 5000.0, 45.0 * (i + 1)) for i in range(3)]
    assert rig.gcs.upload(items)[0].type == mav.MAV_MISSION_ACCEPTED
    ack = rig.gcs.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 2, timeout=4.0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    p = rig.sim.ctl.params
    assert p["n_waypoints"] == 2 and p["plan_revision"] == 2
    assert rig.gcs.recv("MISSION_CURRENT", 2.0, lambda m: m.seq == 2) is not None
    assert rig.gcs.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == mav.MAV_RESULT_DENIED


def test_arrivals_reach_the_gcs_as_mission_item_reached_statustext_and_eta_error() -> None:
    r = Rig(speed=5.0)  # five times real time: the waypoint comes in ~2 s of wall time
    try:
        items = [r.item(0, 1800, 0, 5000, 9.0), r.item(1, 3600, 0, 5000, 18.0)]
        assert r.gcs.upload(items)[0].type == mav.MAV_MISSION_ACCEPTED
        reached = r.gcs.recv("MISSION_ITEM_REACHED", 6.0)
        assert reached is not None and reached.seq == 0
        reached = r.gcs.recv("MISSION_ITEM_REACHED", 6.0)
        assert reached is not None and reached.seq == 1
        texts = [t for t in r.gcs.statustexts() if t.startswith("WP seq")]
        assert len(texts) >= 1 and " 0 m off" in texts[0]  # the fake flies the plan exactly on time
        assert r.gcs.recv("NAMED_VALUE_FLOAT", 2.0, lambda m: m.name == "ETA_ERR") is not None
        assert r.gcs.recv("MISSION_CURRENT", 2.0).mission_state == mav.MISSION_STATE_COMPLETE
    finally:
        r.close()

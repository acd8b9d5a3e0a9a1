"""The fault campaign's speed check (tests/test_faults_vcan.py, speed_rejections) on frames
made here, without a VM: a forged frame E2E let through among the plant's is found at a
SpeedImplausible event and taken out of the frames that keep the link alive, and an event
with no such frame near it (the TCU refusing the plant's own speeds) is reported."""
from types import SimpleNamespace

import test_faults_vcan as T
from dct_tools import e2e

DCT = T.DB.get_message_by_name("DCT_Status")
THIRD = T._choice(DCT.name, "DCT_OddGearEngaged", "Gear3")
FOURTH = T._choice(DCT.name, "DCT_EvenGearEngaged", "Gear4")


def frames(forged_at: int | None) -> list:
    """DCT_Status every 10 ms, 3rd and 4th engaged, the car accelerating; frame
    ``forged_at`` has both shafts at 8000 rpm."""
    out = []
    for k in range(20):
        v = 40.0 + 0.1 * k
        o = v / 3.6 / 0.312 * 60 / 6.2832
        sig = {"DCT_InputSpeed1": 6.247 * o, "DCT_InputSpeed2": 4.441 * o, "DCT_OutputSpeed": o,
               "DCT_VehicleSpeed": v, "DCT_OddGearEngaged": THIRD, "DCT_EvenGearEngaged": FOURTH}
        if k == forged_at:
            sig.update(DCT_InputSpeed1=8000, DCT_InputSpeed2=8000)
        data = e2e.encode_protected(T.DB, DCT.name, sig, k % 15)
        out.append(T.Msg(100.0 + 0.01 * k, DCT.name, data, {}))
    return out


def campaign(event_walls: list[float]):
    return SimpleNamespace(
        tcu_events=[{"event": "SpeedImplausible", "message": DCT.name, "wall": w, "node": "tcu"}
                    for w in event_walls])


def test_a_forged_frame_at_an_event_is_taken_out():
    msgs = frames(forged_at=8)
    acc = [m.t for m in msgs]
    # The TCU wrote the event 3 ms after the frame, and the next frame came first.
    refused, wrong = T.speed_rejections(campaign([msgs[9].t + 0.003]), DCT.name, msgs, acc, 99.0, 101.0)
    assert refused == {msgs[8].t} and wrong == []


def test_an_event_without_an_outlier_is_a_refused_genuine_frame():
    msgs = frames(forged_at=None)
    acc = [m.t for m in msgs]
    refused, wrong = T.speed_rejections(campaign([msgs[8].t + 0.001]), DCT.name, msgs, acc, 99.0, 101.0)
    assert refused == set() and wrong == [round(msgs[8].t + 0.001 - 99.0, 3)]


ENG = T.DB.get_message_by_name("ENG_Status")


def engine_frames(torques: list[float]) -> list:
    """ENG_Status every 10 ms at 2000 rpm with the given torques."""
    return [T.Msg(100.0 + 0.01 * k, ENG.name,
                  e2e.encode_protected(T.DB, ENG.name, {"ENG_Speed": 2000.0, "ENG_Torque": v, "ENG_ThrottleActual": 60},
                                       k % 15), {})
            for k, v in enumerate(torques)]


def test_a_forged_engine_torque_at_an_event_is_taken_out():
    msgs = engine_frames([150.0] * 8 + [400.0] + [150.0] * 8)
    acc = [m.t for m in msgs]
    c = SimpleNamespace(tcu_events=[{"event": "TorqueImplausible", "message": ENG.name, "wall": msgs[9].t + 0.003,
                                     "node": "tcu"}])
    refused, wrong = T.speed_rejections(c, ENG.name, msgs, acc, 99.0, 101.0)
    assert refused == {msgs[8].t} and wrong == []
    # The TCU's rule holds the forged frame and acts on the genuine one after it.
    assert T.torque_holds(msgs, acc) == {msgs[8].t}


def test_a_genuine_torque_after_a_gap_waits_for_the_next_frame():
    # A cut from 150 to -20 Nm while two frames were lost: the first frame after the gap
    # is held (it keeps no link alive), the next confirms it.
    msgs = engine_frames([150.0] * 5 + [-20.0] * 5)
    acc = [m.t for m in msgs if m not in msgs[5:7]]
    assert T.torque_holds(msgs, acc) == {msgs[7].t}
    # The TCU's reach is the DBC's.
    assert T.ENGINE_TORQUE_REACH_NM == 150.0


ACT1 = T.DB.get_message_by_name("ACT1_Status")


def actuator_frames(forged_at: int | None) -> list:
    """ACT1_Status every 10 ms, clutch 1 open at its stop; frame ``forged_at`` says it
    clamps 8000 N there."""
    out = []
    for k in range(20):
        sig = {"ACT1_MotorAngle": 0.0, "ACT1_MotorCurrent": 0.0, "ACT1_MotorSpeed": 0.0, "ACT1_NormalForce": 0.0}
        if k == forged_at:
            sig["ACT1_NormalForce"] = 8000.0
        out.append(T.Msg(100.0 + 0.01 * k, ACT1.name, e2e.encode_protected(T.DB, ACT1.name, sig, k % 15), {}))
    return out


def force_events(walls: list[float]):
    return SimpleNamespace(tcu_events=[{"event": "ForceImplausible", "message": ACT1.name, "wall": w, "node": "tcu"}
                                       for w in walls])


def test_a_clamp_force_at_the_open_stop_is_refused_and_must_be_reported():
    msgs = actuator_frames(forged_at=8)
    acc = [m.t for m in msgs]
    refused, wrong, missed = T.force_rejections(force_events([msgs[8].t + 0.002]), ACT1.name, msgs, acc, 99.0, 101.0)
    assert (refused, wrong, missed) == ({msgs[8].t}, [], [])
    # Without the event the forged frame was acted on: the check says where.
    refused, wrong, missed = T.force_rejections(force_events([]), ACT1.name, msgs, acc, 99.0, 101.0)
    assert (refused, wrong, missed) == (set(), [], [round(msgs[8].t - 99.0, 3)])
    # An event with no such frame before it: the TCU refused a genuine one.
    genuine = actuator_frames(forged_at=None)
    refused, wrong, missed = T.force_rejections(force_events([genuine[5].t + 0.001]), ACT1.name, genuine,
                                                [m.t for m in genuine], 99.0, 101.0)
    assert (refused, wrong, missed) == (set(), [round(genuine[5].t + 0.001 - 99.0, 3)], [])
    # The rule is the DBC's.
    assert (T.FORCE_MIN_N, T.LOWEST_KISS_RAD) == (200.0, 6.0)


def clamp_events(events: list[tuple[float, float]]):
    return SimpleNamespace(tcu_events=[{"event": "ClampUnconfirmed", "message": ACT1.name, "wall": w, "force_n": f,
                                        "node": "tcu"} for w, f in events])


def test_a_clamp_held_for_the_next_frame_is_found_and_must_have_its_frame():
    msgs = actuator_frames(forged_at=8)
    acc = [m.t for m in msgs]
    held, wrong = T.clamp_holds(clamp_events([(msgs[8].t + 0.002, 8000.0)]), ACT1.name, msgs, acc, 99.0, 101.0)
    assert (held, wrong) == ({msgs[8].t}, [])
    # An event whose force no frame before it carried: reported.
    held, wrong = T.clamp_holds(clamp_events([(msgs[8].t + 0.002, 3000.0)]), ACT1.name, msgs, acc, 99.0, 101.0)
    assert (held, wrong) == (set(), [round(msgs[8].t + 0.002 - 99.0, 3)])
    # Outside the window the campaign judges: not judged here.
    held, wrong = T.clamp_holds(clamp_events([(98.0, 8000.0)]), ACT1.name, msgs, acc, 99.0, 101.0)
    assert (held, wrong) == (set(), [])
    assert T.INTERLOCK_N == 50.0


def diag(t: float, n: int, timeouts: int = 0) -> "T.Msg":
    sig = {"TCU_Diag_E2eDropped": n, "TCU_Diag_Malformed": n, "TCU_Diag_Unknown": 10 * n,
           "TCU_Diag_Timeouts": timeouts, "TCU_Diag_DtcStored": 0}
    return T.Msg(t, "TCU_Diag", b"", sig)


def test_the_diag_frames_are_the_senders_longest_sequence_not_the_first_that_fits():
    # The TCU's frames every 100 ms, its counters growing; a flood frame at 0.35 s with
    # larger counters that fit the frame before it.
    genuine = [diag(0.1 * k, k) for k in range(10)]
    impostor = diag(0.35, 500, timeouts=4)
    chain = T.diag_chain("TCU_Diag", sorted(genuine + [impostor], key=lambda m: m.t))
    assert chain == genuine
    # A restarted sender (2 s without a frame) starts its counters again: both runs kept.
    restarted = [diag(3.0 + 0.1 * k, k) for k in range(5)]
    assert T.diag_chain("TCU_Diag", genuine + restarted) == genuine + restarted
    # More timeouts at once than the TCU can count, or too many DTCs: not its frame.
    assert T.diag_chain("TCU_Diag", [diag(0.0, 1), diag(0.1, 2, timeouts=50), diag(0.2, 3)]) == \
        [diag(0.0, 1), diag(0.2, 3)]

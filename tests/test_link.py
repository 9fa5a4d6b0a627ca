"""The space link: sim clock, link model, PUS packets, CFDP class 2, ground/lander endpoints."""
from __future__ import annotations

import random

import cfdppy.handler.dest as dest_mod
import cfdppy.handler.source as source_mod
import pytest
import spacepackets.countdown

from nkauto.cli import main
from nkauto.errors import UserError
from nkauto.link import packets as pk
from nkauto.link.cfdp_transfer import CfdpParams, run_transfer
from nkauto.link.clock import SimClock
from nkauto.link.endpoints import RunBridge, SpaceLink
from nkauto.link.model import LinkConfig, LinkModel

TASK_YAML = "".join(f"- site: S{k}\n  approach: {{x: {k * 0.37:.2f}, y: -1.5}}\n  measure: apxs\n"
                    for k in range(120))  # ~5 kB: several telecommands


def _data(n: int, seed: int = 0) -> bytes:
    return random.Random(seed).randbytes(n)


# -- clock and link model -----------------------------------------------------------------------
def test_clock_runs_events_in_time_order_and_stops_at_t_end():
    clock, seen = SimClock(), []
    clock.schedule(5.0, lambda: seen.append(("b", clock.now_s)))
    clock.schedule(1.0, lambda: seen.append(("a", clock.now_s)))
    ev = clock.schedule(3.0, lambda: seen.append(("x", clock.now_s)))
    ev.cancel()
    clock.schedule(50.0, lambda: seen.append(("late", clock.now_s)))
    clock.run_until(t_end_s=10.0)
    assert seen == [("a", 1.0), ("b", 5.0)] and clock.now_s == 10.0


def test_link_serialises_delays_and_blacks_out_frames():
    clock = SimClock()
    link = LinkModel(clock, LinkConfig(delay_s=100.0, rate_bps=800.0, blackouts=((2.5, 3.5),)))
    got = []
    link.deliver = lambda f: got.append((clock.now_s, f))
    for k in range(5):
        link.send(bytes([k]) * 100)  # 1 s each at 800 bit/s
    clock.run_until()
    # frames leave during [0,1] [1,2] [2,3] [3,4] [4,5]; the 3rd and 4th overlap the blackout
    assert [(round(t, 6), f[0]) for t, f in got] == [(101.0, 0), (102.0, 1), (105.0, 4)]
    assert link.stats.frames_blacked_out == 2 and link.stats.bytes_delivered == 300


def test_link_holds_its_queue_outside_contact_windows():
    clock = SimClock()
    link = LinkModel(clock, LinkConfig(delay_s=10.0, rate_bps=800.0, contacts=((0.0, 1.5), (20.0, 30.0))))
    got = []
    link.deliver = lambda f: got.append(clock.now_s)
    link.send(b"a" * 100)
    link.send(b"b" * 100)  # does not fit in the rest of the first pass: waits for the second
    clock.run_until()
    assert got == pytest.approx([11.0, 31.0])


def test_link_config_rejects_bad_values():
    with pytest.raises(UserError, match="delay"):
        LinkConfig(delay_s=1500.0)
    with pytest.raises(UserError, match="loss"):
        LinkConfig(loss=1.0)
    with pytest.raises(UserError, match="window"):
        LinkConfig(blackouts=((5.0, 2.0),))


# -- packets -------------------------------------------------------------------------------------
def test_compound_task_telecommands_round_trip_and_reject_a_corrupted_packet():
    task = pk.CompoundTask("excursion_A", TASK_YAML)
    tcs = pk.compound_task_tcs(task, 42, pk.SeqCounter())
    assert len(tcs) >= 5 and all(len(f) <= pk.MAX_PACKET_LEN for f in tcs)
    flags = [pk.parse_tc(f).sp_header.seq_flags for f in tcs]
    assert flags[0] == 1 and flags[-1] == 2 and set(flags[1:-1]) == {0}  # first / continuation / last
    bad = bytearray(tcs[2])
    bad[40] ^= 0x10
    with pytest.raises(pk.PacketRejected, match="CRC"):
        pk.parse_tc(bytes(bad))
    r = pk.Reassembler()
    out = None
    for f in reversed(tcs):  # any order
        tc = pk.parse_tc(f)
        out = r.feed(tc.service, tc.message_subtype, tc.app_data) or out
    assert out[0] == 42 and pk.CompoundTask.decode(out[1]) == task


def test_reassembly_checks_the_whole_message_crc():
    parts = pk.split_message(7, b"x" * 3000, 1000)
    tampered = parts[1][:pk.SEG_HEADER.size] + b"y" * 1000
    r = pk.Reassembler()
    r.feed(130, 1, parts[0])
    r.feed(130, 1, tampered)
    with pytest.raises(pk.PacketRejected, match="CRC-32"):
        r.feed(130, 1, parts[2])


def test_tm_timestamp_carries_sim_time():
    tm = pk.parse_tm(pk.build_tms(3, 25, 1, b"{}", pk.SeqCounter(), 86400.0 * 2 + 12.345)[0])
    assert pk.cds_to_s(tm.timestamp) == pytest.approx(2 * 86400 + 12.345)


# -- CFDP class 2 --------------------------------------------------------------------------------
def test_cfdp_lossless_transfer_matches_the_link_ideal_exactly():
    r = run_transfer(_data(50_000), delay_s=600.0, rate_bps=8000.0, loss=0.0, seed=0)
    assert r.ok and r.byte_identical
    assert r.source["fd_pdus_retx"] == 0 and r.dest["naks_sent"] == 0
    # the file is complete when the EOF (last first-pass frame) arrives: serialisation + delay
    assert r.arrival_s == pytest.approx(r.ideal_overhead_s, abs=1e-6)
    assert 1.0 < r.ratio_raw < 1.03
    assert source_mod.Countdown is spacepackets.countdown.Countdown  # sim timers were unbound
    assert dest_mod.Countdown is spacepackets.countdown.Countdown


def test_cfdp_lossy_delayed_transfer_arrives_byte_identical():
    r = run_transfer(_data(50_000, 1), delay_s=300.0, rate_bps=8000.0, loss=0.1, seed=4)
    assert r.ok and r.byte_identical and not r.faults
    lost = r.downlink["frames_lost"]
    assert lost > 0 and r.source["fd_pdus_retx"] > 0 and r.dest["naks_sent"] > 0
    # never faster than the ideal; a lost segment needs data down, a NAK up and a resend down
    assert r.arrival_s >= r.ideal_raw_s and r.arrival_s >= 3 * 300.0


def test_cfdp_blackout_delays_delivery_past_its_end():
    base = run_transfer(_data(30_000, 2), delay_s=200.0, rate_bps=8000.0, seed=0)
    blackout = (5.0, 25.0)  # the middle of the first pass
    r = run_transfer(_data(30_000, 2), delay_s=200.0, rate_bps=8000.0, seed=0, blackouts=[blackout])
    assert r.byte_identical and r.downlink["frames_blacked_out"] >= 20
    assert r.arrival_s > blackout[1] + 2 * 200.0 and r.arrival_s > base.arrival_s + 400.0


def test_cfdp_lost_eof_is_resent_on_the_simulated_ack_timer():
    base = run_transfer(_data(20_000, 3), delay_s=100.0, rate_bps=8000.0, seed=0)
    t_eof = base.first_pass_frame_bytes * 8 / 8000.0  # the EOF frame ends here
    r = run_transfer(_data(20_000, 3), delay_s=100.0, rate_bps=8000.0, seed=0,
                     blackouts=[(t_eof - 0.01, t_eof + 1.0)], params=CfdpParams(ack_timer_s=500.0))
    assert r.byte_identical and r.source["eof_pdus"] == 2
    # the second EOF left when the 500 s ACK timer (sim time) ran out after the first one
    assert r.arrival_s == pytest.approx(t_eof + 500.0 + 100.0, abs=1.0)


def test_cfdp_recovers_a_lost_metadata_pdu():
    # both copies of the Metadata PDU and the first file-data PDU leave during the blackout
    r = run_transfer(_data(30_000, 4), delay_s=100.0, rate_bps=8000.0, seed=0, blackouts=[(0.0, 0.2)])
    assert r.ok and r.byte_identical and r.dest["late_metadata_resumed"] == 1
    assert r.source["metadata_pdus"] >= 2 and r.source["fd_pdus_retx"] >= 29  # Metadata + whole file again


# -- endpoints ------------------------------------------------------------------------------------
def test_compound_task_uplink_is_decoded_and_verified_by_the_lander():
    with SpaceLink(LinkConfig(delay_s=60.0), LinkConfig(delay_s=60.0), seed=0) as link:
        got = []
        link.lander.on_compound_task(lambda task: got.append((link.clock.now_s, task)))
        rec = link.ground.uplink_compound_task("excursion_A", TASK_YAML)
        link.clock.run_until(until=lambda: rec.status == "completed")
        assert got and got[0][1] == pk.CompoundTask("excursion_A", TASK_YAML) and got[0][0] >= 60.0
        assert rec.completed_s >= 120.0 and rec.accepted_s is not None and rec.tries == 1


def test_lander_rejects_a_corrupted_telecommand_and_a_bad_task():
    with SpaceLink(LinkConfig(delay_s=10.0), LinkConfig(delay_s=10.0), seed=0) as link:
        got = []
        link.lander.on_compound_task(got.append)
        # built with the ground's own sequence counter, as the ground would (request ids stay unique)
        tcs = pk.compound_task_tcs(pk.CompoundTask("t", "a: 1\n"), 900, link.ground.seq)
        bad = bytearray(tcs[0])
        bad[-5] ^= 0xFF
        link.lander._on_frame(bytes(bad))
        assert link.lander.stats["rejected"] == 1 and not got
        link.lander._on_frame(tcs[0])
        assert got == [pk.CompoundTask("t", "a: 1\n")]

        def refuse(task):
            raise ValueError("site Z is outside the terrain model")

        link.lander.on_compound_task(refuse)
        rec = link.ground.uplink_compound_task("bad", "sites: [Z]\n")
        link.clock.run_until(until=lambda: rec.status in ("completed", "failed"))
        assert rec.status == "failed" and "outside the terrain model" in rec.reason


def test_compound_task_gets_through_a_lossy_uplink_by_retrying():
    with SpaceLink(LinkConfig(delay_s=300.0, loss=0.3), LinkConfig(delay_s=300.0, loss=0.3), seed=1) as link:
        got = []
        link.lander.on_compound_task(got.append)
        rec = link.ground.uplink_compound_task("excursion_A", TASK_YAML)
        link.clock.run_until(t_end_s=20000.0, until=lambda: rec.status == "completed")
        assert rec.status == "completed" and rec.tries > 1
        assert len(got) == 1  # a repeat is recognised, not executed twice


def test_operator_request_is_answered_after_a_round_trip():
    delay = 900.0
    with SpaceLink(LinkConfig(delay_s=delay), LinkConfig(delay_s=delay), seed=0) as link:
        asked = []

        def operator(req):
            asked.append(link.clock.now_s)
            return {"strategy": "retreat_and_retry" if req["event"] == "stuck" else "continue"}

        link.ground.on_operator_request(operator)
        answers = []
        link.clock.schedule(100.0, lambda: link.lander.ask_operator(
            {"event": "stuck", "site": "B"}, lambda a, t: answers.append((a, t))))
        link.clock.run_until(until=lambda: bool(answers))
        assert answers[0][0] == {"strategy": "retreat_and_retry"}
        assert answers[0][1] - 100.0 >= 2 * delay and asked[0] >= 100.0 + delay
        ex = next(iter(link.lander.exchanges.values()))
        assert ex.answered_s - ex.asked_s >= 2 * delay


def test_lander_runs_autonomously_while_telemetry_and_a_file_go_down():
    with SpaceLink(LinkConfig(delay_s=120.0), LinkConfig(delay_s=120.0, loss=0.05), seed=2) as link:
        ticks, tm, files = [], [], []
        link.ground.on_telemetry(lambda v, t: tm.append((link.clock.now_s, t, v)))
        link.ground.on_file(lambda p, r: files.append(p.read_bytes()))

        def step(now):
            ticks.append(now)
            if len(ticks) % 10 == 0:
                link.lander.send_telemetry({"tick": len(ticks), "battery_v": 27.5})
            return len(ticks) < 50

        link.lander.run_autonomously(step, dt_s=5.0)
        img = link.lander.root / "img.bin"
        img.write_bytes(_data(20_000, 5))
        link.lander.send_file(img)
        link.clock.run_until(t_end_s=20000.0, until=lambda: bool(files) and len(ticks) >= 50)
        assert ticks[:3] == [0.0, 5.0, 10.0] and len(ticks) == 50
        assert files == [_data(20_000, 5)]
        assert tm and all(arrived - made >= 120.0 for arrived, made, _ in tm)


def test_operator_request_is_repeated_over_a_lossy_link_and_answered_once():
    with SpaceLink(LinkConfig(delay_s=100.0, loss=0.5), LinkConfig(delay_s=100.0, loss=0.5), seed=3) as link:
        calls = []
        link.ground.on_operator_request(lambda req: calls.append(req) or {"go": True})
        rid = link.lander.ask_operator({"event": "stuck"})
        ex = link.lander.exchanges[rid]
        link.clock.run_until(t_end_s=5000.0, until=lambda: ex.answer is not None)
        assert ex.answer == {"go": True} and ex.tries > 1 and len(calls) == 1


def test_two_files_queued_on_the_lander_both_arrive_intact():
    with SpaceLink(LinkConfig(delay_s=200.0, loss=0.1), LinkConfig(delay_s=200.0, loss=0.1), seed=1) as link:
        got = []
        link.ground.on_file(lambda p, r: got.append((p.name, p.read_bytes())))
        for name, seed in (("a.bin", 1), ("b.bin", 2)):
            (link.lander.root / name).write_bytes(_data(20_000, seed))
            link.lander.send_file(link.lander.root / name)
        link.clock.run_until(t_end_s=50000.0, until=lambda: len(got) == 2)
        assert got == [("a.bin", _data(20_000, 1)), ("b.bin", _data(20_000, 2))]


def test_run_bridge_carries_an_operator_request_while_a_run_ticks():
    with SpaceLink(LinkConfig(delay_s=300.0), LinkConfig(delay_s=300.0), seed=0) as link:
        bridge = RunBridge(link, lambda req: {"action": "resume", "for": req["hypothesis"]})

        class Ctx:  # what a run's tick hook sees
            t_s = 0.0

        ctx, ex = Ctx(), None
        while ctx.t_s < 2000.0 and (ex is None or ex.answer is None):
            if ctx.t_s >= 50.0 and ex is None:
                ex = bridge.ask({"hypothesis": "ptu_offset"})
            ctx.t_s += 0.5
            bridge.tick_hook(ctx)
        assert ex.answer == {"action": "resume", "for": "ptu_offset"}
        assert 600.0 <= ex.answered_s - ex.asked_s <= 601.0 and ctx.t_s - ex.answered_s <= 0.5


# -- CLI ----------------------------------------------------------------------------------------
def test_bench_link_cli_prints_the_table(capsys):
    code = main(["bench", "link", "--seed", "1", "--size-mb", "0.02", "--delay-s", "60", "--loss", "0.1"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "byte-identical       yes" in out and "ideal, raw size" in out and "ratio" in out
    assert "[bench link]" in err


def test_bench_link_cli_rejects_a_delay_beyond_20_minutes(capsys):
    code = main(["bench", "link", "--delay-s", "5000", "--size-mb", "0.01"])
    _, err = capsys.readouterr()
    assert code == 2 and "delay" in err and "Traceback" not in err


def test_the_cfdp_py_internals_the_link_works_round_are_there(tmp_path):
    """nkauto.link patches cfdp-py 0.7 in five places (docs/link.md; pyproject pins 0.7.x): this
    fails first, with the place named, if a cfdp-py release moves one of them."""
    from importlib.metadata import version

    from cfdppy.handler.dest import LostSegmentTracker
    from cfdppy.handler.dest import TransactionStep as DestStep

    from nkauto.link.cfdp_transfer import CfdpDest

    assert version("cfdp-py").startswith("0.7."), version("cfdp-py")
    # the timers built inside the handlers: bound to simulated time by sim_timers()
    assert source_mod.Countdown is spacepackets.countdown.Countdown
    assert dest_mod.Countdown is spacepackets.countdown.Countdown
    # the lost-segment tracker shared by every transaction (a dataclass default)
    assert isinstance(dest_mod._AckedModeParams().lost_seg_tracker, LostSegmentTracker)
    # what CfdpDest reads and sets on a handler
    dest = CfdpDest(SimClock(), tmp_path, 200.0, lambda raw: None)
    assert hasattr(dest.handler._params, "fp") and hasattr(dest.handler._params.fp, "crc32")
    assert hasattr(dest.handler._params, "acked_params")
    assert hasattr(dest.handler._params.acked_params, "lost_seg_tracker")
    assert hasattr(dest.handler.states, "step") and DestStep.WAITING_FOR_MISSING_DATA is not None

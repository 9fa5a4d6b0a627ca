"""``nkauto bench link``: CFDP class 2 file downlink over the simulated link against the link's
ideal time (size / rate + delay), optionally over several seeds and a sweep of the NAK timer."""
from __future__ import annotations

import json
import math
import random
import statistics
import sys
from pathlib import Path
from typing import Any

from nkauto.errors import UserError
from nkauto.link.options import check_link_args, format_sim_s, link_params, run_one


def _sweep_values(text: str) -> list[float | None]:
    out: list[float | None] = []
    for part in text.split(","):
        part = part.strip()
        if part == "auto":
            out.append(None)
            continue
        try:
            v = float(part)
        except ValueError:
            raise UserError(f"--nak-sweep: expected seconds or 'auto', comma-separated, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"--nak-sweep: timers must be positive, got {v}")
        out.append(v)
    return out


def _nak_sweep(args: Any, datas: list[tuple[int, bytes]]) -> None:
    """Median over the seeds for each NAK timer: time ratio against traffic spent."""
    from dataclasses import replace

    base = link_params(args)
    print()
    print(f"NAK timer sweep (median over {len(datas)} seed(s); ACK timer as above)")
    print(f"{'NAK timer s':>11} {'ratio':>6} {'min':>5} {'max':>5} {'FD retx':>8} {'retx/first':>10} "
          f"{'identical':>9}")
    for v in _sweep_values(args.nak_sweep):
        params = replace(base, nak_timer_s=v)
        res = []
        for seed, data in datas:
            print(f"[bench link] NAK timer {v or 'auto'}: seed {seed} ...", file=sys.stderr, flush=True)
            res.append(run_one(data, args, seed, params)[0])
        ratios = [r.ratio_raw for r in res]
        retx = [r.source["fd_pdus_retx"] for r in res]
        first = max(1, res[0].source["fd_pdus_first"])
        shown = params.timers(2 * args.delay_s)[0]
        print(f"{shown:>11.0f} {statistics.median(ratios):>6.2f} {min(ratios):>5.2f} {max(ratios):>5.2f} "
              f"{statistics.median(retx):>8.0f} {statistics.median(retx) / first:>10.2f} "
              f"{sum(r.byte_identical for r in res):>5}/{len(res)}")


def cmd_bench_link(args: Any) -> int:
    from nkauto.link.cfdp_transfer import CfdpParams

    if not (args.size_mb > 0 and math.isfinite(args.size_mb)):
        raise UserError(f"--size-mb: must be positive, got {args.size_mb}")
    if args.seeds < 1:
        raise UserError(f"--seeds: must be >= 1, got {args.seeds}")
    check_link_args(args)
    if args.nak_sweep:
        _sweep_values(args.nak_sweep)
    size = int(round(args.size_mb * 1e6))
    rows, datas = [], []
    for k in range(args.seeds):
        seed = args.seed + k
        data = random.Random(f"image:{seed}").randbytes(size)  # incompressible, like a compressed image
        datas.append((seed, data))
        print(f"[bench link] seed {seed}: {size} B over {args.delay_s:.0f} s, {args.rate_bps:.0f} bit/s, "
              f"loss {args.loss:.0%} ...", file=sys.stderr, flush=True)
        res, wall = run_one(data, args, seed)
        rows.append((seed, res, wall))
        print(f"[bench link] seed {seed}: arrived at {format_sim_s(res.arrival_s)} (ratio {res.ratio_raw:.2f}), "
              f"wall {wall:.2f} s", file=sys.stderr, flush=True)
    nak_s, ack_s = (args.nak_timer_s, args.ack_timer_s)
    auto_nak, auto_ack = CfdpParams(nak_timer_s=nak_s, ack_timer_s=ack_s).timers(2 * args.delay_s)
    rtt = 2 * args.delay_s
    seed0, r0, wall0 = rows[0]
    print(f"CFDP class 2 (cfdp-py) over the simulated space link, seed {seed0}")
    print(f"  file size            {r0.size:,} B ({r0.size / 1e6:.2f} MB, random bytes)")
    print(f"  one-way delay        {args.delay_s:.0f} s (round trip {rtt:.0f} s)")
    print(f"  rate                 {args.rate_bps:.0f} bit/s each way")
    blackouts = f", blackouts {args.blackout}" if args.blackout else ""
    print(f"  frame loss           {args.loss:.1%} each way{blackouts}")
    print(f"  NAK / ACK timers     {auto_nak:.0f} s / {auto_ack:.0f} s")
    print(f"  transfer time (sim)  {format_sim_s(r0.arrival_s)}  (file complete + CRC-32 verified at the ground)")
    print(f"  lander got Finished  {format_sim_s(r0.source_done_s)}")
    print(f"  ideal, raw size      {r0.ideal_raw_s:.0f} s = size*8/rate + delay  -> ratio {r0.ratio_raw:.2f}")
    print(f"  ideal, with overhead {r0.ideal_overhead_s:.0f} s ({r0.first_pass_frame_bytes:,} B first pass: "
          f"Metadata x{r0.source['first_pass_frames'] - r0.source['fd_pdus_first'] - 1} + FD + EOF PDUs, "
          f"CFDP + space-packet headers)  -> ratio {r0.ratio_overhead:.2f}")
    print(f"  one-NAK-round bound  {r0.ideal_raw_s + rtt:.0f} s = ideal + round trip (any loss needs >= 1 more)")
    s, d = r0.source, r0.dest
    print(f"  PDUs sent by lander  {s['pdus_sent']} (file data {s['fd_pdus_first']} first pass + "
          f"{s['fd_pdus_retx']} retransmitted, Metadata {s['metadata_pdus']}, EOF {s['eof_pdus']})")
    print(f"  frames lost          downlink {r0.downlink['frames_lost'] + r0.downlink['frames_blacked_out']} of "
          f"{r0.downlink['frames_sent']}, uplink {r0.uplink['frames_lost'] + r0.uplink['frames_blacked_out']} of "
          f"{r0.uplink['frames_sent']}")
    print(f"  NAKs                 {d['naks_sent']} NAK PDUs: {d['nak_issues_immediate']} immediate (gap seen), "
          f"{d['nak_rounds_deferred']} deferred rounds (after EOF); {s['naks_received']} reached the lander")
    print(f"  byte-identical       {'yes' if r0.byte_identical else 'NO'} (sha256)")
    print(f"  faults               {', '.join(f'{w}:{c}' for _, w, c in r0.faults) or 'none'}")
    print(f"  wall time            {wall0:.2f} s ({r0.events_run} events)")
    if len(rows) > 1:
        print()
        print(f"{'seed':>5} {'sim s':>8} {'ratio':>6} {'ratio+oh':>8} {'FD retx':>8} {'NAK rnds':>8} "
              f"{'identical':>9} {'wall s':>7}")
        for seed, r, wall in rows:
            print(f"{seed:>5} {(r.arrival_s or math.nan):>8.0f} {r.ratio_raw:>6.2f} {r.ratio_overhead:>8.2f} "
                  f"{r.source['fd_pdus_retx']:>8} {r.dest['nak_rounds_deferred']:>8} "
                  f"{'yes' if r.byte_identical else 'NO':>9} {wall:>7.2f}")
        ratios = [r.ratio_raw for _, r, _ in rows]
        print(f"median ratio {statistics.median(ratios):.2f} (min {min(ratios):.2f}, max {max(ratios):.2f}); "
              f"byte-identical {sum(r.byte_identical for _, r, _ in rows)}/{len(rows)}")
    if args.nak_sweep:
        _nak_sweep(args, datas)
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(json.dumps([{"seed": sd, "wall_s": w, "ratio_raw": r.ratio_raw,
                                    "ratio_overhead": r.ratio_overhead, **{k: v for k, v in r.__dict__.items()}}
                                   for sd, r, w in rows], indent=2, default=str))
        tmp.replace(out)
    return 0 if all(r.byte_identical for _, r, _ in rows) else 1

"""Sweep benchmark: loop of single runs vs vmapped batch vs batch sharded over two host
devices, and what early exit saves. Embedded porous sample (≈ 2000 DE, 6090 bonds),
heterogeneous protocol, members differing in beam strength (so they break at different
times). Reports wall time, ns per member-step, CPU utilisation (CPU time / wall), and
lane-steps with and without early exit. Never used as a test.

    python bench/sweep.py [--rate 1e6] [--members 4] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def _measure(mode: str, rate: float, members: int) -> dict:
    import jax

    from jaxdem import defaults, io
    from jaxdem.engine.state import BeamParams
    from jaxdem.tensile import batch, run as tensile
    s = io.read_sample(defaults.sample_path("porous"))
    strengths = [2e9 + 4e9 * k / max(members - 1, 1) for k in range(members)]
    kw = dict(strain_rate=rate, protocol="heterogeneous")
    ms = [batch.prepare(s, beam=BeamParams(strength=x), **kw) for x in strengths]  # VH cached
    batch.run(ms[:1], shard=False, stop="vanished")  # warm the compile caches of size 1
    t0, c0 = time.perf_counter(), time.process_time()
    if mode == "loop":
        res = [tensile.tensile_test(s, beam=BeamParams(strength=x), **kw) for x in strengths]
        steps = sum(r.scalars["n_steps"] for r in res)
        lane = steps
        run = sum(r.scalars["step_time_s"] * r.scalars["n_steps"] for r in res)
        compile_s = sum(r.scalars["compile_time_s"] for r in res)
    else:
        res, st = batch.run(ms, shard=(mode == "sharded"), early_exit=(mode != "batch-no-exit"),
                            stop="broken")
        steps, lane, run, compile_s = st.member_steps, st.lane_steps, st.run_time_s, st.compile_time_s
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return dict(mode=mode, devices=jax.device_count(), members=members, rate=rate,
                wall_s=wall, run_s=run, compile_s=compile_s, member_steps=int(steps),
                lane_steps=int(lane), ns_per_member_bond_step=1e9 * run / steps / s.n_bonds,
                cpu_util=cpu / wall, uts=[r.scalars["uts"] for r in res])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1e6)
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mode", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.mode:
        print(json.dumps(_measure(args.mode, args.rate, args.members)))
        return 0
    rows = []
    for mode in ("loop", "batch", "batch-no-exit", "sharded"):
        env = dict(os.environ)
        if mode == "sharded":
            env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
        out = subprocess.run([sys.executable, __file__, "--mode", mode, "--rate", str(args.rate),
                              "--members", str(args.members)], env=env, capture_output=True, text=True)
        if out.returncode:
            raise SystemExit(out.stderr[-2000:])
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print("| mode | devices | wall [s] | run [s] | compile [s] | member-steps | lane-steps | ns/bond-step | cpu util |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['mode']} | {r['devices']} | {r['wall_s']:.1f} | {r['run_s']:.1f} | {r['compile_s']:.1f} | "
              f"{r['member_steps']} | {r['lane_steps']} | {r['ns_per_member_bond_step']:.0f} | {r['cpu_util']:.2f} |")
    same = all(abs(a - b) <= 1e-9 * abs(a) for r in rows[1:] for a, b in zip(rows[0]["uts"], r["uts"]))
    print(f"UTS identical across modes: {same}")
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

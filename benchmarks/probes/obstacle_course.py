"""Where the straight arm of ``obstacle_avoidance`` meets its obstacles (C MuJoCo).

    python -m into_jax_benchmarks.probes.obstacle_course [--step 0.01]

Sweeps the first joint from the start (0) to the goal (9.72 rad) with the other two
joints straight (q2 = q3 = 0) and prints, per obstacle, the intervals of q1 in which an
arm capsule touches it (signed distance below the task's ``CONTACT_TOL``). Each
interval is an obstacle that the arm can pass only folded (the obstacles lie within
its reach), so the interval nearest the goal says how far before the goal the last
fold is needed.
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np


def touching_intervals(step: float = 0.01) -> dict[str, list[tuple[float, float]]]:
    """Per obstacle geom name: the q1 intervals (rad) of contact with q2 = q3 = 0."""
    from into_jax.tasks import obstacle_avoidance as oa

    m = oa.make().mj_model
    d = mujoco.MjData(m)
    name = lambda i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i)  # noqa: E731
    out: dict[str, list[tuple[float, float]]] = {}
    open_: dict[str, float] = {}
    grid = np.arange(0.0, oa.GOAL_Q1 + step / 2, step)
    for q1 in grid:
        d.qpos[:] = [q1, 0.0, 0.0]
        mujoco.mj_forward(m, d)
        hit = set()
        for c in d.contact[: d.ncon]:
            if c.dist < oa.CONTACT_TOL:
                hit |= {n for n in (name(c.geom1), name(c.geom2)) if n.startswith("obstacle")}
        for ob in hit - set(open_):
            open_[ob] = float(q1)
        for ob in set(open_) - hit:
            out.setdefault(ob, []).append((open_.pop(ob), float(q1 - step)))
    for ob, start in open_.items():
        out.setdefault(ob, []).append((start, float(grid[-1])))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m into_jax_benchmarks.probes.obstacle_course", description=__doc__
    )
    p.add_argument("--step", type=float, default=0.01, help="q1 grid step (rad)")
    a = p.parse_args(argv)
    if not a.step > 0:
        p.error("--step must be > 0")
    from into_jax.tasks import obstacle_avoidance as oa

    intervals = touching_intervals(a.step)
    rows = sorted((lo, hi, ob) for ob, ivs in intervals.items() for lo, hi in ivs)
    print("| q1 from (rad) | q1 to (rad) | obstacle |\n| --- | --- | --- |")
    for lo, hi, ob in rows:
        print(f"| {lo:.2f} | {hi:.2f} | {ob} |")
    print(f"\ngoal q1 = {oa.GOAL_Q1:.4f} rad; last contact interval ends {rows[-1][1]:.2f} rad")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

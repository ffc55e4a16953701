#!/usr/bin/env python3
"""handsim's plant step beside MuJoCo's on paper 000's two-finger disc grasp, in one run.

handsim: the `ideal` model of plant/benches/step.rs (paper 000's plant: 2 × 4 Table 1 links,
soft hemispherical tips that never slip, a free disc, gravity, a gravity-compensated joint PD
hold), 1 ms control steps with RK4 × 1, timed by that bench (`cargo bench -p handsim-plant
--bench step`: the median of interleaved batches of `Plant::step` alone).

MuJoCo: bench/paper000.xml, the same fingers, tips (spheres), disc (a free planar body), initial
state and hold, timestep 1 ms, MuJoCo's default solver; `mj_step` timed in batches of
`--steps` steps (one call runs the batch in C), the integrators interleaved batch by batch,
from the same warmed-up state (`--warmup-steps`). The run fails unless both tips still touch the
disc after every batch, so that MuJoCo is timed on the grasp it is compared with.

Targets (issue 17): handsim RK4 × 1 within 2× of MuJoCo's semi-implicit Euler, and at least 5×
faster than MuJoCo's RK4.

Run (release build, quiet machine):   python3 bench/plant_vs_mujoco.py
Smoke run (the bench in cargo's test profile, a few steps; the numbers mean nothing):
                                      python3 bench/plant_vs_mujoco.py --quick
"""

import argparse
import os
import pathlib
import re
import statistics
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
MODEL = REPO / "bench" / "paper000.xml"

# The bench's initial posture and hold target (plant/benches/step.rs, paper 000 §4.2).
JOINTS = [f"{finger}_q{j}" for finger in ("left", "right") for j in range(1, 5)]
Q0_RAD = [0.75, 1.0, 0.65, 0.2, 0.85, 0.8, 0.8, 0.2]

# handsim's row in the bench's table: integrator, variant, unit ns, step ns, ratios.
HANDSIM_ROW = re.compile(r"^rk4_1\s+ideal\s+(\d+)\s+(\d+)\s", re.MULTILINE)

# MuJoCo's integrators compared, with the names printed.
MUJOCO_INTEGRATORS = [
    ("EULER", "Euler (semi-implicit)"),
    ("RK4", "RK4"),
    ("IMPLICITFAST", "implicitfast"),
]


def handsim_ns_per_step(quick):
    """Runs the plant bench ⇒ (ns per Plant::step of rk4_1/ideal, the command run)."""
    if quick:
        # The bench in test mode (cargo's test profile): each benchmark once, the table from a
        # smoke run.
        command = ["cargo", "test", "-p", "handsim-plant", "--bench", "step"]
    else:
        command = ["cargo", "bench", "-p", "handsim-plant", "--bench", "step", "--", "rk4_1/ideal"]
    run = subprocess.run(command, cwd=REPO, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{' '.join(command)} failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    match = HANDSIM_ROW.search(run.stdout)
    if match is None:
        sys.exit(f"no `rk4_1 ideal` row in the output of {' '.join(command)}:\n{run.stdout}")
    return float(match.group(2)), " ".join(command)


def mujoco_model(mujoco, integrator):
    """The MJCF model with `integrator`, at the bench's initial state with its hold target."""
    model = mujoco.MjModel.from_xml_path(str(MODEL))
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    data = mujoco.MjData(model)
    for name, q in zip(JOINTS, Q0_RAD):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
        data.ctrl[model.actuator(name).id] = q
    mujoco.mj_forward(model, data)
    return model, data


def tip_disc_contacts(mujoco, model, data):
    """How many of MuJoCo's active contacts are between a tip and the disc."""
    tips = {model.geom("left_tip").id, model.geom("right_tip").id}
    disc = model.geom("disc").id
    pairs = ({data.contact[k].geom1, data.contact[k].geom2} for k in range(data.ncon))
    return sum(1 for p in pairs if disc in p and p & tips)


def mujoco_ns_per_step(mujoco, batches, steps, warmup_steps):
    """Every integrator ⇒ the median ns per mj_step over `batches` interleaved batches."""
    runs = [(name, *mujoco_model(mujoco, name)) for name, _ in MUJOCO_INTEGRATORS]
    for name, model, data in runs:
        mujoco.mj_step(model, data, nstep=warmup_steps)
    ns = {name: [] for name, _, _ in runs}
    for b in range(batches):
        # Rotate the order so that no integrator always runs first.
        for k in range(len(runs)):
            name, model, data = runs[(b + k) % len(runs)]
            start = time.perf_counter_ns()
            mujoco.mj_step(model, data, nstep=steps)
            ns[name].append((time.perf_counter_ns() - start) / steps)
            contacts = tip_disc_contacts(mujoco, model, data)
            if contacts != 2:
                sys.exit(f"MuJoCo {name}: {contacts} tip-disc contacts at t = {data.time:.3f} s, "
                         "not 2: the grasp was lost, the timing would not compare")
    return {name: statistics.median(v) for name, v in ns.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batches", type=int, default=15, help="MuJoCo batches per integrator")
    parser.add_argument("--steps", type=int, default=2000, help="MuJoCo steps per batch")
    parser.add_argument("--warmup-steps", type=int, default=1000,
                        help="MuJoCo steps before timing (the bench's warm-up: 1 s)")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke run: the plant bench in test mode, 2 MuJoCo batches of "
                             "10 steps (checks that everything runs and prints the table)")
    args = parser.parse_args()
    if args.quick:
        args.batches, args.steps, args.warmup_steps = 2, 10, 10
    try:
        import mujoco
    except ImportError:
        sys.exit("MuJoCo's Python bindings are missing: python3 -m pip install mujoco==3.17.0")

    mujoco_ns = mujoco_ns_per_step(mujoco, args.batches, args.steps, args.warmup_steps)
    handsim_ns, command = handsim_ns_per_step(args.quick)

    print("1 ms step of paper 000's two-finger disc grasp (2 × 4 links, 2 tip contacts, free disc)")
    print(f"handsim: `{command}`, row rk4_1/ideal, Plant::step alone (median of interleaved batches)")
    print(f"MuJoCo {mujoco.__version__}: {MODEL.relative_to(REPO)}, mj_step, median of "
          f"{args.batches} interleaved batches of {args.steps} steps, default solver")
    if args.quick:
        print("(--quick: the bench in test mode and a handful of steps; these numbers mean nothing)")
    print()
    print(f"{'simulator':<10} {'integrator':<24} {'ns/step':>9} {'handsim RK4×1 / this':>21}")
    print(f"{'handsim':<10} {'RK4 × 1':<24} {handsim_ns:>9.0f} {1.0:>20.2f}×")
    for name, label in MUJOCO_INTEGRATORS:
        ns = mujoco_ns[name]
        print(f"{'MuJoCo':<10} {label:<24} {ns:>9.0f} {handsim_ns / ns:>20.2f}×")
    print()
    euler, rk4 = mujoco_ns["EULER"], mujoco_ns["RK4"]
    print(f"handsim RK4×1 / MuJoCo Euler = {handsim_ns / euler:.2f}× (target ≤ 2×)")
    print(f"MuJoCo RK4 / handsim RK4×1   = {rk4 / handsim_ns:.2f}× (target ≥ 5×)")


if __name__ == "__main__":
    os.environ.setdefault("CARGO_TERM_COLOR", "never")
    main()

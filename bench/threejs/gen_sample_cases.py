#!/usr/bin/env python3
"""Writes sample_cases.json: a small, reachable test case for ccd_bench.mjs.

Same format as the cases file the Rust side writes, plus the optional
"solutions" field (the joint rotations that produced each target), which
`node ccd_bench.mjs sample_cases.json --selftest` uses to check the
forward-kinematics convention.

Convention (the one ccd_bench.mjs builds with three.js):
  W_base = T(base_position) * R(base_rotation)
  W_0    = W_base * R(q_0)                      (joint 0 sits at the base)
  W_i+1  = W_i * T(offsets[i]) * R(q_i+1)
  effector = W_n-1 * offsets[n-1]
Quaternions are [x, y, z, w].

Usage: python3 gen_sample_cases.py [--joints 6] [--targets 200] [--seed 7]
       [--out sample_cases.json]
"""

import argparse
import json
import math
import random


def q_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


def q_rotate(q, v):
    x, y, z, w = q
    # v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx = y * v[2] - z * v[1]
    cy = z * v[0] - x * v[2]
    cz = x * v[1] - y * v[0]
    ccx = y * cz - z * cy
    ccy = z * cx - x * cz
    ccz = x * cy - y * cx
    return [
        v[0] + 2.0 * (w * cx + ccx),
        v[1] + 2.0 * (w * cy + ccy),
        v[2] + 2.0 * (w * cz + ccz),
    ]


def random_unit_quat(rng):
    # Shoemake's uniform sampling of SO(3).
    u1, u2, u3 = rng.random(), rng.random(), rng.random()
    a, b = math.sqrt(1.0 - u1), math.sqrt(u1)
    q = [
        a * math.sin(2 * math.pi * u2),
        a * math.cos(2 * math.pi * u2),
        b * math.sin(2 * math.pi * u3),
        b * math.cos(2 * math.pi * u3),
    ]
    return q if q[3] >= 0 else [-c for c in q]


def random_direction(rng):
    while True:
        v = [rng.uniform(-1, 1) for _ in range(3)]
        n = math.sqrt(sum(c * c for c in v))
        if 1e-3 < n <= 1.0:
            return [c / n for c in v]


def forward(base_position, base_rotation, rotations, offsets):
    position = list(base_position)
    frame = base_rotation
    for q, offset in zip(rotations, offsets):
        frame = q_mul(frame, q)
        step = q_rotate(frame, offset)
        position = [p + s for p, s in zip(position, step)]
    return position


def r(values, digits=12):
    return [round(v, digits) for v in values]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--joints", type=int, default=6)
    parser.add_argument("--targets", type=int, default=200)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", default="sample_cases.json")
    args = parser.parse_args()

    rng = random.Random(args.seed)
    n = args.joints
    base_position = [0.3, 1.0, -0.2]
    base_rotation = r(random_unit_quat(rng))
    rest = [r(random_unit_quat(rng)) for _ in range(n)]
    offsets = []
    for _ in range(n):
        length = rng.uniform(0.1, 0.3)
        offsets.append(r([c * length for c in random_direction(rng)]))
    reach = sum(math.sqrt(sum(c * c for c in o)) for o in offsets)

    targets, solutions = [], []
    for _ in range(args.targets):
        rotations = [r(random_unit_quat(rng)) for _ in range(n)]
        targets.append(r(forward(base_position, base_rotation, rotations, offsets)))
        solutions.append(rotations)

    cases = {
        "joints": n,
        "iterations": args.iterations,
        "tolerance": round(1e-3 * reach, 12),
        "reach": round(reach, 12),
        "base_position": base_position,
        "base_rotation": base_rotation,
        "rest": rest,
        "offsets": offsets,
        "targets": targets,
        "solutions": solutions,
    }
    with open(args.out, "w") as f:
        # One target / solution per line keeps the file diff-friendly.
        f.write("{\n")
        keys = list(cases)
        for k, key in enumerate(keys):
            value = cases[key]
            sep = "," if k + 1 < len(keys) else ""
            if isinstance(value, list) and value and isinstance(value[0], list):
                f.write(f'  "{key}": [\n')
                for i, item in enumerate(value):
                    tail = "," if i + 1 < len(value) else ""
                    f.write("    " + json.dumps(item) + tail + "\n")
                f.write(f"  ]{sep}\n")
            else:
                f.write(f'  "{key}": {json.dumps(value)}{sep}\n')
        f.write("}\n")


if __name__ == "__main__":
    main()

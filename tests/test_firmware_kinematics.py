"""The C core's single-precision kinematics, saturation, trajectories, strain check and
routing against the Python references they port (tilenet.kinematics, tilenet.trajectory,
tilenet.workspace.material, firmware_proto.routing)."""

from __future__ import annotations

import math
import random
import re

import numpy as np
import pytest
from firmware_build import FIRMWARE, build, run_lines

from firmware_proto.addresses import BROADCAST, HOST, LOCAL, UNASSIGNED, Port
from firmware_proto.fields import f32
from firmware_proto.header import Header
from firmware_proto.routing import DropReason, RouteContext, route
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles, saturate_pose
from tilenet.setpoints import SetpointGenerator
from tilenet.trajectory import plan_move
from tilenet.workspace.material import alpha

#: The IK agreement the firmware promises (issue 9): 1e-4 rad.
IK_TOL = 1e-4

GRID = [
    (f32(d), f32(p), f32(r))
    for d in np.linspace(0.0, 2 * math.pi, 25)
    for p in np.linspace(0.0, 0.5, 21)
    for r in np.linspace(20.0, 135.0, 24)
]


def _run(lines: list[str]) -> list[str]:
    return run_lines(build("kin-tool") / "kin_tool", lines)


def _c_number(text: str, pattern: str) -> float:
    match = re.search(pattern, text)
    assert match is not None, pattern
    return float(match.group(1))


def test_geometry_defaults_match_the_python_tile_and_array() -> None:
    tile, array = TileGeometry(), ArrayGeometry()
    kin = (FIRMWARE / "core" / "tn_kinematics.c").read_text(encoding="utf-8")
    assert _c_number(kin, r"g->half_leg = ([0-9.]+)f / 2.0f;") == tile.leg_length
    assert _c_number(kin, r"g->base_radius = ([0-9.]+)f;") == tile.base_radius
    assert tile.leg_azimuths == (math.pi / 3, math.pi, 5 * math.pi / 3)
    assert "TN_PI_F / 3.0f, TN_PI_F, 5.0f * TN_PI_F / 3.0f" in kin
    angles = (FIRMWARE / "core" / "tn_angles.h").read_text(encoding="utf-8")
    assert f32(_c_number(angles, r"#define TN_PI_F ([0-9.]+)f")) == f32(math.pi)
    assert f32(_c_number(angles, r"#define TN_TWO_PI_F ([0-9.]+)f")) == f32(2 * math.pi)
    assert f32(_c_number(angles, r"#define TN_HALF_PI_F ([0-9.]+)f")) == f32(math.pi / 2)
    assert (tile.theta_min, tile.theta_max) == (0.0, 7 * math.pi / 18)
    assert "g->theta_min = 0.0f;" in kin
    (hexa,) = re.findall(r"g->theta_max = (0x[0-9a-fp.+-]+)f;", kin)
    assert float.fromhex(hexa) == f32(tile.theta_max)
    tile_c = (FIRMWARE / "core" / "tn_tile.c").read_text(encoding="utf-8")
    assert _c_number(tile_c, r"g->spacing = ([0-9.]+)f;") == array.spacing
    assert _c_number(tile_c, r"g->material_length = ([0-9.]+)f;") == array.material_length
    assert _c_number(tile_c, r"g->effector_width = ([0-9.]+)f;") == tile.effector_width
    assert _c_number(tile_c, r"g->effector_height = ([0-9.]+)f;") == tile.effector_height


def _grid_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d, p, r = (np.array(x) for x in zip(*GRID, strict=True))
    return d, p, r


def test_single_precision_ik_within_1e4_rad_of_python_on_a_grid() -> None:
    out = _run([f"I {d!r} {p!r} {r!r}" for d, p, r in GRID])
    ref = joint_angles_from_pose(*_grid_arrays())
    lim = TileGeometry()
    compared = 0
    for k, line in enumerate(out):
        if bool(ref.ok[k]):
            assert line.startswith("OK"), (GRID[k], line)
            got = np.array([float(x) for x in line.split()[1:]])
            assert float(np.max(np.abs(got - ref.theta[k]))) < IK_TOL, (GRID[k], line)
            compared += 1
        elif line.startswith("OK"):
            # A pose Python refuses may pass in C only within rounding of a limit.
            raw = ref.theta_raw[k]
            margin = np.minimum(np.abs(raw - lim.theta_min), np.abs(raw - lim.theta_max))
            assert float(np.nanmin(margin)) < IK_TOL, (GRID[k], line)
    assert compared > 2000


def test_forward_kinematics_inverts_the_ik() -> None:
    rng = random.Random(3)
    thetas = [tuple(rng.uniform(0.05, 1.15) for _ in range(3)) for _ in range(300)]
    out = _run([f"F {a!r} {b!r} {c!r}" for a, b, c in thetas])
    for theta, line in zip(thetas, out, strict=True):
        d, p, r = (float(x) for x in line.split()[1:])
        rd, rp, rr = (float(x) for x in pose_from_joint_angles(np.array(theta)))
        assert abs(rr - r) < 1e-3
        assert abs(rp - p) < IK_TOL
        if rp > 1e-3:
            assert abs(math.remainder(rd - d, 2 * math.pi)) < 1e-3


def test_closed_form_saturation_matches_python_bisection_with_few_evaluations() -> None:
    out = _run([f"S {d!r} {p!r} {r!r}" for d, p, r in GRID])
    d, p, r = _grid_arrays()
    ref = saturate_pose(d, p, r)
    flat_ok = joint_angles_from_pose(d, np.zeros_like(p), r).ok
    evaluations = []
    taken = []
    for k, line in enumerate(out):
        if not bool(flat_ok[k]):
            assert line.startswith("ERR"), (GRID[k], line)  # not even flat: refused
            continue
        if not bool(ref.ok[k]):
            continue  # Python's bisection lost the pose to δ mod 2π rounding (δ ≈ 2π)
        assert line.startswith("OK"), (GRID[k], line)
        fields = line.split()
        phi = f32(float(fields[1]))
        assert phi <= p[k]  # never above the request (both binary32)
        assert abs(phi - float(ref.phi[k])) < IK_TOL, (GRID[k], phi, float(ref.phi[k]))
        evaluations.append(int(fields[5]))
        taken.append((k, phi))
    # The pose taken is reachable as it arrives, by the Python IK too (or within 1e-6 rad
    # of the boundary, where single and double precision may disagree).
    ks = [k for k, _ in taken]
    back = joint_angles_from_pose(d[ks], np.array([x for _, x in taken]), r[ks])
    near = np.abs(np.array([x for _, x in taken]) - ref.phi[ks]) < 1e-6
    assert bool(np.all(back.ok | near))
    assert max(evaluations) <= 24, max(evaluations)
    assert float(np.mean(evaluations)) < 10


def test_vibration_amplitude_matches_the_python_generators_search() -> None:
    tile = TileGeometry()
    cases = [(0.0, 0.0, 90.0, 10.0), (1.0, 0.15, 100.0, 40.0), (2.0, 0.1, 110.0, 30.0)]
    out = _run([f"A {d!r} {p!r} {r!r} {a!r}" for d, p, r, a in cases])
    for (d, p, r, amp), line in zip(cases, out, strict=True):
        theta = joint_angles_from_pose(d, p, r).theta
        gen = SetpointGenerator(tile, theta, 0.0)
        ref = gen._allowed_amplitude(d, p, r, amp)
        assert abs(float(line.split()[1]) - ref) < 1e-3, (d, p, r, amp, line, ref)


def test_trajectories_match_python_plans() -> None:
    rng = random.Random(5)
    lines, refs = [], []
    for _ in range(200):
        q0 = [rng.uniform(0.0, 1.2) for _ in range(3)]
        v0 = [rng.uniform(-2.0, 2.0) for _ in range(3)]
        q1 = [rng.uniform(0.0, 1.2) for _ in range(3)]
        traj = plan_move(q0, v0, q1, 20 * math.pi / 9, 5 * math.pi / 6)
        t = rng.uniform(0.0, traj.duration * 1.1)
        q, v = traj.sample(t)
        lines.append(
            "P " + " ".join(repr(x) for x in (*q0, *v0, *q1, 20 * math.pi / 9, 5 * math.pi / 6, t))
        )
        refs.append((traj.duration, q, v))
    for line, (dur, q, v) in zip(_run(lines), refs, strict=True):
        got = [float(x) for x in line.split()[1:]]
        assert abs(got[0] - dur) < 1e-4
        assert max(abs(a - b) for a, b in zip(got[1:4], q, strict=True)) < 1e-4
        assert max(abs(a - b) for a, b in zip(got[4:7], v, strict=True)) < 1e-3


def test_strain_alpha_matches_python_for_every_direction() -> None:
    rng = random.Random(9)
    offsets = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}
    poses = []
    for _ in range(300):
        a = (rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 0.3), rng.uniform(60.0, 125.0))
        b = (rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 0.3), rng.uniform(60.0, 125.0))
        poses.append((a, b, rng.randrange(4)))
    out = _run([f"L {' '.join(repr(x) for x in (*a, *b))} {d}" for a, b, d in poses])
    for (a, b, d), line in zip(poses, out, strict=True):
        assert abs(float(line.split()[1]) - float(alpha(a, b, offsets[d]))) < 1e-3


def _random_context(rng: random.Random) -> tuple[RouteContext, list[int]]:
    me = UNASSIGNED if rng.random() < 0.05 else (rng.randrange(6) << 8) | rng.randrange(6)
    up = rng.randrange(16)
    known = rng.randrange(16) if rng.random() < 0.7 else 0
    links = [rng.randrange(16) for _ in range(4)]
    root_known = rng.random() < 0.9
    root = (rng.randrange(6) << 8) | rng.randrange(6)
    host = rng.random() < 0.3
    rows, cols = (0, 0) if rng.random() < 0.3 else (rng.randrange(1, 7), rng.randrange(1, 7))
    ctx = RouteContext(
        me=me,
        links_up=frozenset(Port(d) for d in range(4) if up >> d & 1),
        root=root if root_known else None,
        host_attached=host,
        rows=rows,
        cols=cols,
        neighbour_links={
            Port(d): frozenset(Port(q) for q in range(4) if links[d] >> q & 1)
            for d in range(4)
            if known >> d & 1
        }
        or None,
    )
    return ctx, [me, up, int(root_known), root, int(host), rows, cols, known, *links]


_DROPS = {
    None: 0,
    DropReason.NO_ROUTE: 1,
    DropReason.HOP_LIMIT: 2,
    DropReason.NOT_ENUMERATED: 3,
    DropReason.BAD_ADDRESS: 4,
}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_routing_decisions_match_firmware_proto_route(seed: int) -> None:
    rng = random.Random(seed)
    cases = []
    for _ in range(3000):
        ctx, args = _random_context(rng)
        dst = rng.choice(
            [BROADCAST, HOST, LOCAL, UNASSIGNED, (rng.randrange(7) << 8) | rng.randrange(7)]
        )
        hops, limit = rng.randrange(4), rng.choice([0, 1, 2, 128])
        arrival = rng.choice([None, Port.N, Port.E, Port.S, Port.W, Port.USB])
        cases.append((ctx, args, dst, hops, limit, arrival))
    lines = [
        "X "
        + " ".join(
            str(x) for x in (*args, dst, hops, limit, 255 if arrival is None else int(arrival))
        )
        for _, args, dst, hops, limit, arrival in cases
    ]
    for (ctx, _, dst, hops, limit, arrival), line in zip(cases, _run(lines), strict=True):
        header = Header(1, 5, 0, 0, 0, HOST, dst, hops, limit)
        ref = route(ctx, header, arrival)
        mask = sum(1 << (4 if p is Port.USB else int(p)) for p in ref.forward)
        assert line == f"OK {int(ref.deliver)} {mask} {_DROPS[ref.drop]}", (ctx, dst, arrival)

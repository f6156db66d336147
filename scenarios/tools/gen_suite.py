#!/usr/bin/env python3
"""Generator of the scenario suite in `scenarios/` (everything but `paper-fig2.toml`).

Not part of any crate: a deterministic, standard-library-only script kept beside the maps it
writes, so that the coordinates (dozens of posts in `cluttered-field.toml`, sampled curves) can
be regenerated and audited. Run from the repository root:

    python3 scenarios/tools/gen_suite.py            # rewrites the five suite files
    python3 scenarios/tools/gen_suite.py --report   # only prints the geometry report

The design reasoning is in docs/scenarios.md ("The scenario suite"); the report printed here
(path length, obstacle count, path clearance, Cramer-Rao bound of one range scan along the path)
is what that page quotes. The files carry a header comment saying they were generated.
"""

import math
import random
import sys

STEP = 60.0  # mm, the paper's step
MEAS_STD = 5.0  # mm, the paper's range noise


# ----------------------------------------------------------------------------- geometry helpers


def rect(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def rotated_square(cx, cy, side, angle):
    h = side / 2.0
    c, s = math.cos(angle), math.sin(angle)
    return [(cx + c * dx - s * dy, cy + s * dx + c * dy) for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h))]


def seg_point_dist(p, a, b):
    ax, ay = a
    bx, by = b
    px, py = p
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / L2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segs_intersect(a, b, c, d):
    d1, d2, d3, d4 = cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d)
    return ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 != 0 and d2 != 0 and d3 != 0 and d4 != 0


def point_in_poly(p, poly):
    x, y = p
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            xi = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if xi > x:
                inside = not inside
    return inside


def seg_seg_dist(a, b, c, d):
    if segs_intersect(a, b, c, d):
        return 0.0
    return min(seg_point_dist(a, c, d), seg_point_dist(b, c, d), seg_point_dist(c, a, b), seg_point_dist(d, a, b))


def poly_path_clearance(poly, path):
    """Smallest distance between a polygon (as a region) and a polyline; 0 if they meet."""
    if any(point_in_poly(p, poly) for p in path):
        return 0.0
    best = float("inf")
    n = len(poly)
    for i in range(len(path) - 1):
        for j in range(n):
            best = min(best, seg_seg_dist(path[i], path[i + 1], poly[j], poly[(j + 1) % n]))
    return best


def path_length(path):
    return sum(math.dist(path[i], path[i + 1]) for i in range(len(path) - 1))


def path_samples(path, spacing):
    out = []
    for i in range(len(path) - 1):
        a, b = path[i], path[i + 1]
        L = math.dist(a, b)
        n = max(1, int(math.ceil(L / spacing)))
        for k in range(n):
            t = k / n
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    out.append(path[-1])
    return out


def crb_axes(p, landmarks):
    """Axes (larger, smaller) in mm of the Cramer-Rao bound of one range scan at p."""
    a = b = c = 0.0
    for lx, ly in landmarks:
        dx, dy = p[0] - lx, p[1] - ly
        r = math.hypot(dx, dy)
        if r == 0:
            continue
        ux, uy = dx / r, dy / r
        a += ux * ux
        b += ux * uy
        c += uy * uy
    a, b, c = a / MEAS_STD**2, b / MEAS_STD**2, c / MEAS_STD**2
    tr, det = a + c, a * c - b * b
    disc = math.sqrt(max(0.0, tr * tr / 4 - det))
    lmin, lmax = tr / 2 - disc, tr / 2 + disc
    return 1 / math.sqrt(lmin), 1 / math.sqrt(lmax)


# ----------------------------------------------------------------------------- the maps


def open_curve(A=250.0, lam=1200.0, inner=60.0, outer=90.0):
    path = [(x, A * math.sin(2 * math.pi * x / lam)) for x in [40.0 * k for k in range(0, 61)]]
    heading = math.degrees(math.atan(A * 2 * math.pi / lam))
    obstacles = []
    # One post inside each bend (where a lagging or corner-cutting walk goes), 60 mm off the
    # crest, and one outside each bend 90 mm off (where an overshooting walk goes).
    for k, x in enumerate([lam / 4 + lam / 2 * i for i in range(4)]):
        side = 1.0 if k % 2 == 0 else -1.0
        crest = (x, side * A)
        inner_c = (x, side * (A - inner - 40.0))
        outer_c = (x, side * (A + outer + 40.0))
        obstacles.append((f"post inside bend {k + 1}", rect(inner_c[0] - 40, inner_c[1] - 40, inner_c[0] + 40, inner_c[1] + 40)))
        obstacles.append((f"post outside bend {k + 1}", rect(outer_c[0] - 40, outer_c[1] - 40, outer_c[0] + 40, outer_c[1] + 40)))
        del crest
    landmarks = [(-300.0, 600.0), (-300.0, -600.0), (600.0, 700.0), (600.0, -700.0), (1200.0, -800.0),
                 (1800.0, 700.0), (1800.0, -700.0), (2700.0, 600.0), (2700.0, -600.0), (1200.0, 800.0)]
    return dict(
        name="open-curve",
        description="Open ground, a sine path of two periods (amplitude 250 mm, bend radius 146 mm) with one post inside and one outside each bend; 3.3 m path.",
        header=[
            "Open ground with a curved path: a sine of two periods (amplitude 250 mm, wavelength",
            "1200 mm), whose bends (radius 146 mm at the crests) are only just wider than the input",
            "set's tightest circle (139 mm at 25 deg per 60 mm step). Stresses path following with",
            "the coarse input set and look-ahead to the next bend: a controller that turns late",
            "overshoots the crest, one that cuts it lags behind. Eight 80 mm posts, one inside",
            "(60 mm off the crest) and one outside (90 mm off) each bend, punish either.",
        ],
        start=((0.0, 0.0), heading),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def cluttered_field(seed=12, min_clear=24.0):
    rng = random.Random(seed)
    path = [(0.0, 0.0), (800.0, 0.0), (1600.0, 120.0), (2900.0, 120.0)]
    obstacles = []
    spacing = 190.0
    xs = [300.0 + spacing * i for i in range(14)]
    ys = [-570.0 + spacing * j for j in range(7)]
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            cx = x + rng.uniform(-55, 55)
            cy = y + rng.uniform(-55, 55)
            side = rng.uniform(70.0, 95.0)
            ang = rng.uniform(0, math.pi / 2)
            poly = rotated_square(cx, cy, side, ang)
            c = poly_path_clearance(poly, path)
            if c < min_clear:
                # Slide the post away from the path until it keeps min_clear (so the lane next to
                # the path stays irregular instead of being swept clean).
                py = min(path_samples(path, 10.0), key=lambda p: math.dist(p, (cx, cy)))[1]
                direction = 1.0 if cy >= py else -1.0
                while c < min_clear:
                    cy += direction * 2.0
                    poly = rotated_square(cx, cy, side, ang)
                    c = poly_path_clearance(poly, path)
            if rng.random() < 0.12:
                continue  # a few holes so the field is not a lattice
            obstacles.append((None, poly))
    # Drop posts that overlap another (kept simple: the file format wants separate simple
    # polygons; overlapping ones would still be valid, but the count would mislead).
    kept = []
    for name, poly in obstacles:
        if all(poly_path_clearance(poly, other + [other[0]]) > 10.0 for _, other in kept):
            kept.append((name, poly))
    kept = [(f"post {i}", p) for i, (_, p) in enumerate(kept)]
    landmarks = [(-300.0, 700.0), (-300.0, -700.0), (700.0, 800.0), (700.0, -800.0), (1450.0, 850.0),
                 (1450.0, -750.0), (2200.0, 800.0), (2200.0, -700.0), (3100.0, 700.0), (3100.0, -500.0)]
    return dict(
        name="cluttered-field",
        description=f"A field of {len(kept)} small posts (70-95 mm squares, jittered grid 190 mm) around a 2.9 m path that keeps at least {min_clear:.0f} mm from every post.",
        header=[
            f"A cluttered field: {len(kept)} small square posts (70-95 mm sides, random rotation) on a",
            "jittered 190 mm grid over 2.6 x 1.3 m; the path (2.9 m, one gentle 8.5 deg jog) keeps at",
            f"least {min_clear:.0f} mm from every post, posts that came closer were slid away from the",
            "path, so the lane beside it is irregular: dozens of near misses on both sides instead of",
            "one designed hazard, and every detour is cluttered too. Stresses many small collision",
            "probabilities summed over the whole run, and the planner's cost per decision with many",
            "obstacles. Generated by scenarios/tools/gen_suite.py (seed 12).",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=kept,
        landmarks=landmarks,
    )


def slalom_gates(gap=90.0, depth=70.0, offset=120.0):
    xs = [400.0 + 420.0 * i for i in range(6)]
    obstacles = []
    path = [(0.0, 0.0)]
    for i, x in enumerate(xs):
        yc = offset if i % 2 == 0 else -offset
        obstacles.append((f"gate {i + 1} upper wall", rect(x - depth / 2, yc + gap / 2, x + depth / 2, yc + gap / 2 + 450)))
        obstacles.append((f"gate {i + 1} lower wall", rect(x - depth / 2, yc - gap / 2 - 450, x + depth / 2, yc - gap / 2)))
        path.append((x - depth / 2 - 40.0, yc))
        path.append((x + depth / 2 + 40.0, yc))
    landmarks = [(-300.0, 700.0), (-300.0, -700.0), (610.0, 800.0), (610.0, -800.0), (1450.0, 850.0),
                 (1450.0, -850.0), (2290.0, 800.0), (2290.0, -800.0), (3000.0, 600.0), (3000.0, -600.0)]
    return dict(
        name="slalom-gates",
        description="Six gates (90 mm gap, 70 mm deep) alternately 120 mm left and right of the centre line, 420 mm apart; the path weaves through their centres; 3.5 m path.",
        header=[
            "A slalom of offset gates: six gates 420 mm apart, each a 90 mm gap (45 mm clearance",
            "either side of its centre) between two 70 mm deep walls 450 mm long, the gate centres",
            "alternately at y = +120 and -120 mm. The path runs straight through each gate and",
            "diagonally (about 37 deg) between them. Stresses repeated lateral manoeuvres that must",
            "be set up a few steps ahead (a 240 mm shift takes about 5 steps of the input set),",
            "each ending in a tight gap: a collision chance at every gate instead of once.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def long_corridor(half=45.0):
    x0, x1 = 150.0, 2900.0
    obstacles = [
        ("north wall", rect(x0, half, x1, half + 100.0)),
        ("south wall", rect(x0, -half - 100.0, x1, -half)),
    ]
    path = [(0.0, 0.0), (3000.0, 0.0)]
    landmarks = [(0.0, 600.0), (0.0, -600.0), (700.0, 500.0), (700.0, -500.0), (1400.0, 600.0),
                 (1400.0, -600.0), (2100.0, 500.0), (2100.0, -500.0), (2900.0, 600.0), (2900.0, -600.0)]
    return dict(
        name="long-corridor",
        description=f"A straight corridor {2 * half:.0f} mm wide and {x1 - x0:.0f} mm long (walls 100 mm thick) entered after 150 mm; 3.0 m path along its centre line.",
        header=[
            f"A long corridor: {2 * half:.0f} mm wide ({half:.0f} mm clearance each side of the centre line),",
            f"{(x1 - x0) / 1000:.2f} m long, entered 150 mm after the start, so a good run spends its",
            "whole budget (about 38 steps) inside it. No single hazard: a small collision probability",
            "at every step, summed over the run, and no way to buy clearance by a detour. Stresses",
            "sustained lateral control under noise with the coarse input set (the smallest lateral",
            "correction, +25 then -25 deg, shifts the robot 25 mm), not manoeuvring.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def switchback(r=170.0):
    xt = 1100.0
    yc = r
    path = [(0.0, 0.0), (xt, 0.0)]
    n = 12
    for k in range(1, n):
        a = -math.pi / 2 + math.pi * k / n
        path.append((xt + r * math.cos(a), yc + r * math.sin(a)))
    path.append((xt, 2 * r))
    path.append((-100.0, 2 * r))
    obstacles = [
        ("divider between the legs", rect(-250.0, 100.0, 1000.0, 2 * r - 100.0)),
        ("outer wall beyond the turn", rect(xt + r + 90.0, -200.0, xt + r + 190.0, 2 * r + 200.0)),
        ("south wall", rect(-250.0, -200.0, xt + r + 90.0, -110.0)),
        ("north wall", rect(-250.0, 2 * r + 110.0, xt + r + 90.0, 2 * r + 200.0)),
    ]
    landmarks = [(-200.0, -500.0), (-200.0, 850.0), (500.0, -550.0), (-450.0, 170.0), (500.0, 900.0),
                 (1100.0, -500.0), (1100.0, 850.0), (1700.0, -300.0), (1700.0, 650.0), (1800.0, 170.0)]
    return dict(
        name="switchback",
        description="A hairpin: 1.1 m east, a 180 deg turn of radius 170 mm, 1.2 m back west 340 mm north of the way out, a divider between the legs and walls around; 2.8 m path.",
        header=[
            "A path that turns back on itself: 1.1 m east, a half circle of radius 170 mm (the input",
            "set's tightest circle is 139 mm), then west 340 mm north of the outbound leg, inside a",
            "hairpin of walls: a 140 mm divider between the legs ending 100 mm before the turn (70 mm",
            "from the path's arc), an outer wall 90 mm beyond the turn's apex, and walls 110 mm",
            "outside both legs. Stresses committing to a maximal turn early (a late turn runs into",
            "the outer wall, a cut one into the divider's end), the heading term through 180 deg, and",
            "progress measurement on a path whose two legs lie close together.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


MAPS = [open_curve, cluttered_field, slalom_gates, long_corridor, switchback]

# ----------------------------------------------------------------------------- output


def fmt(v):
    return f"{v:.1f}"


def to_toml(m):
    lines = ["# " + h for h in m["header"]]
    lines += [
        "# The paper's robot, inputs, noise and value function (the defaults, spelled out below).",
        "# Written by scenarios/tools/gen_suite.py; design and measured figures: docs/scenarios.md.",
        "# Units: millimetres, degrees.",
        "",
        f'name = "{m["name"]}"',
        f'description = "{m["description"]}"',
        "particles = 500",
        "landmarks_mm = [",
    ]
    lines += [f"    [{fmt(x)}, {fmt(y)}]," for x, y in m["landmarks"]]
    lines += ["]", ""]
    (sx, sy), h = m["start"]
    lines += ["[start]", f"position_mm = [{fmt(sx)}, {fmt(sy)}]", f"heading_deg = {h:.4f}", ""]
    lines += ["[initial_belief]", "position_std_mm = [5.0, 5.0]", "heading_std_deg = 2.0", ""]
    lines += ["[path]", "points_mm = ["]
    lines += [f"    [{fmt(x)}, {fmt(y)}]," for x, y in m["path"]]
    lines += ["]", ""]
    for name, poly in m["obstacles"]:
        lines.append("[[obstacles]]")
        if name:
            lines.append(f'name = "{name}"')
        lines.append("vertices_mm = [" + ", ".join(f"[{fmt(x)}, {fmt(y)}]" for x, y in poly) + "]")
        lines.append("")
    lines += [
        "[noise]",
        "process_position_std_mm = [3.5, 3.5]",
        "process_heading_std_deg = 1.0",
        "measurement_std_mm = 5.0",
        "",
    ]
    for turn in (0.0, 25.0, -25.0):
        lines += ["[[inputs]]", "step_mm = 60.0", f"turn_deg = {turn}", ""]
    lines += [
        "[value]",
        "motion_cost = -0.1",
        "distance_cost = -0.1",
        "distance_scale_mm = 200.0",
        "heading_cost = -0.1",
        "collision_value = -4.0",
        "budget = -4.0",
        "max_steps = 40",
    ]
    return "\n".join(lines) + "\n"


def report(m):
    path = m["path"]
    # Rounded as written to the file.
    path = [(round(x, 1), round(y, 1)) for x, y in path]
    obs = [[(round(x, 1), round(y, 1)) for x, y in p] for _, p in m["obstacles"]]
    clear = min(poly_path_clearance(p, path) for p in obs) if obs else float("inf")
    near = sum(1 for p in obs if poly_path_clearance(p, path) < 100.0)
    samples = path_samples(path, 20.0)
    axes = [crb_axes(p, m["landmarks"]) for p in samples]
    big = [a for a, _ in axes]
    small = [b for _, b in axes]
    lm_path = min(min(math.dist(l, p) for p in samples) for l in m["landmarks"])
    print(
        f"{m['name']:16s} path {path_length(path):7.1f} mm  obstacles {len(obs):3d} "
        f"(within 100 mm of the path: {near:2d})  min path clearance {clear:6.1f} mm  "
        f"CRB axes {min(big):.2f}..{max(big):.2f} / {min(small):.2f}..{max(small):.2f} mm  "
        f"landmarks {len(m['landmarks'])} (nearest to path {lm_path:.0f} mm)"
    )


def main():
    only_report = "--report" in sys.argv
    for make in MAPS:
        m = make()
        report(m)
        if not only_report:
            with open(f"scenarios/{m['name']}.toml", "w") as f:
                f.write(to_toml(m))


if __name__ == "__main__":
    main()

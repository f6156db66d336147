#!/usr/bin/env python3
"""Generator of the scenario suite in `scenarios/` (everything but `paper-fig2.toml`).

Not part of any crate: a deterministic, standard-library-only script kept beside the maps it
writes, so that the coordinates (dozens of posts in `cluttered-field.toml`, sampled curves) can
be regenerated and audited. Run from the repository root:

    python3 scenarios/tools/gen_suite.py            # rewrites the six suite files
    python3 scenarios/tools/gen_suite.py --report   # only prints the geometry report

The design reasoning is in docs/scenarios.md ("The scenario suite"); the report printed here
(path length, obstacle count, path clearance, Cramer-Rao bound of one range scan along the path)
is what that page quotes. The files carry a header comment saying they were generated.
"""

import math
import random
import sys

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


def open_curve(A=250.0, lam=900.0, inner=12.0, outer=None):
    # Two full periods, sampled every 30 mm in x.
    n = int(round(2 * lam / 30.0))
    path = [(x, A * math.sin(2 * math.pi * x / lam)) for x in [2 * lam * k / n for k in range(n + 1)]]
    heading = math.degrees(math.atan(A * 2 * math.pi / lam))
    slope = heading
    radius = lam**2 / (4 * math.pi**2 * A)
    obstacles = []
    # One 80 mm post inside each bend (where a corner-cutting walk goes) and one outside it
    # (where an overshooting walk goes), each slid along the crest's normal until its clearance
    # to the path is exactly `inner` / `outer` mm.
    for k, x in enumerate([lam / 4 + lam / 2 * i for i in range(4)]):
        side = 1.0 if k % 2 == 0 else -1.0
        for label, clearance, sign in (("inside", inner, -1.0), ("outside", outer, 1.0)):
            if clearance is None:
                continue
            lo, hi = 0.0, 400.0  # offset of the post's near face from the crest
            for _ in range(60):
                mid = (lo + hi) / 2
                cy = side * (A + sign * (mid + 40.0))
                c = poly_path_clearance(rect(x - 40, cy - 40, x + 40, cy + 40), path)
                lo, hi = (mid, hi) if c < clearance else (lo, mid)
            cy = side * (A + sign * (hi + 40.0))
            obstacles.append((f"post {label} bend {k + 1}", rect(x - 40, cy - 40, x + 40, cy + 40)))
    landmarks = [(-300.0, 600.0), (-300.0, -600.0), (600.0, 700.0), (600.0, -700.0), (1200.0, -800.0),
                 (1800.0, 700.0), (1800.0, -700.0), (2700.0, 600.0), (2700.0, -600.0), (1200.0, 800.0)]
    return dict(
        name="open-curve",
        description=f"Open ground, a sine path of two periods (amplitude {A:.0f} mm, wavelength {lam:.0f} mm, crest radius {radius:.0f} mm, tighter than the robot can turn) with a post {inner:.0f} mm inside each bend; {path_length(path) / 1000:.1f} m path.",
        header=[
            f"Open ground with a curved path: a sine of two periods (amplitude {A:.0f} mm, wavelength",
            f"{lam:.0f} mm). Its crests have radius {radius:.0f} mm and the heading swings by {2 * slope:.0f} deg across",
            "each, but the input set's tightest circle has radius 139 mm (25 deg per 60 mm step):",
            "no controller can stay on the path through a bend, each must leave it, inside (cutting",
            f"the bend) or outside (overshooting). An 80 mm post {inner:.0f} mm inside each crest makes the",
            "cut risky and leaves the outside open: apart from these four posts the ground is open.",
            "Stresses path following at the limit of the turning rate, and the choice of side.",
        ],
        start=((0.0, 0.0), heading),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def cluttered_field(seed=12, min_clear=10.0):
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
    # Drop posts that overlap an earlier one or come within 10 mm of it: such a pair is one
    # bigger obstacle (a gap no robot passes), and the post count would mislead.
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


def slalom_gates(gap=46.0, depth=70.0, offset=120.0):
    xs = [400.0 + 420.0 * i for i in range(6)]
    obstacles = []
    path = [(0.0, 0.0)]
    for i, x in enumerate(xs):
        yc = offset if i % 2 == 0 else -offset
        obstacles.append((f"gate {i + 1} upper wall", rect(x - depth / 2, yc + gap / 2, x + depth / 2, yc + gap / 2 + 450)))
        obstacles.append((f"gate {i + 1} lower wall", rect(x - depth / 2, yc - gap / 2 - 450, x + depth / 2, yc - gap / 2)))
        path.append((x - depth / 2 - 40.0, yc))
        path.append((x + depth / 2 + 40.0, yc))
    diagonal = math.degrees(math.atan2(2 * offset, 420.0 - depth - 80.0))
    landmarks = [(-300.0, 700.0), (-300.0, -700.0), (610.0, 800.0), (610.0, -800.0), (1450.0, 850.0),
                 (1450.0, -850.0), (2290.0, 800.0), (2290.0, -800.0), (3000.0, 600.0), (3000.0, -600.0)]
    return dict(
        name="slalom-gates",
        description=f"Six gates ({gap:.0f} mm gap, {depth:.0f} mm deep) alternately {offset:.0f} mm left and right of the centre line, 420 mm apart; the path weaves through their centres; {path_length(path) / 1000:.1f} m path.",
        header=[
            f"A slalom of offset gates: six gates 420 mm apart, each a {gap:.0f} mm gap ({gap / 2:.0f} mm clearance",
            f"either side of its centre) between two {depth:.0f} mm deep walls 450 mm long, the gate centres",
            f"alternately at y = +{offset:.0f} and -{offset:.0f} mm. The path runs straight through each gate (and",
            f"40 mm either side of it) and diagonally ({diagonal:.0f} deg) between gates. Stresses repeated",
            f"lateral manoeuvres that must be set up a few steps ahead (a {2 * offset:.0f} mm shift takes about",
            "6 steps of the input set), each ending in a tight gap: a collision chance at every gate,",
            "and at every gate the temptation to turn away instead.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def long_corridor(half=22.0, entry=-150.0):
    x0, x1 = entry, 2900.0
    obstacles = [
        ("north wall", rect(x0, half, x1, half + 100.0)),
        ("south wall", rect(x0, -half - 100.0, x1, -half)),
    ]
    path = [(0.0, 0.0), (3000.0, 0.0)]
    landmarks = [(0.0, 600.0), (0.0, -600.0), (700.0, 500.0), (700.0, -500.0), (1400.0, 600.0),
                 (1400.0, -600.0), (2100.0, 500.0), (2100.0, -500.0), (2900.0, 600.0), (2900.0, -600.0)]
    return dict(
        name="long-corridor",
        description=f"A straight corridor {2 * half:.0f} mm wide and {x1 - x0:.0f} mm long (walls 100 mm thick), the robot starting inside it; 3.0 m path along its centre line.",
        header=[
            f"A long corridor: {2 * half:.0f} mm wide ({half:.0f} mm clearance each side of the centre line),",
            f"{(x1 - x0) / 1000:.2f} m long, the robot starting inside it, so a good run spends its whole",
            "budget (about 38 steps) between the walls. No single hazard and no detour: a small",
            "collision probability at every step, summed over the run. Stresses sustained lateral",
            "control under noise with the coarse input set (the smallest lateral correction, +25",
            "then -25 deg, shifts the robot 25 mm), not manoeuvring.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def switchback(r=100.0, div_clear=35.0, end_clear=30.0, outer_clear=35.0, lane=80.0):
    """Legs at y = 0 and y = 2r; the turn is a half circle of radius r centred on (xt, r)."""
    xt = 1100.0
    yc = r
    path = [(0.0, 0.0), (xt, 0.0)]
    n = 12
    for k in range(1, n):
        a = -math.pi / 2 + math.pi * k / n
        path.append((xt + r * math.cos(a), yc + r * math.sin(a)))
    path.append((xt, 2 * r))
    path.append((-100.0, 2 * r))
    # The divider's end face is end_clear inside the arc: at x = xt + (r - end_clear) if that is
    # east of xt (it pokes into the turn), else it stops short of it.
    xe = xt + math.sqrt(max(0.0, (r - end_clear) ** 2 - (r - div_clear) ** 2))
    x_out = xt + r + outer_clear
    obstacles = [
        ("divider between the legs", rect(-250.0, div_clear, xe, 2 * r - div_clear)),
        ("outer wall beyond the turn", rect(x_out, -lane - 100.0, x_out + 100.0, 2 * r + lane + 100.0)),
        ("south wall", rect(-250.0, -lane - 100.0, x_out, -lane)),
        ("north wall", rect(-250.0, 2 * r + lane, x_out, 2 * r + lane + 100.0)),
    ]
    landmarks = [(-200.0, -500.0), (-200.0, 2 * r + 500.0), (500.0, -550.0), (-450.0, r), (500.0, 2 * r + 550.0),
                 (1100.0, -500.0), (1100.0, 2 * r + 500.0), (1700.0, -300.0), (1700.0, 2 * r + 300.0), (1800.0, r)]
    return dict(
        name="switchback",
        description=f"A hairpin: 1.1 m east, a 180 deg turn of radius {r:.0f} mm, back west {2 * r:.0f} mm north of the way out, a divider between the legs and walls around; {path_length(path) / 1000:.1f} m path.",
        header=[
            f"A path that turns back on itself: 1.1 m east, a half circle of radius {r:.0f} mm, then west",
            f"{2 * r:.0f} mm north of the outbound leg, inside a hairpin of walls. The input set's tightest",
            "circle has radius 139 mm, so the turn cannot be walked on the path: a controller must",
            "swing out before it (into a lane of limited width) or cut it, with a divider between",
            f"the legs ({div_clear:.0f} mm from each, its end {end_clear:.0f} mm inside the arc), an outer wall",
            f"{outer_clear:.0f} mm beyond the apex and walls {lane:.0f} mm outside both legs. Stresses",
            "planning a manoeuvre several steps ahead, the heading term through 180 deg, and progress",
            "measurement on a path whose two legs lie close together.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=obstacles,
        landmarks=landmarks,
    )


def u_pocket(mouth=800.0, width=400.0, depth=400.0, wall=70.0):
    """A U-shaped pocket open towards the robot, its back wall across the straight path."""
    half = width / 2.0
    x_back = mouth + depth
    pocket = [
        (mouth, half), (x_back, half), (x_back, -half), (mouth, -half),
        (mouth, -half - wall), (x_back + wall, -half - wall), (x_back + wall, half + wall), (mouth, half + wall),
    ]
    path = [(0.0, 0.0), (3000.0, 0.0)]
    landmarks = [(0.0, 600.0), (0.0, -600.0), (700.0, 550.0), (700.0, -550.0), (1400.0, 600.0),
                 (1400.0, -600.0), (2100.0, 550.0), (2100.0, -550.0), (2900.0, 600.0), (2900.0, -600.0)]
    return dict(
        name="u-pocket",
        description=f"A dead end deeper than the horizon: a U-shaped pocket ({width:.0f} mm wide, {depth:.0f} mm deep, walls {wall:.0f} mm) open towards the robot, its mouth {mouth:.0f} mm ahead and its back wall across the straight 3.0 m path.",
        header=[
            f"A dead end across the path: a U-shaped pocket {width:.0f} mm wide and {depth:.0f} mm deep (inner",
            f"size; walls {wall:.0f} mm, thicker than a step), open towards the robot, its mouth {mouth:.0f} mm",
            "ahead; the straight path runs into it and through its back wall. The input set's",
            "tightest U-turn needs 277 mm plus the noise, so once the back wall is within a",
            "7-step look-ahead (420 mm) the robot, centred in the pocket, cannot get out: the way",
            f"round (outside an arm, {half + wall:.0f} mm off the path) must start before the horizon",
            "sees why. Stresses what lies beyond the horizon: the paper's terminal value (the same",
            "g as every stage) cannot see it; the cost-to-go terminal value (value.terminal) can.",
        ],
        start=((0.0, 0.0), 0.0),
        path=path,
        obstacles=[("pocket", pocket)],
        landmarks=landmarks,
    )


MAPS = [open_curve, cluttered_field, slalom_gates, long_corridor, switchback, u_pocket]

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

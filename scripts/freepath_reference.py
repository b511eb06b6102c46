#!/usr/bin/env python3
"""Free-path reference for raceline's own model (issue 30): the minimum-time
line of a track as one nonlinear program, solved by IPOPT (through CasADi)
from several starting lines, on exactly the discretisation of Algorithm 1
(src/laptime/, /work/shared/PAPER.md):

- the line is N points P_j = c(s_j) + d(s_j) n(s_j) on raceline's own
  offset frame (the smoothed reference c, its smooth normal field n and the
  widths to the track's edges, at N equally spaced arc lengths s_j of the
  course, printed by examples/frame_samples.rs; optionally rebased on a
  given closed line, as `auto` rebases on its minimum-curvature line), the
  offset d a cubic B-spline with control values --spacing metres apart
  (periodic on a closed lap, clamped with both ends fixed on a standing
  course), bounded at every point by the widths less the margin (and
  --slack): every point inside the track less the margin;
- S'_j and S''_j by the finite differences of src/laptime/derivatives.rs
  (theta step d = 1/(N-1) on a standing course, 1/N on a closed lap; the
  paper's six-point stencil, shorter ones at the ends of an open path);
- the point mass of Algorithm 1: the acceleration a_long = 0.5 (t . S'')
  (b_j + b_{j+1}) + |S'_j| (b_{j+1} - b_j) / (2 d), a_lat = 0.5 (t x S'')
  (b_j + b_{j+1}) on segment j, the friction circle a_long^2 + a_lat^2 <=
  (mu g)^2 and the rear-drive cap a_long <= lf / (lf + lr) mu g;
- b_j = v_j^2 with v_j >= 0 (v_0 = 0 on a standing start; a closed lap is
  periodic), the lap time sum_j 2 d / (v_j + v_{j+1}).

Courses: `paper` (raceline's standing course: from the center line's first
point, one lap and on to the first node's center point, both ends on the
center line), `onelap` (standing, from the first center point back to it),
`flying` (a closed lap).

Starting lines: the frame's reference (offset 0; `center` in the report),
and every line given by --start (a result JSON of `raceline optimize
--out`, whose points are at full precision, or a CSV), each carried onto
the points by where it crosses their normals; the speeds of a start are
97 % of Algorithm 1's on it (from `raceline laptime --path`). The fastest
local optimum is written as CSV (x_m, y_m at full precision) with a JSON
report; the checks re-time it with `raceline laptime --track T --path` at
its own points, at multiples of them (--check) and at given point counts
(--check-points, e.g. the defaults' check resolution), each the same
B-spline evaluated there, with raceline's containment and the
brute-force distance to the track file's edges (`frame_samples edge`).

Not run by CI. Needs `pip install casadi scipy`.

Needs `cargo build --release --example frame_samples` besides the CLI.

usage: python3 scripts/freepath_reference.py --track UCB --vehicle f110
           --course paper --points 3208 --spacing 0.05 --start ucb_auto.json
           --out ref_ucb [--margin 0] [--check 1,2] [--check-points 4352]
           [--rebase mincurv.csv 204] [--binary target/release/raceline]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

# Share of Algorithm 1's speeds a start begins at: strictly inside the
# friction circle, where an interior-point method can start.
SPEED_SHARE = 0.97

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---------------------------------------------------------------- inputs
def track_file(name):
    paper = os.path.join(ROOT, "tracks", "paper", name + ".json")
    tum = os.path.join(ROOT, "tracks", "tumftm", name + ".csv")
    for cand in [name, paper, tum]:
        if os.path.isfile(cand):
            return cand
    sys.exit(f"track {name}: no such file")


def load_track(name):
    """Center points (K x 2), widths left and right (K), nodes, name."""
    path = track_file(name)
    if path.endswith(".json"):
        d = json.load(open(path))
        c = np.array(d["center_line"], float)
        w = float(d["width"]) / 2.0
        wl = np.full(len(c), w)
        wr = np.full(len(c), w)
        nodes = d.get("nodes", [])
    else:
        rows = np.loadtxt(path, delimiter=",", comments="#")
        c, wr, wl, nodes = rows[:, :2], rows[:, 2], rows[:, 3], []
    if np.allclose(c[0], c[-1]):
        c, wl, wr = c[:-1], wl[:-1], wr[:-1]
    return c, wl, wr, nodes, os.path.splitext(os.path.basename(path))[0]


def load_vehicle(name):
    path = name if os.path.isfile(name) else os.path.join(ROOT, "vehicles", name + ".json")
    d = json.load(open(path))
    return {
        "mass": d["mass"],
        "lf": d["lf"],
        "lr": d["lr"],
        "mu": d.get("mu", 1.0),
        "g": d.get("g", 9.81),
        "path": path,
    }


def chord_knots(pts):
    closed = np.vstack([pts, pts[:1]])
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])


def periodic_spline(pts):
    t = chord_knots(pts)
    closed = np.vstack([pts, pts[:1]])
    return CubicSpline(t, closed, bc_type="periodic"), t


def frame_samples(binary, track, mode, count, rebase=()):
    """raceline's own reference frame of the offset-line methods (the
    smoothed reference, its smooth normal field and the widths to the
    track's edges) at `count` equally spaced arc lengths of the course
    (examples/frame_samples.rs): s, points, normals, widths, and the course
    length and end offsets."""
    out = subprocess.run([binary, track, mode, str(count), *rebase], capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(out.stderr)
    lines = out.stdout.splitlines()
    head = dict(kv.split("=") for kv in lines[0].lstrip("# ").split())
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[2:]])
    return {
        "s": rows[:, 0],
        "c": rows[:, 1:3],
        "n": rows[:, 3:5],
        "wl": rows[:, 5],
        "wr": rows[:, 6],
        "course_m": float(head["course_m"]),
        "ends": (float(head["start_offset_m"]), float(head["end_offset_m"])),
    }


# ---------------------------------------------------------------- offsets
def bspline_basis(u, length, controls, periodic):
    """Cubic B-spline basis (len(u) x controls) with uniform knots over
    [0, length]: periodic on a closed lap, clamped on an open course (its
    first and last control values are the line's ends)."""
    from scipy.interpolate import BSpline
    from scipy.sparse import csr_matrix

    k = 3
    if periodic:
        h = length / controls
        t = h * np.arange(-k, controls + k + 1)
        B = BSpline.design_matrix(np.mod(u, length), t, k).toarray()
        m = B.shape[1]  # controls + k
        W = np.zeros((len(u), controls))
        for c in range(m):
            W[:, c % controls] += B[:, c]
        return csr_matrix(W)
    inner = np.linspace(0.0, length, controls - k + 1)
    t = np.concatenate([[0.0] * k, inner, [length] * k])
    return csr_matrix(BSpline.design_matrix(np.clip(u, 0.0, length), t, k).toarray())


def to_casadi(sp):
    sp = sp.tocsc()
    return ca.DM(ca.Sparsity(sp.shape[0], sp.shape[1], sp.indptr.tolist(), sp.indices.tolist()), sp.data)


# ---------------------------------------------------------------- the NLP
def stencil(j, n, standing):
    centred = ([-2, -1, 0, 1, 2, 3], [-5 / 48, 13 / 16, -17 / 24, -17 / 24, 13 / 16, -5 / 48], 1.0)
    if not standing:
        return centred
    nseg = n - 1
    if j == 0:
        return [0, 1, 2], [0.5, -1.0, 0.5], 1.0
    if j == nseg - 1:
        return [-1, 0, 1], [0.5, -1.0, 0.5], 1.0
    if j == 1 or j == n - 3:
        return [-1, 0, 1, 2], [1.0, -1.0, -1.0, 1.0], 0.5
    return centred


def derivative_matrices(n, standing):
    """Sparse-as-dense index form of S' and S'': for every segment the
    points and coefficients (times 1/d and 1/d^2)."""
    nseg = n - 1 if standing else n
    d = 1.0 / nseg
    rows1, rows2 = [], []
    for j in range(nseg):
        rows1.append(([j, (j + 1) % n], [-1.0 / d, 1.0 / d]))
        offs, coef, scale = stencil(j, n, standing)
        rows2.append(([(j + o) % n for o in offs], [scale * cf / d**2 for cf in coef]))
    return d, rows1, rows2


def sparse_op(rows, n):
    m = ca.DM(len(rows), n)
    for i, (idx, cf) in enumerate(rows):
        for k, c in zip(idx, cf):
            m[i, k] = m[i, k] + c
    return ca.sparsify(m)


def build_nlp(r, l, veh, standing, bounds, fixed_alpha, basis=None):
    """The NLP in alpha at the points, or (with `basis`, points x controls)
    in B-spline control values of alpha, the points' alphas then bounded
    as linear rows."""
    n = len(r)
    d, rows1, rows2 = derivative_matrices(n, standing)
    nseg = len(rows1)
    D1 = sparse_op(rows1, n)
    D2 = sparse_op(rows2, n)
    if basis is None:
        z = ca.MX.sym("alpha", n)
        alpha = z
    else:
        z = ca.MX.sym("z", basis.shape[1])
        alpha = ca.mtimes(to_casadi(basis), z)
    v = ca.MX.sym("v", n)
    dx, dy = l[:, 0] - r[:, 0], l[:, 1] - r[:, 1]
    px = ca.DM(r[:, 0]) + alpha * ca.DM(dx)
    py = ca.DM(r[:, 1]) + alpha * ca.DM(dy)
    s1x, s1y = ca.mtimes(D1, px), ca.mtimes(D1, py)
    s2x, s2y = ca.mtimes(D2, px), ca.mtimes(D2, py)
    ln = ca.sqrt(s1x**2 + s1y**2)
    tang = (s1x * s2x + s1y * s2y) / ln
    norm = (s1x * s2y - s1y * s2x) / ln
    b = v**2
    i0 = list(range(nseg))
    i1 = [(j + 1) % n for j in range(nseg)]
    b0, b1 = b[i0], b[i1]
    mug = veh["mu"] * veh["g"]
    along = (0.5 * tang * (b0 + b1) + ln * (b1 - b0) / (2 * d)) / mug
    alat = 0.5 * norm * (b0 + b1) / mug
    share = veh["lf"] / (veh["lf"] + veh["lr"])
    g = ca.vertcat(along**2 + alat**2, along - share)
    time_ = ca.sum1(2 * d / (v[i0] + v[i1]))
    x = ca.vertcat(z, v)
    lo_a, hi_a = bounds
    nz = z.shape[0]
    lbg = np.concatenate([np.full(nseg, -np.inf), np.full(nseg, -np.inf)])
    ubg = np.concatenate([np.ones(nseg), np.zeros(nseg)])
    if basis is None:
        lbz, ubz = lo_a, hi_a
    else:
        lbz, ubz = np.full(nz, -np.inf), np.full(nz, np.inf)
        g = ca.vertcat(g, alpha)
        lbg = np.concatenate([lbg, lo_a])
        ubg = np.concatenate([ubg, hi_a])
    lbx = np.concatenate([lbz, np.zeros(n)])
    ubx = np.concatenate([ubz, np.full(n, np.inf)])
    if fixed_alpha is not None:
        for j, a in fixed_alpha.items():
            lbx[j] = ubx[j] = a
    if standing:
        ubx[nz] = 0.0  # v_0 = 0: from standstill
    return {"x": x, "f": time_, "g": g}, lbx, ubx, lbg, ubg, d


# ---------------------------------------------------------------- starts
def read_line(path):
    """x, y of a line: a result JSON of `raceline optimize --out` (its
    `raceline.points`, at full precision: the CSV's micrometres are noise
    that a spline through 3000 points turns into curvature, ETHZ 6.49 s at
    the points, 6.55 s at 4x), or a CSV (TUM's `;` columns, or `,` with
    x_m/y_m names, or the first two)."""
    if path.endswith(".json"):
        pts = np.array([[p["x_m"], p["y_m"]] for p in json.load(open(path))["raceline"]["points"]])
        return dedupe(pts)
    text = open(path).read().splitlines()
    sep = ";" if ";" in text[0] or (len(text) > 1 and ";" in text[1]) else ","
    header = text[0].lstrip("# ").split(sep)
    names = [h.strip() for h in header]
    try:
        float(names[0])
        ix, iy, body = 0, 1, text
    except ValueError:
        ix = names.index("x_m") if "x_m" in names else 0
        iy = names.index("y_m") if "y_m" in names else 1
        body = text[1:]
    pts = np.array([[float(r.split(sep)[ix]), float(r.split(sep)[iy])] for r in body if r.strip()])
    return dedupe(pts)


def dedupe(pts):
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-12])
    pts = pts[keep]
    if len(pts) > 2 and np.hypot(*(pts[-1] - pts[0])) < 1e-12:
        pts = pts[:-1]  # a closing point repeated
    return pts


def offsets_of_line(line, c, nv, width, closed):
    """Where the polyline `line` (in race order, starting where the course
    starts) crosses the normal of the reference at every station: the
    offset there (m). The stations are followed along the line in order,
    each searched from the previous one's crossing on, so that a part of
    the track that passes close by is never taken for this one."""
    # Crossed on a chord-length cubic spline through the line's points, 16
    # samples per point: on the polyline itself a start has a kink at every
    # point of the line, which the finite differences see as curvature
    # (UCB: 5.33 s at the stations for a line of 4.23 s).
    line = resample(line, 16, closed)
    m = len(line)
    nseg = m if closed else m - 1
    seg_a = line
    seg_b = np.roll(line, -1, axis=0)
    out = np.empty(len(c))
    prev = 0
    reach = max(8, m // 20)
    width = np.asarray(width)
    for j in range(len(c)):
        e = nv[j]
        t = np.array([e[1], -e[0]])
        idx = np.arange(prev - 2, prev + reach)
        idx = np.mod(idx, m) if closed else idx[(idx >= 0) & (idx < nseg)]
        a_al = (seg_a[idx] - c[j]) @ t
        b_al = (seg_b[idx] - c[j]) @ t
        found = None
        for q_i in np.where((a_al <= 0) != (b_al <= 0))[0]:
            f = a_al[q_i] / (a_al[q_i] - b_al[q_i])
            q = seg_a[idx[q_i]] + f * (seg_b[idx[q_i]] - seg_a[idx[q_i]])
            off = (q - c[j]) @ e
            if abs(off) <= 1.5 * width[j]:
                found = (off, idx[q_i])
                break
        if found is None:
            out[j] = out[j - 1] if j > 0 else 0.0
        else:
            out[j], prev = found
    return out


def laptime(binary, track, vehicle, lap, pts):
    with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as f:
        write_csv(f, pts)
        name = f.name
    cmd = [binary, "laptime", "--vehicle", vehicle, "--path", name, "--lap", lap]
    if track:
        cmd += ["--track", track]
    out = subprocess.run(cmd, capture_output=True, text=True)
    os.unlink(name)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout)


def write_csv(f, pts):
    f.write("x_m,y_m\n")
    for p in pts:
        f.write(f"{p[0]:.15g},{p[1]:.15g}\n")


def resample(pts, k, closed):
    """k times the points by a chord-length cubic spline through them."""
    if closed:
        sp, t = periodic_spline(pts)
        n = k * len(pts)
        return sp(t[-1] * np.arange(n) / n)
    t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    sp = CubicSpline(t, pts, bc_type="natural")
    n = k * (len(pts) - 1) + 1
    return sp(t[-1] * np.arange(n) / (n - 1))


def speeds_guess(prof, pts, d, standing):
    """v_j = sqrt(b_j) from Algorithm 1's speeds at the points."""
    n = len(pts)
    nxt = np.roll(pts, -1, axis=0)
    seg = np.hypot(*(nxt - pts).T) / d
    if standing:
        seg = seg[:-1]
        scale = np.concatenate([[seg[0]], 0.5 * (seg[1:] + seg[:-1]), [seg[-1]]])
    else:
        scale = 0.5 * (seg + np.roll(seg, 1))
    v = np.asarray(prof["speed_mps"][:n]) / scale
    return np.maximum(v, 0.0)


# ---------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--track", required=True)
    ap.add_argument("--vehicle", required=True, help="preset name or vehicle JSON")
    ap.add_argument("--course", choices=["paper", "onelap", "flying"], required=True)
    ap.add_argument("--margin", type=float, default=0.0)
    ap.add_argument("--slack", type=float, default=1e-4, help="extra room kept to the edges (m)")
    ap.add_argument("--points", type=int, required=True)
    ap.add_argument("--spacing", type=float, default=0.0,
                    help="B-spline control spacing along the center line (m); 0: a free alpha at every point")
    ap.add_argument("--start", action="append", default=[], help="CSV of a starting line (repeatable)")
    ap.add_argument("--no-center-start", action="store_true")
    ap.add_argument("--rebase", nargs="+", default=[], metavar=("LINE", "K"),
                    help="rebase the frame on this closed line at K points (default 200), as auto does on "
                    "its minimum-curvature line: on tracks whose hairpins fold the track's own frame")
    ap.add_argument("--out", required=True, help="prefix of the outputs: PREFIX.csv, PREFIX.json")
    ap.add_argument("--check", default="1,2,4", help="re-time at these multiples of the points")
    ap.add_argument("--check-points", default="",
                    help="re-time the line (the B-spline of its offsets) at these numbers of points, e.g. "
                    "the defaults' check resolution")
    ap.add_argument("--binary", default=os.path.join(ROOT, "target", "release", "raceline"))
    ap.add_argument("--max-iter", type=int, default=3000)
    a = ap.parse_args()

    track_arg = a.track
    tname = a.track
    if a.course == "onelap":
        # The track without its nodes: raceline's standing course is then one lap.
        d = json.load(open(track_file(a.track)))
        d.pop("nodes", None)
        d["name"] = d["name"] + "_onelap"
        track_arg = a.out + "_onelap_track.json"
        json.dump(d, open(track_arg, "w"))
    veh = load_vehicle(a.vehicle)
    standing = a.course != "flying"
    lap = "standing" if standing else "flying"
    n = a.points
    frame_bin = os.path.join(os.path.dirname(a.binary), "examples", "frame_samples")

    def stations(count):
        f = frame_samples(frame_bin, track_arg, lap, count, a.rebase)
        return f["s"], f["c"], f["n"], f["wl"], f["wr"], f

    u, r, nv, wlu, wru, fr = stations(n)
    course_m = fr["course_m"]
    l = r + nv  # P = r + alpha (l - r): alpha is the offset along the normal (m)
    lo_a = -wru + a.margin + a.slack
    hi_a = wlu - a.margin - a.slack
    ends = fr["ends"]  # the offsets of the center line's first point and of the course's end
    basis = None
    if a.spacing > 0:
        controls = max(8, int(round(course_m / a.spacing)))
        basis = bspline_basis(u, course_m, controls, not standing)
    nz = n if basis is None else basis.shape[1]
    fixed = {0: ends[0], nz - 1: ends[1]} if standing else None
    nlp, lbx, ubx, lbg, ubg, d = build_nlp(r, l, veh, standing, (lo_a, hi_a), fixed, basis)
    solver = ca.nlpsol(
        "s",
        "ipopt",
        nlp,
        {
            "ipopt.max_iter": a.max_iter,
            "ipopt.tol": 1e-9,
            "ipopt.acceptable_tol": 1e-7,
            "ipopt.print_level": int(os.environ.get("IPOPT_PRINT", "0")),
            "print_time": False,
            "ipopt.mu_strategy": os.environ.get("IPOPT_MU", "monotone"),
            "ipopt.mu_init": float(os.environ.get("IPOPT_MU_INIT", "1e-3")),
        },
    )

    def alpha_of(z):
        return z if basis is None else basis @ z

    def z_of(alpha):
        if basis is None:
            return alpha
        from scipy.sparse.linalg import lsqr

        z = lsqr(basis, alpha, atol=1e-12, btol=1e-12)[0]
        # Into the bounds at the points by shrinking towards the middle.
        for _ in range(50):
            al = basis @ z
            if np.all(al >= lo_a - 1e-12) and np.all(al <= hi_a + 1e-12):
                break
            z = 0.98 * z
        return z

    starts = []
    if not a.no_center_start:
        starts.append(("center", np.zeros(n)))
    for path in a.start:
        line = read_line(path)
        starts.append((os.path.basename(path), offsets_of_line(line, r, nv, wlu + wru, not standing)))
    results = []
    for label, a0 in starts:
        z0 = z_of(np.clip(a0, lo_a, hi_a))
        if standing:
            z0[0], z0[nz - 1] = ends
        pts0 = r + alpha_of(z0)[:, None] * (l - r)
        prof0 = laptime(a.binary, None, a.vehicle, lap, pts0)
        v0 = speeds_guess(prof0, pts0, d, standing)
        x0 = np.concatenate([z0, np.maximum(SPEED_SHARE * v0, 1e-3)])
        if standing:
            x0[nz] = 0.0
        t0 = time.time()
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        wall = time.time() - t0
        stats = solver.stats()
        x = np.array(sol["x"]).ravel()
        res = {
            "start": label,
            "start_lap_time_s": prof0["lap_time_s"],
            "nlp_lap_time_s": float(sol["f"]),
            "status": stats["return_status"],
            "iterations": stats["iter_count"],
            "wall_time_s": wall,
            "z": x[:nz],
        }
        print(f"{tname} {a.course} N={n} controls={nz} start {label}: {prof0['lap_time_s']:.6f} -> "
              f"{res['nlp_lap_time_s']:.6f} s ({res['status']}, {res['iterations']} it, {wall:.1f} s)",
              flush=True)
        results.append(res)
    ok = [x for x in results if x["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")]
    best = min(ok or results, key=lambda x: x["nlp_lap_time_s"])
    z = best["z"]
    pts = r + alpha_of(z)[:, None] * (l - r)
    with open(a.out + ".csv", "w") as f:
        write_csv(f, pts)
    report = {
        "track": tname,
        "vehicle": veh,
        "course": a.course,
        "margin_m": a.margin,
        "slack_m": a.slack,
        "points": n,
        "controls": nz if basis is not None else None,
        "spacing_m": a.spacing or None,
        "rebase": a.rebase or None,
        "course_m": course_m,
        "starts": [{k: v for k, v in x.items() if k != "z"} for x in results],
        "best": best["start"],
        "nlp_lap_time_s": best["nlp_lap_time_s"],
        "offsets_m": alpha_of(z).tolist(),
        "check": [],
    }
    counts = [(k, k * (n - 1) + 1 if standing else k * n) for k in [int(x) for x in a.check.split(",") if x]]
    if basis is not None:
        counts += [(int(m) / n, int(m)) for m in a.check_points.split(",") if m]
    for k, m in counts:
        if k == 1:
            p = pts
        elif basis is not None:
            # The same line (the B-spline of its offsets) at m points.
            uk, ck, nk, _, _, _ = stations(m)
            p = ck + (bspline_basis(uk, course_m, nz, not standing) @ z)[:, None] * nk
        else:
            p = resample(pts, k, not standing)
        prof = laptime(a.binary, track_arg, a.vehicle, lap, p)
        row = {"factor": k, "points": len(p), "lap_time_s": prof["lap_time_s"],
               "status": prof["status"], "containment": prof.get("containment")}
        name = a.out + ".csv"
        if k != 1:
            name = f"{a.out}_{m}.csv"
            with open(name, "w") as f:
                write_csv(f, p)
        edge = subprocess.run([frame_bin, "edge", track_arg, name], capture_output=True, text=True)
        row["track_file_edge_distance_m"] = float(edge.stdout) if edge.returncode == 0 else None
        report["check"].append(row)
        print(f"  re-timed by raceline at {len(p)} points: {prof['lap_time_s']:.6f} s ({prof['status']}), "
              f"containment {prof.get('containment')}, edges of the track file {row['track_file_edge_distance_m']}",
              flush=True)
    json.dump(report, open(a.out + ".json", "w"), indent=1)


if __name__ == "__main__":
    main()

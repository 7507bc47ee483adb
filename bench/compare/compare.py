#!/usr/bin/python3
"""Side-by-side comparison of eadreg with Open3D's classical registration.

Runs, on the same pairs and in the same run: ICP point-to-point, ICP
point-to-plane and GICP (all from identity), FPFH+RANSAC and FGR (Open3D
0.16), plus `eadreg eval` for our pipeline, and prints one markdown table per
data set in the paper's format. Metrics as DESIGN.md section 2.

Usage (Debian's python with python3-open3d):
  /usr/bin/python3 bench/compare/compare.py \
      --dataset NAME PAIRS SCANS [--every N] ...  (repeatable)
      [--eadreg PATH] [--weights PATH] [--out results.json]
"""
import os

# Single-threaded Open3D, to compare with `eadreg eval --threads 1`; must be
# set before open3d is imported.
os.environ["OMP_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402

reg = o3d.pipelines.registration

VOXEL_M = 0.3
SUBSET_POINTS = 16384
NORMAL_RADIUS_M = 1.0
NORMAL_MAX_NN = 30
FPFH_RADIUS_M = 2.0
FPFH_MAX_NN = 100
RANSAC_DISTANCE_M = 0.6
RANSAC_EDGE_LENGTH = 0.9
RANSAC_MAX_ITERATIONS = 100000
RANSAC_CONFIDENCE = 0.999
RANSAC_N = 3
# ICP and GICP from identity: correspondence gate and iteration cap.
ICP_MAX_DISTANCE_M = 1.0
ICP_MAX_ITERATIONS = 50
FGR_MAX_DISTANCE_M = 0.6
SUCCESS_RTE_M = 2.0
SUCCESS_RRE_DEG = 5.0

METHODS = ["ICP (point-to-point)", "ICP (point-to-plane)", "GICP",
           "FPFH + RANSAC", "FGR", "EADReg (ours)"]


def read_pairs(path):
    """HRegNet pair list: `src dst` then T_target_source, 3x4 row-major."""
    pairs = []
    with open(path) as f:
        for line_no, line in enumerate(f, 1):
            fields = line.split()
            if not fields:
                continue
            if len(fields) != 14:
                sys.exit(f"{path}:{line_no}: expected 14 fields, got {len(fields)}")
            T = np.eye(4)
            T[:3, :] = np.array([float(v) for v in fields[2:]]).reshape(3, 4)
            pairs.append((int(fields[0]), int(fields[1]), T))
    return pairs


def read_scan(scans_dir, frame):
    path = os.path.join(scans_dir, f"{frame:06d}.bin")
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size == 0 or raw.size % 4 != 0:
        sys.exit(f"{path}: not a KITTI .bin scan ({raw.size} floats)")
    xyz = raw.reshape(-1, 4)[:, :3].astype(np.float64)
    return xyz[np.all(np.isfinite(xyz), axis=1)]


def rte_rre(T_est, T_gt):
    """RTE = |t_est - t|, RRE = degrees(arccos(clip((tr(R_est^T R) - 1)/2)))."""
    rte = float(np.linalg.norm(T_est[:3, 3] - T_gt[:3, 3]))
    cos = (np.trace(T_est[:3, :3].T @ T_gt[:3, :3]) - 1.0) / 2.0
    rre = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return rte, rre


def preprocess(xyz, rng):
    """0.3 m voxel grid (voxel_down_sample), then a seeded random subset.

    Unlike ours we do not pad clouds under 16384 points with repeats: for
    Open3D's methods repeats only add cost.
    """
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud = cloud.voxel_down_sample(VOXEL_M)
    n = len(cloud.points)
    if n > SUBSET_POINTS:
        cloud = cloud.select_by_index(
            np.sort(rng.choice(n, SUBSET_POINTS, replace=False)).tolist())
    return cloud


def with_normals(cloud):
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=NORMAL_RADIUS_M, max_nn=NORMAL_MAX_NN))
    return cloud


def fpfh(cloud):
    return reg.compute_fpfh_feature(cloud, o3d.geometry.KDTreeSearchParamHybrid(
        radius=FPFH_RADIUS_M, max_nn=FPFH_MAX_NN))


def icp_point_to_point(src_xyz, dst_xyz, rng):
    src, dst = preprocess(src_xyz, rng), preprocess(dst_xyz, rng)
    return reg.registration_icp(
        src, dst, ICP_MAX_DISTANCE_M, np.eye(4),
        reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(max_iteration=ICP_MAX_ITERATIONS)).transformation


def icp_point_to_plane(src_xyz, dst_xyz, rng):
    src, dst = preprocess(src_xyz, rng), with_normals(preprocess(dst_xyz, rng))
    return reg.registration_icp(
        src, dst, ICP_MAX_DISTANCE_M, np.eye(4),
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=ICP_MAX_ITERATIONS)).transformation


def gicp(src_xyz, dst_xyz, rng):
    # Open3D computes the per-point covariances itself (20 nearest neighbours).
    src, dst = preprocess(src_xyz, rng), preprocess(dst_xyz, rng)
    return reg.registration_generalized_icp(
        src, dst, ICP_MAX_DISTANCE_M, np.eye(4),
        reg.TransformationEstimationForGeneralizedICP(),
        reg.ICPConvergenceCriteria(max_iteration=ICP_MAX_ITERATIONS)).transformation


def features(xyz, rng):
    # FPFH needs normals; the same normal parameters as point-to-plane ICP.
    cloud = with_normals(preprocess(xyz, rng))
    return cloud, fpfh(cloud)


def fpfh_ransac(src_xyz, dst_xyz, rng):
    (src, src_f), (dst, dst_f) = features(src_xyz, rng), features(dst_xyz, rng)
    checkers = [reg.CorrespondenceCheckerBasedOnEdgeLength(RANSAC_EDGE_LENGTH),
                reg.CorrespondenceCheckerBasedOnDistance(RANSAC_DISTANCE_M)]
    return reg.registration_ransac_based_on_feature_matching(
        src, dst, src_f, dst_f, False, RANSAC_DISTANCE_M,
        reg.TransformationEstimationPointToPoint(False), RANSAC_N, checkers,
        reg.RANSACConvergenceCriteria(RANSAC_MAX_ITERATIONS,
                                      RANSAC_CONFIDENCE)).transformation


def fgr(src_xyz, dst_xyz, rng):
    (src, src_f), (dst, dst_f) = features(src_xyz, rng), features(dst_xyz, rng)
    return reg.registration_fgr_based_on_feature_matching(
        src, dst, src_f, dst_f, reg.FastGlobalRegistrationOption(
            maximum_correspondence_distance=FGR_MAX_DISTANCE_M)).transformation


OPEN3D_METHODS = [("ICP (point-to-point)", icp_point_to_point),
                  ("ICP (point-to-plane)", icp_point_to_plane),
                  ("GICP", gicp),
                  ("FPFH + RANSAC", fpfh_ransac),
                  ("FGR", fgr)]


def run_ours(args, pairs_path, scans_dir):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "eval.json")
        cmd = [args.eadreg, "eval", "--pairs", pairs_path, "--scans", scans_dir,
               "--weights", args.weights, "--threads", "1", "--json", out]
        print("+", " ".join(cmd), file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True, stdout=sys.stderr)
        with open(out) as f:
            per_pair = json.load(f)["per_pair"]
    return {(p["src"], p["dst"]): p for p in per_pair}


def summarise(rows):
    """rows: list of dicts with rte, rre, ms (and maybe cpu_ms)."""
    ok = [r for r in rows if r["rte"] is not None and r["rre"] is not None
          and r["rte"] < SUCCESS_RTE_M and r["rre"] < SUCCESS_RRE_DEG]
    s = {"pairs": len(rows), "succeeded": len(ok),
         "recall": len(ok) / len(rows) if rows else float("nan"),
         "time_median_ms": float(np.median([r["ms"] for r in rows]))}
    cpu = [r["cpu_ms"] for r in rows if r.get("cpu_ms") is not None]
    s["cpu_median_ms"] = float(np.median(cpu)) if cpu else None
    for key in ("rte", "rre"):
        vals = np.array([r[key] for r in ok])
        # Population std (ddof=0) over the successful pairs only.
        s[key + "_mean"] = float(vals.mean()) if ok else None
        s[key + "_std"] = float(vals.std()) if ok else None
    return s


def fmt_pm(mean, std, digits):
    return "–" if mean is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_table(name, summaries):
    lines = [f"### {name}", "",
             "| Method | RTE (m) | RRE (deg) | Recall | Time (ms) | CPU time (ms) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for method in METHODS:
        s = summaries[method]
        cpu = "n/a (wall only)" if s["cpu_median_ms"] is None else f"{s['cpu_median_ms']:.1f}"
        lines.append(
            f"| {method} | {fmt_pm(s['rte_mean'], s['rte_std'], 3)} | "
            f"{fmt_pm(s['rre_mean'], s['rre_std'], 3)} | "
            f"{100 * s['recall']:.1f}% ({s['succeeded']}/{s['pairs']}) | "
            f"{s['time_median_ms']:.1f} | {cpu} |")
    ours = summaries["EADReg (ours)"]["time_median_ms"]
    lines.append("")
    for other in ("FPFH + RANSAC", "GICP"):
        ratio = summaries[other]["time_median_ms"] / ours
        lines.append(f"- Median time, {other} / ours: {ratio:.2f}× "
                     f"({'ours faster' if ratio > 1 else 'ours slower'})")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", nargs=3, action="append", required=True,
                    metavar=("NAME", "PAIRS", "SCANS"),
                    help="a data set: name, pair list, scan folder (repeatable)")
    ap.add_argument("--every", type=int, action="append",
                    help="per --dataset, in order: use every N-th pair (default 1)")
    ap.add_argument("--eadreg", default="build/lead/tools/cli/eadreg")
    ap.add_argument("--weights", default="models/eadreg.eadw")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="write per-pair results and summaries as JSON")
    args = ap.parse_args()
    every = args.every or []
    if len(every) > len(args.dataset):
        sys.exit("more --every than --dataset")
    every += [1] * (len(args.dataset) - len(every))

    report = {"open3d": o3d.__version__, "machine": platform.platform(),
              "cpus": os.cpu_count(), "datasets": []}
    tables = []
    for (name, pairs_path, scans_dir), step in zip(args.dataset, every):
        pairs = read_pairs(pairs_path)[::step]
        # eadreg eval reads a pair list: give it exactly the subset used here.
        with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
            for src, dst, T in pairs:
                f.write(f"{src} {dst} " + " ".join(repr(v) for v in T[:3, :].ravel()) + "\n")
            subset_path = f.name
        try:
            ours = run_ours(args, subset_path, scans_dir)
        finally:
            os.unlink(subset_path)

        rows = {m: [] for m in METHODS}
        for i, (src, dst, T_gt) in enumerate(pairs):
            src_xyz, dst_xyz = read_scan(scans_dir, src), read_scan(scans_dir, dst)
            for method, fn in OPEN3D_METHODS:
                rng = np.random.default_rng([args.seed, src, dst])
                wall0, cpu0 = time.perf_counter(), time.process_time()
                T_est = fn(src_xyz, dst_xyz, rng)
                wall1, cpu1 = time.perf_counter(), time.process_time()
                rte, rre = rte_rre(np.asarray(T_est), T_gt)
                rows[method].append({"src": src, "dst": dst, "rte": rte, "rre": rre,
                                     "ms": 1e3 * (wall1 - wall0),
                                     "cpu_ms": 1e3 * (cpu1 - cpu0)})
            p = ours[(src, dst)]
            rows["EADReg (ours)"].append({"src": src, "dst": dst, "rte": p["rte_m"],
                                          "rre": p["rre_deg"], "ms": p["ms"],
                                          "status": p["status"]})
            print(f"[{name}] {i + 1}/{len(pairs)} {src}->{dst}: " + ", ".join(
                f"{m} {rows[m][-1]['rte']} m/{rows[m][-1]['rre']} deg/{rows[m][-1]['ms']:.0f} ms"
                for m in METHODS), file=sys.stderr, flush=True)

        summaries = {m: summarise(rows[m]) for m in METHODS}
        tables.append(markdown_table(
            f"{name}: {len(pairs)} pairs ({pairs_path}"
            f"{'' if step == 1 else f', every {step}th pair from the first'})", summaries))
        report["datasets"].append({"name": name, "pairs": pairs_path, "scans": scans_dir,
                                   "every": step, "summaries": summaries, "per_pair": rows})
    print("\n\n".join(tables))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()

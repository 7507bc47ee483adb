#!/usr/bin/python3
"""Compares simulated HDL-64E scans with real KITTI scans (docs/simulator.md).

usage: /usr/bin/python3 scripts/sim_compare.py REAL_VELODYNE_DIR SIM_ROOT OUT_IMAGE_DIR

REAL_VELODYNE_DIR holds real .bin scans (e.g. ../shared/data/kitti00/sequences/00/velodyne);
SIM_ROOT is an eadreg-sim output root whose sequences are HDL-64E. Prints a
Markdown table of statistics and writes sim_bev.png, sim_range_hist.png and
sim_rings.png into OUT_IMAGE_DIR. Rings are recovered the same way for both
(each ring of a file starts facing forward: a new ring begins where the
azimuth wraps), so the ring statistics compare like with like.
"""
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

RANGE_BINS = np.array([0, 2, 4, 6, 8, 10, 12.5, 15, 20, 25, 30, 40, 50, 60, 80, 120])


def load(path):
    a = np.fromfile(path, dtype=np.float32)
    if a.size == 0 or a.size % 4:
        raise SystemExit(f"{path}: not a KITTI .bin file")
    return a.reshape(-1, 4)


def rings_of(points):
    az = np.arctan2(points[:, 1], points[:, 0])
    az = np.where(az < 0, az + 2 * np.pi, az)
    # A ring starts facing forward and turns counter-clockwise: a large drop
    # in azimuth between consecutive points starts the next ring.
    starts = np.concatenate([[0], np.nonzero(np.diff(az) < -np.pi)[0] + 1, [len(points)]])
    return [np.arange(starts[i], starts[i + 1]) for i in range(len(starts) - 1)]


def stats(files):
    counts, ranges, ring_counts, ring_elev, ground_frac, far_frac = [], [], [], [], [], []
    for f in files:
        p = load(f)
        r = np.linalg.norm(p[:, :3], axis=1)
        counts.append(len(p))
        ranges.append(r)
        rings = rings_of(p)
        ring_counts.append([len(x) for x in rings])
        el = np.degrees(np.arctan2(p[:, 2], np.linalg.norm(p[:, :2], axis=1)))
        ring_elev.append([float(np.median(el[x])) for x in rings if len(x) > 50])
        ground_frac.append(float(np.mean(p[:, 2] < -1.3)))
        far_frac.append(float(np.mean(r > 30.0)))
    return dict(counts=np.array(counts), ranges=np.concatenate(ranges), ring_counts=ring_counts,
                ring_elev=ring_elev, ground=np.array(ground_frac), far=np.array(far_frac))


def bev(ax, p, title):
    ax.scatter(p[:, 0], p[:, 1], s=0.25, c=np.clip(p[:, 2], -2.5, 2.0), cmap="viridis", linewidths=0, rasterized=True)
    ax.set_xlim(-40, 40)
    ax.set_ylim(-40, 40)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")


def main():
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    real_dir, sim_root, out_dir = sys.argv[1:]
    real_files = sorted(glob.glob(os.path.join(real_dir, "*.bin")))
    sim_files = sorted(glob.glob(os.path.join(sim_root, "sequences", "*", "velodyne", "*.bin")))
    if not real_files or not sim_files:
        raise SystemExit("no .bin files found")
    os.makedirs(out_dir, exist_ok=True)
    real, sim = stats(real_files), stats(sim_files)

    print(f"| | real KITTI 00 ({len(real_files)} scans) | simulated HDL-64E ({len(sim_files)} scans) |")
    print("|---|---|---|")
    for name, key in (("points per scan, mean", "mean"), ("points per scan, min", "min"), ("points per scan, max", "max")):
        print(f"| {name} | {getattr(real['counts'], key)():.0f} | {getattr(sim['counts'], key)():.0f} |")
    for q in (5, 25, 50, 75, 95):
        print(f"| range, {q}th percentile (m) | {np.percentile(real['ranges'], q):.1f} | {np.percentile(sim['ranges'], q):.1f} |")
    print(f"| points below the sensor by > 1.3 m (ground) | {100 * real['ground'].mean():.0f} % | {100 * sim['ground'].mean():.0f} % |")
    print(f"| points beyond 30 m | {100 * real['far'].mean():.1f} % | {100 * sim['far'].mean():.1f} % |")
    nr = [len(x) for x in real["ring_counts"]]
    ns = [len(x) for x in sim["ring_counts"]]
    print(f"| rings found (azimuth wraps + 1) | {np.median(nr):.0f} | {np.median(ns):.0f} |")
    rr = np.concatenate([np.array(x[1:-1]) for x in real["ring_counts"]])
    rs = np.concatenate([np.array(x[1:-1]) for x in sim["ring_counts"]])
    print(f"| points per full ring, median | {np.median(rr):.0f} | {np.median(rs):.0f} |")

    # Range histogram (fraction of points per metre).
    fig, ax = plt.subplots(figsize=(7, 3.6))
    widths = np.diff(RANGE_BINS)
    for data, label, color in ((real["ranges"], "real KITTI 00", "tab:blue"), (sim["ranges"], "simulated HDL-64E", "tab:orange")):
        h, _ = np.histogram(data, bins=RANGE_BINS)
        ax.step(RANGE_BINS[:-1], h / h.sum() / widths, where="post", label=label, color=color)
    ax.set_xscale("symlog", linthresh=10)
    ax.set_xlabel("range (m)")
    ax.set_ylabel("fraction of points per metre")
    ax.set_xlim(0, 120)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "sim_range_hist.png"), dpi=90)
    plt.close(fig)

    # Ring structure: points per ring and ring elevation, first scan of each.
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for st, label, color in ((real, "real KITTI 00", "tab:blue"), (sim, "simulated HDL-64E", "tab:orange")):
        rc = np.array([np.pad(np.array(x[:66], float), (0, max(0, 66 - len(x))), constant_values=np.nan) for x in st["ring_counts"]])
        ax[0].plot(np.nanmedian(rc, axis=0), label=label, color=color)
        el = st["ring_elev"][0]
        ax[1].plot(el, ".", label=label, color=color, ms=3)
    ax[0].set_xlabel("ring (file order, 0 = top beam)")
    ax[0].set_ylabel("points in ring (median over scans)")
    ax[1].set_xlabel("ring (file order)")
    ax[1].set_ylabel("median elevation (deg)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "sim_rings.png"), dpi=90)
    plt.close(fig)

    # Bird's-eye views side by side.
    fig, ax = plt.subplots(1, 2, figsize=(11, 5.6))
    bev(ax[0], load(real_files[0]), "real: KITTI 00 " + os.path.basename(real_files[0]))
    rel = os.path.relpath(sim_files[0], sim_root)
    bev(ax[1], load(sim_files[0]), "simulated HDL-64E: " + rel)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "sim_bev.png"), dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main()

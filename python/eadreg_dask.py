"""Registers a pair list on a Dask cluster and sums it up as `eadreg eval --json` does (docs/dask.md).

    python3 -m eadreg_dask --pairs FILE --scans DIR --json OUT [--scheduler ADDRESS] [--workers N]

Each worker loads the model once (a worker plugin, run again on a restarted worker), reads the two scans of
a pair itself and registers them with eadreg.align; the client gathers one entry per pair, with the keys and
values of `eadreg eval --json` (docs/eval-json.md). A task whose worker dies is run again on another one
(the scheduler's own rescheduling, up to `distributed.scheduler.allowed-failures` times); a pair whose scans
cannot be read or registered, or whose task fails for good, is an entry with status "error", not a failure
of the run.
"""
import argparse
import json
import math
import os
import sys

import distributed

import eadreg

PLUGIN_NAME = "eadreg-model"

# The per-pair fields of `eadreg eval --json` taken from the RegistrationResult, in its order.
RESULT_FIELDS_BEFORE_COARSE = ("coarse_k", "coarse_hypothesis")
RESULT_FIELDS_AFTER_COARSE = ("fine_confidence", "inlier_ratio", "structure_ratio", "target_structure_share",
                              "weak_direction_support", "symmetry_margin", "collapse_ratio", "mirror_gain", "dense_iterations",
                              "dense_converged", "scale")


class ModelPlugin(distributed.WorkerPlugin):
    """Loads the model once per worker: `weights` a path readable on the workers, or None for the embedded one."""

    def __init__(self, weights):
        self.weights = weights
        self.model = None

    def setup(self, worker):
        # As the CLI does: the nanny starts workers with MALLOC_TRIM_THRESHOLD_ set, which hands every
        # registration's work buffers back to the kernel (core/memory.hpp).
        eadreg.retain_freed_memory()
        self.model = eadreg.Model.load(self.weights) if self.weights else eadreg.embedded_model()


def find_scan(directory, frame):
    """DIR/NNNNNN.bin, .ply or .pcd, whichever exists (the CLI's find_scan, with its message)."""
    stem = os.path.join(directory, "%06d" % frame)
    for extension in (".bin", ".ply", ".pcd"):
        if os.path.exists(stem + extension):
            return stem + extension
    raise eadreg.FileError("%s.{bin,ply,pcd}: no scan for frame %d" % (stem, frame))


def register_pair(job, settings):
    """One pair on a worker: its `eadreg eval --json` entry, and its stage times (None for an error)."""
    source, target, T_gt = job
    model = distributed.get_worker().plugins[PLUGIN_NAME].model
    try:
        scans = [eadreg.read_points(find_scan(settings["scans"], frame), settings["vertical_angle_correction"],
                                    non_finite="drop_where_allowed") for frame in (source, target)]
        r = eadreg.align(scans[0][0], scans[1][0], model=model, preset=settings["preset"],
                         threads=settings["threads"], **settings["options"])
    except eadreg.Error as e:
        return {"src": source, "dst": target, "status": "error", "error": str(e), "success": False}, None
    rte, rre = eadreg.rte_rre(r.T_target_source, T_gt)
    coarse_rte, coarse_rre = eadreg.rte_rre(r.T_coarse, T_gt)
    entry = {"src": source, "dst": target, "rte_m": rte, "rre_deg": rre, "ms": r.total_ms, "status": r.status.name}
    entry.update((field, getattr(r, field)) for field in RESULT_FIELDS_BEFORE_COARSE)
    entry.update(coarse_rte_m=coarse_rte, coarse_rre_deg=coarse_rre)
    entry.update((field, getattr(r, field)) for field in RESULT_FIELDS_AFTER_COARSE)
    entry["dropped_non_finite"] = scans[0][1] + scans[1][1]
    entry["success"] = rte < settings["success_rte"] and rre < settings["success_rre"]
    return entry, r.stage_times


def submit_pairs(client, jobs, settings, weights=None):
    """Registers the model plugin and submits one task per (source, target, T_gt) job; returns the futures."""
    client.register_worker_plugin(ModelPlugin(weights), name=PLUGIN_NAME)
    # pure=False: a pair listed twice, or submitted again, is registered again, as the CLI does.
    return [client.submit(register_pair, job, settings, pure=False) for job in jobs]


def median(values):
    ordered = sorted(values)
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])


def finite_or_none(value):
    return value if isinstance(value, bool) or not isinstance(value, float) or math.isfinite(value) else None


def summary_table(outcomes):
    """The `eadreg eval --json` object of (entry, stage_times) outcomes in pair-list order."""
    registered = [entry for entry, _ in outcomes if entry["status"] != "error"]
    nan = float("nan")
    if registered:
        s = eadreg.summarize([(e["rte_m"], e["rre_deg"], e["success"], e["ms"]) for e in registered])
    else:
        s = dict.fromkeys(("rte_mean_m", "rte_std_m", "rre_mean_deg", "rre_std_deg", "time_median_ms", "time_mean_ms"), nan)
        s["succeeded"] = 0
    stage_ms = {}
    for _, stages in outcomes:
        for stage, ms in (stages or {}).items():
            stage_ms.setdefault(stage, []).append(ms)
    table = {"pairs": len(outcomes), "succeeded": s["succeeded"], "recall": s["succeeded"] / len(outcomes),
             "errors": len(outcomes) - len(registered)}
    for key in ("rte_mean_m", "rte_std_m", "rre_mean_deg", "rre_std_deg", "time_median_ms", "time_mean_ms"):
        table[key] = finite_or_none(s[key])
    table["stage_median_ms"] = {stage: median(v) for stage, v in sorted(stage_ms.items())}
    table["per_pair"] = [{k: finite_or_none(v) for k, v in entry.items()} for entry, _ in outcomes]
    return table


def gather_outcomes(futures, jobs):
    """The (entry, stage_times) of every pair, in order; a task that failed for good (an unexpected exception,
    or more workers lost while running it than the scheduler allows) is the pair's error entry, not the run's."""
    distributed.wait(futures)
    outcomes = []
    for future, (source, target, _) in zip(futures, jobs):
        try:
            outcomes.append(future.result())
        except Exception as e:  # noqa: BLE001 - whatever ended the task is the pair's message
            entry = {"src": source, "dst": target, "status": "error", "error": "%s: %s" % (type(e).__name__, e),
                     "success": False}
            outcomes.append((entry, None))
    return outcomes


def evaluate(client, jobs, settings, weights=None):
    """Registers every job on the client's cluster and returns the `eadreg eval --json` table."""
    return summary_table(gather_outcomes(submit_pairs(client, jobs, settings, weights), jobs))


def pair_settings(scans, preset="kitti", threads=1, options=None, vertical_angle_correction=0.0, success_rte=2.0,
                  success_rre=5.0):
    """What every task needs besides its pair: the scan directory (as the workers see it), align()'s preset, threads
    and keywords, the scans' vertical angle correction and the success thresholds. Checked here, before any work."""
    options = dict(options or {})
    eadreg.options(preset, threads=threads, **options)
    return {"scans": scans, "preset": preset, "threads": threads, "options": options,
            "vertical_angle_correction": vertical_angle_correction, "success_rte": success_rte,
            "success_rre": success_rre}


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python3 -m eadreg_dask", description=__doc__.split("\n")[0])
    parser.add_argument("--pairs", required=True, help="pair list, as `eadreg eval --pairs` reads it")
    parser.add_argument("--scans", required=True, help="directory of NNNNNN.bin/.ply/.pcd scans, as seen by the workers")
    parser.add_argument("--json", required=True, help="output: the `eadreg eval --json` table")
    parser.add_argument("--scheduler", help="address of a running scheduler (tcp://HOST:8786); default: a local cluster")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (2; not with --scheduler)")
    parser.add_argument("--weights", help="model file, readable on every worker (default: the embedded model)")
    parser.add_argument("--preset", default="kitti", choices=("kitti", "paper", "odometry"))
    parser.add_argument("--threads", type=int, default=1, help="threads per registration (1)")
    parser.add_argument("--options", default="{}", help='further align() keywords as a JSON object, e.g. \'{"coarse_k": 8}\'')
    parser.add_argument("--limit", type=int, default=0, help="only the first N pairs (0: all)")
    parser.add_argument("--vertical-angle-correction", type=float, default=0.0, help="degrees (KITTI's own scans: 0.205)")
    parser.add_argument("--success-rte", type=float, default=2.0, help="a pair succeeds below this RTE (m) ...")
    parser.add_argument("--success-rre", type=float, default=5.0, help="... and this RRE (degrees)")
    args = parser.parse_args(argv)
    if args.workers < 1 or args.threads < 1 or args.limit < 0:
        parser.error("--workers and --threads must be >= 1, --limit >= 0")
    try:
        options = json.loads(args.options)
    except ValueError as e:
        parser.error("--options: %s" % e)
    if not isinstance(options, dict):
        parser.error("--options: expected a JSON object")
    args.options = options
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    jobs = [(source, target, T) for source, target, T in eadreg.read_pair_list(args.pairs)]
    if args.limit:
        jobs = jobs[:args.limit]
    if not jobs:
        raise SystemExit("eadreg_dask: no pairs in %s" % args.pairs)
    settings = pair_settings(args.scans, args.preset, args.threads, args.options, args.vertical_angle_correction,
                             args.success_rte, args.success_rre)
    with open(args.json, "w") as out:  # opened first: a bad path fails at once
        if args.scheduler:
            with distributed.Client(args.scheduler) as client:
                table = evaluate(client, jobs, settings, args.weights)
        else:
            with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                          dashboard_address=None) as cluster, distributed.Client(cluster) as client:
                table = evaluate(client, jobs, settings, args.weights)
        json.dump(table, out)
        out.write("\n")
    print("pairs %d, succeeded %d, recall %.1f%%, errors %d, time median %s ms" % (
        table["pairs"], table["succeeded"], 100 * table["recall"], table["errors"], table["time_median_ms"]))
    for entry in table["per_pair"]:
        if entry["status"] == "error":
            print("  %d -> %d: %s" % (entry["src"], entry["dst"], entry["error"]), file=sys.stderr)
    return 1 if table["errors"] else 0


if __name__ == "__main__":
    # The tasks must name the module, not __main__, for the workers to import it.
    import eadreg_dask
    sys.exit(eadreg_dask.main())

"""Times eadreg.align against the C++ call on one pair (docs/python.md).

    cmake --build build/p --target eadreg_time_align_cpp eadreg_python -j1
    PYTHONPATH=build/p/python /usr/bin/python3 python/tests/time_align.py \
        --cpp build/p/python/eadreg_time_align_cpp --model models/eadreg.eadw SRC TGT [--runs 9]

Each run is a fresh process on each side, interleaved (C++, Python, C++,
...), one thread, the kitti preset. The C++ program (time_align_cpp.cpp)
reads the files with eadreg::io::read_point_cloud and times
eadreg::align(source.xyz, target.xyz, {model}) with std::chrono::steady_clock;
the Python process reads them with eadreg.read_points and times
eadreg.align with time.perf_counter (the whole call: argument checks, the
GIL release, the pipeline, the result object). Both also report the
pipeline's own total_ms. Not run by ctest (it needs real data).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

PYTHON_RUN = r"""
import json, sys, time
import eadreg
source, target = eadreg.read_points(sys.argv[1]), eadreg.read_points(sys.argv[2])
model = eadreg.Model.load(sys.argv[3])
start = time.perf_counter()
r = eadreg.align(source, target, model=model, threads=1)
wall_ms = 1000.0 * (time.perf_counter() - start)
print(json.dumps({"status": r.status.name, "wall_ms": wall_ms, "total_ms": r.total_ms,
                  "T": r.T_target_source.ravel().tolist()}))
"""


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("source")
    parser.add_argument("target")
    parser.add_argument("--cpp", required=True, help="eadreg_time_align_cpp")
    parser.add_argument("--model", required=True)
    parser.add_argument("--runs", type=int, default=9)
    args = parser.parse_args()
    runs = {"cpp": [], "py": []}
    for _ in range(args.runs):
        cpp = json.loads(subprocess.run([args.cpp, args.source, args.target, args.model],
                                        capture_output=True, text=True, check=True).stdout)
        py = json.loads(subprocess.run([sys.executable, "-c", PYTHON_RUN, args.source, args.target, args.model],
                                       capture_output=True, text=True, check=True, env=os.environ).stdout)
        if max(abs(a - b) for a, b in zip(py["T"], cpp["T"])) > 1e-12 or py["status"] != cpp["status"]:
            sys.exit("the Python answer differs from the C++ one")
        runs["cpp"].append(cpp)
        runs["py"].append(py)
        print("C++ eadreg::align %.1f ms (total_ms %.1f), Python eadreg.align %.1f ms (total_ms %.1f), status %s" %
              (cpp["wall_ms"], cpp["total_ms"], py["wall_ms"], py["total_ms"], py["status"]))
    median = {(side, key): statistics.median(r[key] for r in runs[side]) for side in runs for key in ("wall_ms", "total_ms")}
    c, p = median[("cpp", "wall_ms")], median[("py", "wall_ms")]
    print("median of %d: C++ eadreg::align %.1f ms, Python eadreg.align %.1f ms (%+.1f%%); total_ms %.1f vs %.1f" %
          (args.runs, c, p, 100.0 * (p / c - 1.0), median[("cpp", "total_ms")], median[("py", "total_ms")]))


if __name__ == "__main__":
    main()

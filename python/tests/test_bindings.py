"""Tests of the eadreg Python module, run by ctest (python/CMakeLists.txt).

    test_bindings.py GROUP --data DIR --cli EADREG --model FILE.eadw

GROUP is one of matches_cpp, bad_inputs, threads, api, option_reader. DIR
holds the simulated HDL-64E sequence written by eadreg-sim (pair 0 -> 10 in
DIR/pairs/00.txt); EADREG is the CLI, whose `register --json` gives the
C++ answer. option_reader (also part of bad_inputs) needs none of the three:
scripts/sanitize.sh runs it under ASan. Plain asserts: no pytest needed.
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

import eadreg

TOLERANCE = 1e-12  # Python vs the C++ call on the same files


def load_pair(data):
    velodyne = os.path.join(data, "sequences", "00", "velodyne")
    with open(os.path.join(data, "pairs", "00.txt")) as f:
        fields = f.readline().split()
    source, target = int(fields[0]), int(fields[1])
    T_gt = np.eye(4)
    T_gt[:3, :] = np.array([float(v) for v in fields[2:14]]).reshape(3, 4)
    paths = [os.path.join(velodyne, "%06d.bin" % i) for i in (source, target)]
    return paths[0], paths[1], T_gt


def cli_register(cli, source_path, target_path, model_path, extra=()):
    run = subprocess.run([cli, "register", source_path, target_path, "--weights", model_path, "--json", *extra],
                         capture_output=True, text=True, timeout=240)
    assert run.returncode in (0, 1), "eadreg register failed: %s" % run.stderr
    return json.loads(run.stdout)


def write_organized_pcd(path, points, height):
    """POINTS (N x 3) as a binary organized PCD of HEIGHT rows, padded with NaN points (PCL's missing returns,
    one after every 7th point and at the end); returns the number of NaN points."""
    rows = []
    for i, p in enumerate(points):
        rows.append(p)
        if i % 7 == 0:
            rows.append([np.nan] * 3)
    while len(rows) % height:
        rows.append([np.nan, 0.0, np.nan])
    width = len(rows) // height
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH %d\nHEIGHT %d\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA binary\n" % (width, height, len(rows)))
    with open(path, "wb") as f:
        f.write(header.encode() + np.array(rows, "<f4").tobytes())
    return len(rows) - len(points)


def assert_same_as_cli(r, expected, what):
    assert r.status.name == expected["status"], "%s: status %s, C++ %s" % (what, r.status.name, expected["status"])
    T_cpp = np.array(expected["T_target_source"]).reshape(4, 4)
    diff = np.abs(r.T_target_source - T_cpp).max()
    assert diff <= TOLERANCE, "%s: T differs from the C++ call by %g" % (what, diff)
    for field in ("coarse_confidence", "fine_confidence", "inlier_ratio", "structure_ratio"):
        assert abs(getattr(r, field) - expected[field]) <= TOLERANCE, \
            "%s: %s %r, C++ %r" % (what, field, getattr(r, field), expected[field])
    for field in ("coarse_k", "coarse_hypothesis", "dense_iterations", "dense_converged"):
        assert getattr(r, field) == expected[field], "%s: %s differs" % (what, field)
    assert list(r.stage_times) == list(expected["stage_ms"]), "%s: stages differ" % what


def expect_raises(exception, call, fragment=""):
    try:
        call()
    except exception as e:
        assert fragment in str(e), "expected %r in the message, found %r" % (fragment, str(e))
        return e
    except Exception as e:  # noqa: BLE001 - report what was raised instead
        raise AssertionError("expected %s, %s raised %s: %s" % (exception.__name__, call, type(e).__name__, e))
    raise AssertionError("expected %s, nothing raised" % exception.__name__)


# Too few points to register: align() reads its options, then returns at once.
TINY = np.random.default_rng(1).uniform(-10, 10, (50, 3))


def read_option(name, make_value):
    """What options() reads for NAME from make_value() (a factory: a generator is read once)."""
    return eadreg.options("kitti", **{name: make_value()})[name]


def align_with_option(name, make_value):
    r = eadreg.align(TINY, TINY, **{name: make_value()})
    assert r.status == eadreg.Status.too_few_points, "%s: %s" % (name, r.status)


def iterable_forms(values):
    """VALUES as every iterable the sequence options take, each a factory."""
    return {"list": lambda: list(values), "tuple": lambda: tuple(values), "numpy": lambda: np.array(values),
            "generator": lambda: (v for v in values), "numpy scalars": lambda: list(np.array(values))}


def check_option_reader():
    """Sequence options from lists, tuples, 1-D numpy arrays, ranges and generators (whose items, numpy
    scalars and ints beyond CPython's small-int cache, are new objects); numpy scalars for scalar options;
    bad values refused with an exception naming the option, by align() and options() alike."""
    levels = [512, 700]
    radii = [0.5, 1.25]  # exact in float32
    sequences = [("levels", form, make, levels) for form, make in iterable_forms(levels).items()]
    sequences += [("levels", "range", lambda: range(512, 514), [512, 513]),
                  ("levels", "int32 array", lambda: np.array(levels, np.int32), levels),
                  ("levels", "uint16 array", lambda: np.array(levels, np.uint16), levels)]
    sequences += [("descriptor_radii", form, make, radii) for form, make in iterable_forms(radii).items()]
    sequences += [("descriptor_radii", "range", lambda: range(1, 3), [1.0, 2.0]),
                  ("descriptor_radii", "float32 array", lambda: np.array(radii, np.float32), radii),
                  ("descriptor_radii", "int array", lambda: np.array([1, 2]), [1.0, 2.0]),
                  ("descriptor_radii", "numpy scalar", lambda: np.float32(0.5), [0.5])]
    for name, form, make, _ in sequences:  # first through align(): the call a user makes
        align_with_option(name, make)
    for name, form, make, expected in sequences:
        got = read_option(name, make)
        assert got == expected, "%s from a %s: read %r, expected %r" % (name, form, got, expected)

    # Numpy scalars wherever Python ints / floats / bools are taken.
    for name, value in eadreg.options("kitti").items():
        if isinstance(value, bool):
            scalars = [np.bool_(not value)]
        elif isinstance(value, int):
            scalars = [np.int64(value), np.int32(value), np.uint16(value)]
        elif isinstance(value, float):
            scalars = [np.float64(value), np.float32(value), np.int64(round(value))]  # ints are numbers
        else:
            continue  # strings, lists (above), None
        for scalar in scalars:
            got = read_option(name, lambda: scalar)
            assert type(got) is type(value) and math.isclose(got, scalar, rel_tol=1e-6), \
                "%s=%r read as %r" % (name, scalar, got)
            align_with_option(name, lambda: scalar)
    assert read_option("detector_sigma_power", lambda: np.float32(4.0)) == 4.0
    assert read_option("scale", lambda: np.float64(2.0)) == 2.0

    bad = [("levels", "512,512", TypeError), ("levels", b"512", TypeError), ("levels", 512, TypeError),
           ("levels", [[512], [512]], TypeError), ("levels", np.array([[512, 512], [512, 512]]), ValueError),
           ("levels", np.array(512), ValueError), ("levels", np.array([512.0, 600.0]), TypeError),
           ("levels", [True, 512], TypeError), ("levels", np.array([True, True]), TypeError),
           ("levels", {512, 600}, TypeError), ("levels", {512: 1, 600: 2}, TypeError),
           ("levels", lambda: (v for v in []), ValueError), ("levels", [10 ** 30, 512], ValueError),
           ("levels", np.array([512, 0]), ValueError), ("levels", ["512", "512"], TypeError),
           ("descriptor_radii", "0.5", TypeError), ("descriptor_radii", [[0.5]], TypeError),
           ("descriptor_radii", np.array([[0.5, 1.0]]), ValueError), ("descriptor_radii", [float("nan")], ValueError),
           ("descriptor_radii", np.array([0.5, np.nan]), ValueError), ("descriptor_radii", np.array([np.inf]), ValueError),
           ("descriptor_radii", lambda: (r for r in [0.5, float("nan")]), ValueError), ("descriptor_radii", [], ValueError),
           ("descriptor_radii", [10 ** 400], ValueError), ("descriptor_radii", np.float64(np.nan), ValueError),
           ("descriptor_radii", [True], TypeError), ("descriptor_radii", None, TypeError),
           ("coarse_k", np.float64(3.0), TypeError), ("coarse_k", np.bool_(True), TypeError),
           ("coarse_k", np.array([3]), TypeError), ("seed", np.uint64(2 ** 64 - 1), ValueError),
           ("ground_band_m", np.array([1.0]), TypeError), ("ground_band_m", np.float64(np.nan), ValueError),
           ("ground_band_m", np.bool_(True), TypeError), ("ground_band_m", 10 ** 400, ValueError),
           ("use_gmm", np.int64(1), TypeError), ("threads", np.float32(2.0), TypeError)]
    for name, value, exception in bad:
        make = value if callable(value) else lambda: value  # a generator's factory: a fresh one per call
        for call in (read_option, align_with_option):
            expect_raises(exception, lambda: call(name, make), name)


def test_matches_cpp(args):
    source_path, target_path, T_gt = load_pair(args.data)
    source, target = eadreg.read_points(source_path), eadreg.read_points(target_path)
    model = eadreg.Model.load(args.model)

    r = eadreg.align(source, target, model=model)
    assert r.ok, "the simulated pair did not register: %s %s" % (r.status, r.message)
    assert_same_as_cli(r, cli_register(args.cli, source_path, target_path, args.model), "kitti preset")
    rte, rre = eadreg.rte_rre(r.T_target_source, T_gt)
    assert rte < 0.2 and rre < 0.5, "ok but wrong: RTE %.3f m, RRE %.3f deg" % (rte, rre)

    # Any dtype and memory order gives the same answer: float64 Fortran order,
    # a strided view of an N x 4 array, and a negative-stride view (copied).
    source_f64 = np.asfortranarray(source.astype(np.float64))
    target_n4 = np.concatenate([target, np.ones((len(target), 1), np.float32)], axis=1)[:, :3]
    assert not target_n4.flags.c_contiguous
    r_views = eadreg.align(source_f64, target_n4, model=model)
    assert np.array_equal(r_views.T_target_source, r.T_target_source), "another memory order changed the answer"
    reversed_source = np.ascontiguousarray(source[::-1])[::-1]
    assert reversed_source.strides[0] < 0
    r_reversed = eadreg.align(reversed_source, target, model=model)
    assert np.array_equal(r_reversed.T_target_source, r.T_target_source), "a negative-stride view changed the answer"

    # An organized PCD padded with NaN: the CLI drops the NaN points (io::NonFinite::drop_where_allowed),
    # read_points does with that policy, and both register what the .bin registers.
    with tempfile.TemporaryDirectory() as tmp:
        organized_path = os.path.join(tmp, "organized.pcd")
        padding = write_organized_pcd(organized_path, source, 64)
        organized, dropped = eadreg.read_points(organized_path, non_finite="drop_where_allowed")
        assert dropped == padding and np.array_equal(organized, source), (dropped, padding, organized.shape)
        expected = cli_register(args.cli, organized_path, target_path, args.model)
        assert expected["source_dropped_non_finite"] == padding, expected["source_dropped_non_finite"]
        r_organized = eadreg.align(organized, target, model=model)
        assert_same_as_cli(r_organized, expected, "organized PCD")
        assert np.array_equal(r_organized.T_target_source, r.T_target_source), "the PCD registered unlike the .bin"

    # Keyword options reach the pipeline as the CLI's flags do.
    r_paper = eadreg.align(source, target, model=model, preset="paper", seed=3, gmm_components=6)
    assert_same_as_cli(r_paper, cli_register(args.cli, source_path, target_path, args.model,
                                             ["--preset", "paper", "--seed", "3", "--clusters", "6"]), "paper preset")


def test_bad_inputs(args):
    source_path, target_path, _ = load_pair(args.data)
    good = eadreg.read_points(source_path)
    model = eadreg.Model.load(args.model)
    align = lambda s, t=good, **kw: eadreg.align(s, t, model=model, **kw)  # noqa: E731

    # Shapes, emptiness and non-finite values: ValueError (eadreg.InvalidArgument).
    for bad, fragment in ((good[:, :2], "found shape %d x 2" % len(good)), (good.reshape(-1), "N x 3"),
                          (good[:, :, None], "N x 3"), (np.zeros((0, 3)), "empty")):
        e = expect_raises(ValueError, lambda: align(bad), fragment)
        assert isinstance(e, eadreg.InvalidArgument) and isinstance(e, eadreg.Error)
        expect_raises(ValueError, lambda: align(good, bad), "target")
    for value in (np.nan, np.inf, -np.inf):
        bad = good.astype(np.float64)
        bad[17, 1] = value
        expect_raises(eadreg.InvalidArgument, lambda: align(bad), "point 17 has a NaN or infinite coordinate")
        expect_raises(ValueError, lambda: align(good, bad), "target")
    bad = good.astype(np.float64)
    bad[3, 0] = 1e300  # finite in double, Inf in float
    expect_raises(ValueError, lambda: align(bad), "point 3")

    # Types: TypeError.
    expect_raises(TypeError, lambda: align(good.astype(np.int32)), "float32 or float64")
    expect_raises(TypeError, lambda: align(good.tolist()), "numpy array")

    # Options.
    expect_raises(ValueError, lambda: align(good, preset="fast"), "'kitti'")
    expect_raises(ValueError, lambda: align(good, threads=0), "threads")
    expect_raises(TypeError, lambda: align(good, bogus=1), "unexpected keyword argument 'bogus'")
    expect_raises(TypeError, lambda: align(good, coarse_k=2.5), "coarse_k: expected an integer")
    expect_raises(ValueError, lambda: align(good, coarse_k=-1), "coarse_k")
    expect_raises(TypeError, lambda: align(good, use_gmm=1), "use_gmm: expected True or False")
    expect_raises(ValueError, lambda: align(good, levels=[256]), "levels")
    expect_raises(ValueError, lambda: align(good, descriptor_radii=[float("nan")]), "descriptor_radii")
    expect_raises(TypeError, lambda: eadreg.align(good, good, model="model.eadw"))
    check_option_reader()

    # Files: FileError (an OSError) when unreadable, FormatError (a ValueError) when malformed.
    with tempfile.TemporaryDirectory() as tmp:
        missing = os.path.join(tmp, "missing")
        e = expect_raises(OSError, lambda: eadreg.Model.load(missing + ".eadw"), "cannot open")
        assert isinstance(e, eadreg.FileError) and isinstance(e, eadreg.Error)
        expect_raises(eadreg.FileError, lambda: eadreg.read_points(missing + ".bin"), "cannot open")
        garbage = os.path.join(tmp, "garbage.eadw")
        with open(garbage, "wb") as f:
            f.write(b"not a model" * 10)
        e = expect_raises(ValueError, lambda: eadreg.Model.load(garbage), "garbage.eadw")
        assert isinstance(e, eadreg.FormatError)
        truncated = os.path.join(tmp, "truncated.bin")
        with open(truncated, "wb") as f:
            f.write(b"\0" * 1000)
        expect_raises(eadreg.FormatError, lambda: eadreg.read_points(truncated), "not a multiple of 16")
        expect_raises(ValueError, lambda: eadreg.read_points(os.path.join(tmp, "cloud.txt")), "extension")

    # Metrics.
    expect_raises(ValueError, lambda: eadreg.rte_rre(np.eye(3), np.eye(4)), "4 x 4")
    nan_T = np.eye(4)
    nan_T[0, 3] = np.nan
    expect_raises(ValueError, lambda: eadreg.rte_rre(nan_T, np.eye(4)), "NaN")


def test_threads(args):
    source_path, target_path, _ = load_pair(args.data)
    source, target = eadreg.read_points(source_path), eadreg.read_points(target_path)
    model = eadreg.Model.load(args.model)
    pairs = [(source, target), (target, source)]
    serial = [eadreg.align(s, t, model=model) for s, t in pairs]

    results = [None, None]
    spans = [None, None]

    def work(i):
        start = time.perf_counter()
        results[i] = eadreg.align(*pairs[i], model=model)
        spans[i] = (start, time.perf_counter())

    workers = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for w in workers:
        w.start()
    # While the GIL is released, this thread keeps running during align().
    ticks = []
    while any(w.is_alive() for w in workers):
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    for w in workers:
        w.join()
    for i in range(2):
        assert results[i] is not None, "thread %d raised" % i
        assert results[i].status == serial[i].status
        assert np.array_equal(results[i].T_target_source, serial[i].T_target_source), \
            "pair %d: two threads at once gave another answer than one" % i
        assert results[i].inlier_ratio == serial[i].inlier_ratio
    start, end = spans[0]
    middle = [t for t in ticks if start + 0.25 * (end - start) < t < end - 0.25 * (end - start)]
    assert len(middle) >= 10, "the main thread ran %d times during the middle of align(): is the GIL held?" % len(middle)


def check_read_points_non_finite(raw):
    """read_points' non_finite: NaN padding of an organized PCD rejected by default, dropped and counted on
    request; NaN in a .bin dropped by 'drop' only; the count returned only where points may be dropped."""
    with tempfile.TemporaryDirectory() as tmp:
        pcd = os.path.join(tmp, "organized.pcd")
        finite = raw[:40]
        padding = write_organized_pcd(pcd, finite, 4)
        assert padding > 0
        expect_raises(eadreg.FormatError, lambda: eadreg.read_points(pcd), "NaN")
        expect_raises(eadreg.FormatError, lambda: eadreg.read_points(pcd, non_finite="reject"), "NaN")
        for policy in ("drop", "drop_where_allowed"):
            points, dropped = eadreg.read_points(pcd, non_finite=policy)
            assert dropped == padding and np.array_equal(points, finite), (policy, dropped, padding)
            assert points.dtype == np.float32 and points.flags.c_contiguous
        raised, _ = eadreg.read_points(pcd, 0.205, non_finite="drop")
        assert raised.shape == finite.shape and not np.array_equal(raised, finite)

        bin_path = os.path.join(tmp, "nan.bin")
        with_intensity = np.concatenate([finite, np.zeros((len(finite), 1), np.float32)], axis=1)
        with_intensity[5, 2] = np.nan
        with_intensity.astype("<f4").tofile(bin_path)
        points, dropped = eadreg.read_points(bin_path, non_finite="drop")
        assert dropped == 1 and np.array_equal(points, np.delete(finite, 5, axis=0))
        expect_raises(eadreg.FormatError, lambda: eadreg.read_points(bin_path, non_finite="drop_where_allowed"), "NaN")
        expect_raises(ValueError, lambda: eadreg.read_points(pcd, non_finite="skip"), "non_finite")
        expect_raises(TypeError, lambda: eadreg.read_points(pcd, non_finite=None), "non_finite")
        expect_raises(TypeError, lambda: eadreg.read_points(pcd, 0.0, "drop"))  # keyword-only


def test_api(args):
    source_path, target_path, T_gt = load_pair(args.data)
    source = eadreg.read_points(source_path)
    raw = np.fromfile(source_path, dtype="<f4").reshape(-1, 4)[:, :3]
    assert source.dtype == np.float32 and source.shape == raw.shape and source.flags.c_contiguous
    assert np.array_equal(source, raw), "read_points differs from the raw .bin"
    raised = eadreg.read_points(source_path, vertical_angle_correction=0.205)
    horizontal = np.hypot(raw[:, 0], raw[:, 1])
    far = horizontal > 1.0
    elevation = lambda p: np.arctan2(p[far, 2], np.hypot(p[far, 0], p[far, 1]))
    assert np.allclose(np.degrees(elevation(raised) - elevation(raw)), 0.205, atol=1e-3), "vertical_angle_correction"
    expect_raises(ValueError, lambda: eadreg.read_points(source_path, vertical_angle_correction=30.0), "vertical_angle_correction")
    check_read_points_non_finite(raw)

    model = eadreg.embedded_model()
    assert len(model.levels) >= 2 and model.descriptor_type == "learned" and model.coarse_k > 0
    assert eadreg.Model.load(args.model).levels

    # The default model is the embedded one.
    r = eadreg.align(source, eadreg.read_points(target_path))
    assert r.ok and r.status == eadreg.Status.ok and r.message == "", r.message
    rte, rre = eadreg.rte_rre(r.T_target_source, T_gt)
    assert rte < 0.2 and rre < 0.5, "embedded model: RTE %.3f m, RRE %.3f deg" % (rte, rre)
    T = r.T_target_source
    assert T.shape == (4, 4) and T.dtype == np.float64 and np.array_equal(T[3], [0, 0, 0, 1])
    assert r.T_coarse.shape == (4, 4) and all(S.shape == (4, 4) for S in r.T_fine_steps) and r.T_fine_steps
    assert list(r.stage_times)[0] == "preprocess" and all(ms >= 0 for ms in r.stage_times.values())
    assert r.total_ms >= sum(r.stage_times.values()) * 0.99
    assert 0 < r.inlier_ratio <= 1 and 0 < r.structure_ratio <= 1 and 0 < r.weak_direction_support <= 1
    assert 0 < r.target_structure_share <= 1
    assert -1 <= r.mirror_gain < 0  # a right answer's mirror image is worse supported
    assert r.scale == 1.0, r.scale  # an outdoor pair runs at its own size
    assert 0 < r.coarse_confidence <= 1 and r.source_points > 0 and r.target_kept > 0

    # The allocator setting takes effect (Debian's glibc) and changes no answer.
    assert eadreg.retain_freed_memory() is True
    again = eadreg.align(source, eadreg.read_points(target_path))
    assert np.array_equal(again.T_target_source, r.T_target_source)

    # A cloud too small to register is a status, not an exception.
    tiny = np.random.default_rng(1).uniform(-10, 10, (50, 3))
    small = eadreg.align(tiny, tiny, model=model)
    assert small.status == eadreg.Status.too_few_points and not small.ok and "at least" in small.message
    assert [s for s in eadreg.Status.__members__] == ["ok", "too_few_points", "degenerate", "low_confidence", "ambiguous"]

    # Metrics against hand-computed values.
    assert eadreg.rte_rre(np.eye(4), np.eye(4)) == (0.0, 0.0)
    shifted = np.eye(4)
    shifted[:3, 3] = [3, 4, 0]
    yaw = np.eye(4)
    yaw[:2, :2] = [[0, -1], [1, 0]]
    rte, rre = eadreg.rte_rre(shifted @ yaw, np.eye(4))
    assert math.isclose(rte, 5.0) and math.isclose(rre, 90.0)

    # options(): every keyword align() takes, with the preset's values.
    kitti, paper = eadreg.options("kitti"), eadreg.options("paper")
    assert kitti["levels"] == [1024, 1024] and paper["levels"] == []
    assert kitti["dense_refinement"] and not paper["dense_refinement"] and kitti["threads"] == 1
    assert kitti["icp_target_points"] == 8192, kitti["icp_target_points"]
    assert kitti["icp_normals"] == "voxels" and kitti["icp_normal_voxels"] == 8, (kitti["icp_normals"], kitti["icp_normal_voxels"])
    assert kitti["scale"] == "auto" and kitti["min_scene_std_m"] == 6.0, (kitti["scale"], kitti["min_scene_std_m"])
    assert kitti["max_tilt_deg"] == 90.0, kitti["max_tilt_deg"]
    assert kitti["detector_sigma_power"] is None, kitti["detector_sigma_power"]  # the model's
    for name, bad in [("scale", "half"), ("scale", 0.0), ("scale", float("nan")), ("icp_normals", "planes"), ("icp_normals", 3),
                      ("max_tilt_deg", 181.0), ("detector_sigma_power", 0.0), ("detector_sigma_power", "4")]:
        try:
            eadreg.align(tiny, tiny, model=model, **{name: bad})
        except (ValueError, TypeError) as e:
            assert name in str(e), e
        else:
            raise AssertionError("%s=%r was accepted" % (name, bad))
    for name in kitti:
        if name != "threads":
            eadreg.align(tiny, tiny, model=model, **{name: kitti[name]})  # accepted (too few points: fast)


def main():
    tests = {"matches_cpp": test_matches_cpp, "bad_inputs": test_bad_inputs, "threads": test_threads, "api": test_api,
             "option_reader": lambda args: check_option_reader()}
    parser = argparse.ArgumentParser()
    parser.add_argument("group", choices=sorted(tests))
    parser.add_argument("--data")
    parser.add_argument("--cli")
    parser.add_argument("--model")
    args = parser.parse_args()
    if args.group != "option_reader" and not (args.data and args.cli and args.model):
        parser.error("%s needs --data, --cli and --model" % args.group)
    start = time.perf_counter()
    tests[args.group](args)
    print("python_%s: passed in %.1f s" % (args.group, time.perf_counter() - start))


if __name__ == "__main__":
    sys.exit(main())

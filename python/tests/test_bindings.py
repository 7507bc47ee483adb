"""Tests of the eadreg Python module, run by ctest (python/CMakeLists.txt).

    test_bindings.py GROUP --data DIR --sequence DIR --cli EADREG --frames-cpp PROGRAM --model FILE.eadw

GROUP is one of matches_cpp, bad_inputs, threads, api, frames, odometry, dask, option_reader. --data holds
the simulated HDL-64E pair written by eadreg-sim (pair 0 -> 10 in DIR/pairs/00.txt), --sequence the
simulated 100-frame VLP-16 sequence (odometry, dask); EADREG is the CLI, whose `register --json`,
`odometry` and `eval --json` give the C++ answers, PROGRAM python/tests/register_frames_cpp.cpp (frames).
option_reader (also part of bad_inputs) needs none of them: scripts/sanitize.sh runs it under ASan.
Plain asserts: no pytest needed.
"""
import argparse
import json
import math
import os
import pickle
import shutil
import signal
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
            scalars = [np.float64(value), np.float32(value)]
            scalars += [np.int64(value)] if value == round(value) else []  # ints are numbers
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


# The flat keywords scripts use (derived names and aliases); each must be accepted.
FLAT_KEYWORDS = ["coarse_k", "fine_k", "sampling_steps", "gmm_components", "seed", "levels", "descriptor_radii",
                    "detector_sigma_power", "only_coarse", "use_gmm", "mask_ground", "ground_band_m", "use_consistency",
                    "dense_refinement", "coarse_cliques", "coarse_hypotheses", "coarse_support_gate_m", "retry_coarse_k",
                    "min_consistent", "icp_normal_radius", "icp_normal_neighbours", "icp_normals", "icp_normal_voxel",
                    "icp_normal_voxels", "icp_normal_min_spread", "scale", "min_scene_std_m", "max_tilt_deg",
                    "icp_target_points"]


def check_option_table():
    """Every option of the table is a keyword (the C++ name with '_' for '.') and each alias another one for the
    same member; out-of-range values are refused naming the keyword given; the flat keywords all work."""
    table = eadreg.option_table()
    kitti = eadreg.options("kitti")
    names = [e["keyword"] for e in table] + [a for e in table for a, _ in e["aliases"]]
    assert len(names) == len(set(names)), "a keyword names two options"
    assert set(names) == set(kitti), "options() does not list exactly the table's keywords"
    for name in FLAT_KEYWORDS:
        assert name in kitti, "%s is not a keyword" % name
    for entry in table:
        keyword = entry["keyword"]
        assert keyword == entry["name"].replace(".", "_"), entry
        value = kitti[keyword]
        low, high = entry["min"], entry["max"]
        if isinstance(value, bool):
            other = not value
        elif entry["expected"].startswith(("an integer", "a number", "auto or")):
            other = low if value != low else high
        else:
            continue  # lists and choices: check_option_reader and test_matches_cpp
        if keyword == "threads":
            continue  # align()'s own argument
        got = eadreg.options("kitti", **{keyword: other})
        assert math.isclose(got[keyword], other, rel_tol=1e-6), "%s=%r read back as %r" % (keyword, other, got[keyword])
        for alias, inverted in entry["aliases"]:
            assert got[alias] == (not got[keyword] if inverted else got[keyword]), "%s: alias %s reads %r" % (keyword, alias, got[alias])
            via_alias = eadreg.options("kitti", **{alias: got[alias]})
            assert via_alias[keyword] == got[keyword], "%s set through %s reads %r" % (keyword, alias, via_alias[keyword])
        if not isinstance(value, bool):
            bad = high + 1 if math.isfinite(high) else low - 1
            expect_raises(ValueError, lambda: eadreg.options("kitti", **{keyword: bad}), keyword)
    expect_raises(ValueError, lambda: eadreg.options("kitti", retry_coarse_k=4, coarse_retry_k=5), "set the same option")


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
    # An unpickled array's dtype is equal to numpy's float32, not the same object.
    unpickled = pickle.loads(pickle.dumps(source))
    assert unpickled.dtype is not source.dtype
    assert np.array_equal(eadreg.align(unpickled, target, model=model).T_target_source, r.T_target_source)
    expect_raises(TypeError, lambda: eadreg.align(source.astype(">f4"), target, model=model), ">f4")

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
    check_option_table()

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
    assert_ran_meanwhile(ticks, *spans[0], "align()")


def assert_ran_meanwhile(ticks, start, end, call):
    """The main thread ticked during the middle half of CALL, which ran from START to END on another thread."""
    middle = [t for t in ticks if start + 0.25 * (end - start) < t < end - 0.25 * (end - start)]
    assert len(middle) >= 10, "the main thread ran %d times during the middle of %s: is the GIL held?" % (len(middle), call)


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


def frames_cpp(args, source_path, target_path, guess=None):
    """register_frames in C++ (python/tests/register_frames_cpp.cpp), with the guess at full precision."""
    command = [args.frames_cpp, source_path, target_path, args.model, "kitti"]
    if guess is not None:
        command += [repr(float(v)) for v in np.asarray(guess).reshape(-1)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, "register_frames_cpp failed: %s" % run.stderr
    return json.loads(run.stdout)


def assert_same_as_frames_cpp(r, expected, what):
    assert (r.status.name, r.path, r.prior_message) == (expected["status"], expected["path"], expected["prior_message"]), \
        "%s: %s, C++ %s" % (what, (r.status.name, r.path, r.prior_message), expected)
    diff = np.abs(r.T_target_source - np.array(expected["T_target_source"]).reshape(4, 4)).max()
    assert diff <= TOLERANCE, "%s: T differs from C++ by %g" % (what, diff)
    information = np.array(expected["information"]).reshape(6, 6)
    scale = max(1.0, np.abs(information).max())
    diff = np.abs(r.information - information).max()
    assert diff <= TOLERANCE * scale, "%s: information differs from C++ by %g (of %g)" % (what, diff, scale)
    assert abs(r.inlier_ratio - expected["inlier_ratio"]) <= TOLERANCE, what


def rigid(yaw_deg, translation):
    T = np.eye(4)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = translation
    return T


def assert_same_result(a, b, what):
    assert a.status == b.status and a.path == b.path and a.prior_message == b.prior_message, what
    assert np.array_equal(a.T_target_source, b.T_target_source), "%s: T differs" % what
    assert np.array_equal(a.information, b.information), "%s: information differs" % what
    assert a.inlier_ratio == b.inlier_ratio and a.structure_ratio == b.structure_ratio, what


def check_open3d(source, target, model, r_numpy):
    """An open3d.geometry.PointCloud registers exactly as its points as a numpy array; open3d is imported only
    by a caller who has such a cloud."""
    probe = "import sys, numpy, eadreg; c = numpy.random.default_rng(1).uniform(-10, 10, (50, 3)); " \
            "eadreg.align(c, c); eadreg.describe_frame(c); eadreg.Odometry().add(c); assert 'open3d' not in sys.modules"
    subprocess.run([sys.executable, "-c", probe], check=True, timeout=120)
    import open3d  # noqa: PLC0415 - the optional dependency, here only
    clouds = [open3d.geometry.PointCloud(open3d.utility.Vector3dVector(c.astype(np.float64))) for c in (source, target)]
    assert np.shares_memory(np.asarray(clouds[0].points), np.asarray(clouds[0].points)), "np.asarray copies the points"
    r_open3d = eadreg.align(clouds[0], clouds[1], model=model)
    assert_same_result(r_open3d, eadreg.align(np.asarray(clouds[0].points), np.asarray(clouds[1].points), model=model),
                       "open3d vs its numpy array")
    assert_same_result(r_open3d, r_numpy, "open3d vs the float32 array")  # float32 -> float64 is exact
    frames = [eadreg.describe_frame(c, model=model) for c in clouds]
    assert_same_result(eadreg.register_frames(*frames), r_numpy, "open3d frames")
    expect_raises(TypeError, lambda: eadreg.align(open3d.utility.Vector3dVector(source.astype(np.float64)), target),
                  "open3d.geometry.PointCloud")


def check_frames_gil(source_frame, target_frame):
    """The main thread keeps running during register_frames (the GIL is released)."""
    span = []
    worker = threading.Thread(target=lambda: span.extend([time.perf_counter(), eadreg.register_frames(source_frame, target_frame),
                                                          time.perf_counter()]))
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    assert_ran_meanwhile(ticks, span[0], span[2], "register_frames")


def check_frame_errors(source, target, model):
    kitti = eadreg.describe_frame(source, model=model)
    paper = eadreg.describe_frame(target, model=model, preset="paper")
    expect_raises(ValueError, lambda: eadreg.register_frames(kitti, paper), "different models, presets or options")
    other_seed = eadreg.describe_frame(target, model=model, seed=4)
    expect_raises(ValueError, lambda: eadreg.register_frames(kitti, other_seed), "different")
    expect_raises(ValueError, lambda: eadreg.register_frames(kitti, kitti, np.eye(3)), "4 x 4")
    expect_raises(ValueError, lambda: eadreg.register_frames(kitti, kitti, 2 * np.eye(4)), "guess")
    expect_raises(ValueError, lambda: eadreg.register_frames(kitti, kitti, np.full((4, 4), np.nan)), "guess")
    expect_raises(TypeError, lambda: eadreg.register_frames(source, kitti))
    expect_raises(TypeError, lambda: eadreg.describe_frame(source.tolist()), "numpy array")
    expect_raises(ValueError, lambda: eadreg.describe_frame(source, frame_scale=0.0), "frame_scale")
    expect_raises(TypeError, lambda: eadreg.describe_frame(source, bogus=1), "bogus")
    expect_raises(ValueError, lambda: eadreg.describe_frame(np.zeros((0, 3))), "empty")
    tiny = eadreg.describe_frame(TINY)
    expect_raises(ValueError, lambda: eadreg.register_frames(tiny, eadreg.describe_frame(TINY * 1.01)), "one scale")
    at_its_scale = eadreg.describe_frame(TINY * 1.01, frame_scale=tiny.scale)
    assert at_its_scale.scale == tiny.scale
    assert eadreg.register_frames(tiny, at_its_scale).status == eadreg.Status.too_few_points
    expect_raises(ValueError, lambda: eadreg.Odometry(prior="cv"), "prior")
    expect_raises(ValueError, lambda: eadreg.Odometry(max_gap=-1), "max_gap")
    expect_raises(TypeError, lambda: eadreg.Odometry(deskew=1), "deskew")
    expect_raises(TypeError, lambda: eadreg.Odometry(levels=512), "levels")
    odometry = eadreg.Odometry()
    odometry.add(TINY, id=5)
    expect_raises(ValueError, lambda: odometry.add(TINY, id=5), "ids must increase")
    assert odometry.ids == [5] and len(odometry) == 1
    small = eadreg.describe_frame(TINY, model=model)
    assert pickle.loads(pickle.dumps(small)).points == small.points


def test_frames(args):
    source_path, target_path, T_gt = load_pair(args.data)
    source, target = eadreg.read_points(source_path), eadreg.read_points(target_path)
    model = eadreg.Model.load(args.model)
    frames = [eadreg.describe_frame(c, model=model) for c in (source, target)]
    assert frames[0].scale == 1.0 and frames[0].points > 1000 and frames[0].origin == (0.0, 0.0, 0.0)

    # Without a guess: align()'s answer, bit for bit, and the C++ register_frames'.
    r = eadreg.register_frames(*frames)
    r_align = eadreg.align(source, target, model=model)
    assert r.ok and r.path == "global" and r.prior_message == "", (r.status, r.path, r.prior_message)
    assert_same_result(r, r_align, "register_frames vs align")
    assert_same_as_frames_cpp(r, frames_cpp(args, source_path, target_path), "no guess")

    # The information matrix: 6 x 6, symmetric, positive definite, the C++ one (above).
    information = r.information
    assert information.shape == (6, 6) and information.dtype == np.float64
    assert np.allclose(information, information.T, rtol=1e-12, atol=0), information - information.T
    assert np.linalg.eigvalsh(information).min() > 0, np.linalg.eigvalsh(information)

    # With a good guess the prior path answers; with a bad one the global path, saying why.
    r_prior = eadreg.register_frames(*frames, guess=T_gt)
    assert r_prior.ok and r_prior.path == "prior" and r_prior.prior_message == "", (r_prior.path, r_prior.prior_message)
    rte, rre = eadreg.rte_rre(r_prior.T_target_source, T_gt)
    assert rte < 0.2 and rre < 0.5, (rte, rre)
    assert_same_as_frames_cpp(r_prior, frames_cpp(args, source_path, target_path, T_gt), "good guess")
    bad_guess = rigid(120.0, [15.0, -10.0, 0.0])
    r_bad = eadreg.register_frames(*frames, bad_guess)
    assert r_bad.ok and r_bad.path == "global" and r_bad.prior_message, (r_bad.path, r_bad.prior_message)
    assert_same_as_frames_cpp(r_bad, frames_cpp(args, source_path, target_path, bad_guess), "bad guess")

    # Pickled: the cloud and the settings; unpickled frames are described again, with the same answer.
    assert pickle.loads(pickle.dumps(model)).path == args.model
    assert pickle.loads(pickle.dumps(eadreg.embedded_model())) is eadreg.embedded_model()
    shipped = pickle.loads(pickle.dumps(frames))
    assert shipped[0].cloud.dtype == np.float32 and np.array_equal(shipped[0].cloud, source)
    assert not frames[0].cloud.flags.writeable
    assert_same_result(eadreg.register_frames(*shipped, guess=T_gt), r_prior, "unpickled frames")
    paper = eadreg.describe_frame(source, model=model, preset="paper", seed=3, gmm_components=6)
    assert_same_result(eadreg.register_frames(pickle.loads(pickle.dumps(paper)),
                                              eadreg.describe_frame(target, model=model, preset="paper", seed=3,
                                                                    gmm_components=6)),
                       eadreg.align(source, target, model=model, preset="paper", seed=3, gmm_components=6),
                       "unpickled paper frame")

    check_frames_gil(*shipped)
    check_open3d(source, target, model, r_align)
    check_frame_errors(source, target, model)


def sequence_scans(args):
    velodyne = os.path.join(args.sequence, "sequences", "00", "velodyne")
    return velodyne, [os.path.join(velodyne, name) for name in sorted(os.listdir(velodyne))]


def test_odometry(args):
    """eadreg.Odometry over the 100 simulated frames gives the poses and steps of `eadreg odometry`."""
    velodyne, paths = sequence_scans(args)
    assert len(paths) == 100, len(paths)
    with tempfile.TemporaryDirectory() as tmp:
        poses_path, json_path = os.path.join(tmp, "poses.txt"), os.path.join(tmp, "odometry.json")
        run = subprocess.run([args.cli, "odometry", "--scans", velodyne, "--out", poses_path, "--json", json_path,
                              "--weights", args.model], capture_output=True, text=True, timeout=280)
        assert run.returncode == 0, "eadreg odometry failed: %s" % run.stderr
        cli_poses = np.loadtxt(poses_path)
        with open(json_path) as f:
            cli_run = json.load(f)
        cli_frames = cli_run["frames"]
    odometry = eadreg.Odometry(model=eadreg.Model.load(args.model))
    steps = [odometry.add(eadreg.read_points(path)) for path in paths]
    poses = odometry.poses
    assert poses.shape == (100, 4, 4) and odometry.ids == list(range(100)) and len(odometry) == 100
    assert odometry.segments == cli_run["segments"], (odometry.segments, cli_run["segments"])
    assert cli_poses.shape == (100, 12), cli_poses.shape
    rows = poses[:, :3, :].reshape(100, 12)
    assert np.array_equal(np.isnan(rows), np.isnan(cli_poses)), "frames without a pose differ"
    # The CLI writes 10 significant digits (%.9e).
    assert np.allclose(rows, cli_poses, rtol=1e-9, atol=1e-12, equal_nan=True), np.nanmax(np.abs(rows - cli_poses))
    for step, frame in zip(steps, cli_frames):
        assert step.has_pose == frame["has_pose"] and step.segment == frame["segment"], frame["frame"]
        if step.registered:
            assert (step.result.status.name, step.result.path, step.reference, step.result.prior_message) == \
                (frame["status"], frame["path"], frame["reference"], frame["prior_message"]), frame
    with_pose = sum(s.has_pose for s in steps)
    prior = sum(s.registered and s.result.path == "prior" for s in steps)
    assert with_pose >= 95 and prior >= 50, "only %d frames with a pose, %d on the prior path" % (with_pose, prior)
    print("odometry: %d of 100 frames with a pose, %d on the prior path" % (with_pose, prior))

    # Frames 0..20 with frame 10 missing: add_missing gives the CLI's gap and the poses after it.
    with tempfile.TemporaryDirectory() as tmp:
        gap = os.path.join(tmp, "gap")
        os.mkdir(gap)
        for k in range(21):
            if k != 10:
                shutil.copy(paths[k], gap)
        poses_path = os.path.join(tmp, "poses.txt")
        run = subprocess.run([args.cli, "odometry", "--scans", gap, "--out", poses_path, "--weights", args.model],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, "eadreg odometry over a gap failed: %s" % run.stderr
        cli_poses = np.loadtxt(poses_path)
    odometry = eadreg.Odometry(model=eadreg.Model.load(args.model))
    for k in range(21):
        step = odometry.add_missing(k) if k == 10 else odometry.add(eadreg.read_points(paths[k]), id=k)
        assert step.has_pose == (k != 10), k
    rows = odometry.poses[:, :3, :].reshape(21, 12)
    assert np.isnan(rows[10]).all() and np.isnan(cli_poses[10]).all() and not np.isnan(np.delete(rows, 10, 0)).any()
    assert np.allclose(rows, cli_poses, rtol=1e-9, atol=1e-12, equal_nan=True), np.nanmax(np.abs(rows - cli_poses))
    expect_raises(ValueError, lambda: odometry.add_missing(20), "ids must increase")


def kill_a_busy_worker(client, futures):
    """SIGKILLs a worker process while it registers a pair that is not done; returns the pair's key."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        pending = {f.key for f in futures if not f.done()}
        assert pending, "every pair finished before a worker could be killed"
        for address, keys in client.processing().items():
            busy = pending.intersection(keys)
            if busy and any(f.done() for f in futures):  # mid-run: some pairs done, this one not
                pid = client.run(os.getpid, workers=[address])[address]
                os.kill(pid, signal.SIGKILL)
                return sorted(busy)[0]
        time.sleep(0.05)
    raise AssertionError("no worker was busy with a pending pair")


def assert_same_table(table, expected, what):
    """Equal to `eadreg eval --json` but for the wall times."""
    timed = {"time_median_ms", "time_mean_ms", "stage_median_ms"}
    assert list(table) == list(expected), "%s: keys %s, CLI %s" % (what, list(table), list(expected))
    for key in expected:
        if key not in timed and key != "per_pair":
            assert table[key] == expected[key], "%s: %s %r, CLI %r" % (what, key, table[key], expected[key])
    assert list(table["stage_median_ms"]) == list(expected["stage_median_ms"]), what
    assert len(table["per_pair"]) == len(expected["per_pair"]), what
    for got, cli in zip(table["per_pair"], expected["per_pair"]):
        assert list(got) == list(cli), "%s: pair keys %s, CLI %s" % (what, list(got), list(cli))
        for key in cli:
            if key != "ms":
                assert got[key] == cli[key], "%s: pair %d -> %d: %s %r, CLI %r" % (what, cli["src"], cli["dst"], key,
                                                                                   got[key], cli[key])


def test_dask(args):
    """eadreg_dask on a 2-worker local cluster, one worker killed mid-run, gives `eadreg eval --json`'s table; so
    does its entry point on a running scheduler (--scheduler)."""
    import distributed  # noqa: PLC0415 - this group only
    import eadreg_dask  # noqa: PLC0415

    velodyne, _ = sequence_scans(args)
    with open(os.path.join(args.sequence, "pairs", "00.txt")) as f:
        lines = f.readlines()[:60:6]  # 10 pairs, 0 -> 10 ... 54 -> 64
    lines.append(lines[0].replace("0 10 ", "0 500 ", 1))  # frame 500 does not exist: an error entry
    with tempfile.TemporaryDirectory() as tmp:
        pairs_path, cli_json, dask_json = (os.path.join(tmp, name) for name in ("pairs.txt", "cli.json", "dask.json"))
        with open(pairs_path, "w") as f:
            f.writelines(lines)
        run = subprocess.run([args.cli, "eval", "--pairs", pairs_path, "--scans", velodyne, "--json", cli_json,
                              "--weights", args.model], capture_output=True, text=True, timeout=240)
        assert run.returncode == 1 and "frame 500" in run.stderr, (run.returncode, run.stderr)  # the missing scan
        with open(cli_json) as f:
            expected = json.load(f)
        assert expected["errors"] == 1 and expected["succeeded"] >= 9, expected

        jobs = eadreg.read_pair_list(pairs_path)
        settings = eadreg_dask.pair_settings(velodyne)
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            futures = eadreg_dask.submit_pairs(client, jobs, settings, args.model)
            killed = kill_a_busy_worker(client, futures)
            table = eadreg_dask.summary_table(eadreg_dask.gather_outcomes(futures, jobs))
            assert_same_table(table, expected, "a worker killed while registering %s" % killed)

            # A task that fails for good (here a TypeError on the worker) is its pair's error entry.
            broken = dict(settings, scans=None)
            [(entry, stages)] = eadreg_dask.gather_outcomes(eadreg_dask.submit_pairs(client, jobs[:1], broken), jobs[:1])
            assert entry["status"] == "error" and entry["error"].startswith("TypeError") and stages is None, entry

            # The entry point, on this cluster's scheduler.
            run = subprocess.run([sys.executable, "-m", "eadreg_dask", "--pairs", pairs_path, "--scans", velodyne,
                                  "--json", dask_json, "--weights", args.model, "--scheduler", cluster.scheduler_address],
                                 capture_output=True, text=True, timeout=240)
            assert run.returncode == 1 and "frame 500" in run.stderr, (run.returncode, run.stderr)
            with open(dask_json) as f:
                assert_same_table(json.load(f), expected, "python3 -m eadreg_dask --scheduler")
    print("dask: %d pairs, one worker killed while registering %s" % (len(jobs), killed))


def main():
    tests = {"matches_cpp": test_matches_cpp, "bad_inputs": test_bad_inputs, "threads": test_threads, "api": test_api,
             "frames": test_frames, "odometry": test_odometry, "dask": test_dask,
             "option_reader": lambda args: (check_option_reader(), check_option_table())}
    parser = argparse.ArgumentParser()
    parser.add_argument("group", choices=sorted(tests))
    parser.add_argument("--data")
    parser.add_argument("--sequence")
    parser.add_argument("--cli")
    parser.add_argument("--frames-cpp")
    parser.add_argument("--model")
    args = parser.parse_args()
    if args.group != "option_reader" and not (args.data and args.cli and args.model):
        parser.error("%s needs --data, --cli and --model" % args.group)
    if args.group in ("odometry", "dask") and not args.sequence:
        parser.error("%s needs --sequence" % args.group)
    if args.group == "frames" and not args.frames_cpp:
        parser.error("frames needs --frames-cpp")
    start = time.perf_counter()
    tests[args.group](args)
    print("python_%s: passed in %.1f s" % (args.group, time.perf_counter() - start))


if __name__ == "__main__":
    sys.exit(main())

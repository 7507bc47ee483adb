"""Test helper for tests/test_weights_file.cpp: writes weights files with the
Python writer so that the C++ test can compare them byte for byte with the
C++ writer's output.

    write_weights.py fixture OUT      the fixed model of make_fixture() in the C++ test
    write_weights.py roundtrip IN OUT parse IN with the Python reader, write it again

Exit status 3 means numpy is missing (the C++ test then skips with a warning).
"""
import os
import sys

try:
    import numpy as np
except ImportError:
    sys.exit(3)

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "training"))
from eadreg_train.weights import WeightsFile  # noqa: E402


def fixture_values(count, seed):
    """Exactly representable float32 values; the C++ test uses the same formula."""
    idx = np.arange(count, dtype=np.int64)
    return (((idx * 37 + seed * 11) % 201) - 100).astype(np.float64) / 64.0


def make_fixture():
    w = WeightsFile()
    w.set_int_list("levels", [256, 512, 1024])
    w.set_int("coarse_k", 8)
    w.set_int("fine_k", 3)
    w.set_int("gmm_components", 8)
    w.set_int("bgmm_top_k", 3)
    w.set_int("sampling_steps", 3)
    w.set_int("training_steps", 1000)
    w.set_string("noise_schedule", "cosine")
    w.set_float("ddim_eta", 0.0)
    w.set_int("time_embedding_dim", 16)
    w.set_string("descriptor_type", "fpfh")
    w.set_int("descriptor_dim", 33)
    w.set_int("feature_layout_version", 1)
    w.set_float("voxel_size", 0.3)
    w.set_int("point_count", 16384)
    w.set_string("note", "fixture, not a trained model")
    w.set_int_list("empty_list", [])
    w.set_int("negative", -5)
    w.set_int("big", 2**62 + 1)
    w.set_float("pi", 3.141592653589793)
    w.set_int("coarse_k", 8)  # re-setting keeps the first position
    shapes = [("net.trunk.0.weight", (5, 3)), ("net.trunk.0.bias", (5,)), ("cube", (2, 3, 4)), ("one", (1,)),
              ("wide", (1, 70))]
    for seed, (name, shape) in enumerate(shapes):
        w.add_tensor(name, fixture_values(int(np.prod(shape)), seed).reshape(shape))
    return w


def main(argv):
    if len(argv) == 3 and argv[1] == "fixture":
        make_fixture().save(argv[2])
    elif len(argv) == 4 and argv[1] == "roundtrip":
        WeightsFile.load(argv[2]).save(argv[3])
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

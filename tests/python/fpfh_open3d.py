"""Reference FPFH from Open3D for tests/test_features.cpp.

Usage: fpfh_open3d.py INPUT OUTPUT

INPUT is text: a first line "radius max_nn" (max_nn 0 means
KDTreeSearchParamRadius, otherwise KDTreeSearchParamHybrid), then one line
"x y z nx ny nz" per point. OUTPUT receives one line of 33 values per point,
Open3D's raw FPFH of that point. Exit status 3 means open3d (or numpy)
cannot be imported (the C++ test then skips with a warning).
"""
import sys

try:
    import numpy as np
    import open3d as o3d
except Exception as exc:  # any import failure means "skip", not "fail"
    print(f"open3d (or numpy) unavailable: {exc}", file=sys.stderr)
    sys.exit(3)


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1], encoding="ascii") as f:
        radius_text, max_nn_text = f.readline().split()
    radius, max_nn = float(radius_text), int(max_nn_text)
    data = np.loadtxt(sys.argv[1], skiprows=1, ndmin=2)
    if data.shape[1] != 6:
        print(f"expected 6 columns, found {data.shape[1]}", file=sys.stderr)
        return 2
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(data[:, :3])
    cloud.normals = o3d.utility.Vector3dVector(data[:, 3:])
    if max_nn > 0:
        param = o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn)
    else:
        param = o3d.geometry.KDTreeSearchParamRadius(radius=radius)
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(cloud, param)
    np.savetxt(sys.argv[2], np.asarray(fpfh.data).T, fmt="%.12g")
    return 0


if __name__ == "__main__":
    sys.exit(main())

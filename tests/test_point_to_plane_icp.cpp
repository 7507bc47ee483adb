// Dense point-to-plane refinement (solver/point_to_plane_icp.hpp) and the
// support measures of an answer (solver/support.hpp).
#include <cmath>
#include <limits>

#include <catch2/catch.hpp>

#include "eadreg/features/normals.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/support.hpp"

using namespace eadreg;

namespace {

Points3f to_points(const std::vector<Eigen::Vector3f>& p) {
  Points3f out(3, static_cast<Eigen::Index>(p.size()));
  for (std::size_t i = 0; i < p.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = p[i];
  return out;
}

/// A 40 x 40 m ground grid at z = 0 and two walls (x = 20, y = 20), 0.5 m spacing.
Points3f ground_and_walls(Eigen::Index* wall_points) {
  std::vector<Eigen::Vector3f> p;
  for (float x = -20.0f; x < 20.0f; x += 0.5f)
    for (float y = -20.0f; y < 20.0f; y += 0.5f) p.emplace_back(x, y, 0.0f);
  const auto ground = static_cast<Eigen::Index>(p.size());
  for (float s = -20.0f; s < 20.0f; s += 0.5f)
    for (float z = 0.5f; z < 6.0f; z += 0.5f) {
      p.emplace_back(20.0f, s, z);
      p.emplace_back(s, 20.0f, z);
    }
  *wall_points = static_cast<Eigen::Index>(p.size()) - ground;
  return to_points(p);
}

}  // namespace

TEST_CASE("PointToPlaneIcp: structure_ratio counts only off-ground support", "[icp]") {
  Eigen::Index walls = 0;
  const Points3f target = ground_and_walls(&walls);
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.2f, 16}, Eigen::Vector3f(0, 0, 2)});
  const double wall_share = static_cast<double>(walls) / static_cast<double>(target.cols());
  const PointToPlaneIcp icp;

  SECTION("aligned: every point is an inlier, the walls are the structure") {
    Transform T_small = Transform::Identity();
    T_small.topRightCorner<3, 1>() = Eigen::Vector3d(0.2, -0.1, 0.05);
    const PointToPlaneIcpResult r = icp.refine(target, tree, normals, T_small);
    CHECK(r.T_target_source.topRightCorner<3, 1>().norm() < 0.02);
    CHECK(r.converged);
    CHECK(r.iterations < icp.options.max_iterations);
    CHECK(r.inlier_ratio > 0.95);
    CHECK(r.structure_ratio == Approx(wall_share).margin(0.03));
  }
  SECTION("iterations that run out while the pose still moves are not converged") {
    Transform T_small = Transform::Identity();
    T_small.topRightCorner<3, 1>() = Eigen::Vector3d(0.2, -0.1, 0.05);
    PointToPlaneIcpOptions one;
    one.max_iterations = 1;  // the first step moves the pose by ~0.2 m
    const PointToPlaneIcpResult r = PointToPlaneIcp(one).refine(target, tree, normals, T_small);
    CHECK(r.iterations == 1);
    CHECK_FALSE(r.converged);
  }
  SECTION("shifted 8 m: the ground still lies on the plane, the walls do not") {
    Transform T_wrong = Transform::Identity();
    T_wrong.topRightCorner<3, 1>() = Eigen::Vector3d(-8.0, -8.0, 0.0);
    const PointToPlaneIcpResult r = icp.refine(target, tree, normals, T_wrong);
    CHECK(r.inlier_ratio > 0.4);
    CHECK(r.structure_ratio < 0.05);
  }
}

namespace {

/// A straight street along x: ground, facades at y = +-8 m, and boxes every
/// 10 m along the kerb whose x-facing sides are the only surfaces that fix x.
Points3f street() {
  std::vector<Eigen::Vector3f> p;
  for (float x = -30.0f; x < 30.0f; x += 0.4f) {
    for (float y = -8.0f; y <= 8.0f; y += 0.4f) p.emplace_back(x, y, 0.0f);
    for (float z = 0.4f; z < 8.0f; z += 0.4f) {
      p.emplace_back(x, -8.0f, z);
      p.emplace_back(x, 8.0f, z);
    }
  }
  for (float x0 = -25.0f; x0 < 30.0f; x0 += 10.0f)
    for (float y = 5.0f; y <= 6.0f; y += 0.2f)
      for (float z = 0.6f; z <= 2.0f; z += 0.2f) {
        p.emplace_back(x0, y, z);
        p.emplace_back(x0 + 1.0f, y, z);
      }
  return to_points(p);
}

}  // namespace

TEST_CASE("PointToPlaneIcp: targets without a plane (zero normal) are inliers that constrain nothing", "[icp]") {
  Eigen::Index walls = 0;
  const Points3f target = ground_and_walls(&walls);
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.2f, 16}, Eigen::Vector3f(0, 0, 2)});
  // The walls lose their normals and the ground's are exactly vertical: only
  // z, roll and pitch are constrained, so a horizontal shift stays, and the
  // walls count as inliers but not as structure.
  Points3f ground_only = Points3f::Zero(3, target.cols());
  ground_only.leftCols(target.cols() - walls).row(2).setOnes();
  Transform T_shift = Transform::Identity();
  T_shift.topRightCorner<3, 1>() = Eigen::Vector3d(0.2, -0.1, 0.05);
  const PointToPlaneIcp icp;
  const PointToPlaneIcpResult r = icp.refine(target, tree, ground_only, T_shift);
  const Eigen::Vector3d t_after = r.T_target_source.block(0, 3, 3, 1);
  INFO("t = " << t_after.transpose() << ", min eigenvalue " << r.min_information_eigenvalue);
  CHECK(std::abs(t_after.z()) < 0.005);  // the ground fixes the height
  CHECK(r.inlier_ratio > 0.95);
  CHECK(r.structure_ratio == 0.0);
  CHECK(r.correspondences <= target.cols() - walls);
  CHECK(r.degenerate);  // x, y and yaw are free
  // With the walls' normals the shift is corrected.
  const PointToPlaneIcpResult all = icp.refine(target, tree, normals, T_shift);
  CHECK(all.T_target_source.topRightCorner<3, 1>().norm() < 0.02);
  CHECK_FALSE(all.degenerate);
  // A zero normal is skipped by the support measures as well.
  const AnswerSupport s = answer_support(target, Transform::Identity(), tree, ground_only, Eigen::Vector2d(1, 0), 0.5);
  CHECK(s.structure == 0.0);
}

TEST_CASE("PointToPlaneIcp: iterating on a subset of the source ends on every point", "[icp]") {
  Eigen::Index walls = 0;
  const Points3f target = ground_and_walls(&walls);
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.2f, 16}, Eigen::Vector3f(0, 0, 2)});
  // The source: the target with 1 cm of deterministic noise, so that the
  // residual variance (and with it the information) is well defined.
  Points3f source = target;
  for (Eigen::Index i = 0; i < source.cols(); ++i) {
    source.col(i) += 0.01f * Eigen::Vector3f(std::sin(1.7f * i), std::cos(2.3f * i), std::sin(0.9f * i + 1.0f));
  }
  Transform T_start = Transform::Identity();
  T_start.topRightCorner<3, 1>() = Eigen::Vector3d(0.2, -0.1, 0.05);
  PointToPlaneIcpOptions all_points, subset;
  all_points.max_source_points = 0;
  subset.max_source_points = 500;  // every 16th point
  const PointToPlaneIcpResult full = PointToPlaneIcp(all_points).refine(source, tree, normals, T_start);
  const PointToPlaneIcpResult sub = PointToPlaneIcp(subset).refine(source, tree, normals, T_start);
  CHECK(sub.T_target_source.topRightCorner<3, 1>().norm() < 0.02);
  // The last iteration saw the whole cloud: its counts and its information
  // are the full run's, not 1/16 of them.
  CHECK(sub.correspondences > 0.95 * static_cast<double>(source.cols()));
  CHECK(sub.inlier_ratio == Approx(full.inlier_ratio).margin(0.01));
  CHECK(sub.structure_ratio == Approx(full.structure_ratio).margin(0.01));
  CHECK(sub.information.trace() == Approx(full.information.trace()).epsilon(0.1));

  // After the subset has converged, the whole-cloud tolerances end it: any
  // step ends it at once (one iteration on every point), none never does.
  PointToPlaneIcpOptions any_step = subset, no_step = subset;
  any_step.whole_cloud_convergence_rotation = any_step.whole_cloud_convergence_translation = 1e9;
  no_step.whole_cloud_convergence_rotation = no_step.whole_cloud_convergence_translation = 0.0;
  const PointToPlaneIcpResult at_once = PointToPlaneIcp(any_step).refine(source, tree, normals, T_start);
  const PointToPlaneIcpResult never = PointToPlaneIcp(no_step).refine(source, tree, normals, T_start);
  CHECK(at_once.converged);
  CHECK(at_once.iterations <= sub.iterations);
  CHECK(at_once.correspondences > 0.95 * static_cast<double>(source.cols()));
  CHECK(at_once.T_target_source.topRightCorner<3, 1>().norm() < 0.02);
  CHECK_FALSE(never.converged);
  CHECK(never.iterations == subset.max_iterations);
  // Without a subset the whole-cloud tolerances play no part.
  PointToPlaneIcpOptions all_any = all_points;
  all_any.whole_cloud_convergence_rotation = all_any.whole_cloud_convergence_translation = 1e9;
  const PointToPlaneIcpResult full_any = PointToPlaneIcp(all_any).refine(source, tree, normals, T_start);
  CHECK(full_any.iterations == full.iterations);
  CHECK((full_any.T_target_source == full.T_target_source));
  // Tolerances must be finite and >= 0.
  for (const double bad : {-1e-3, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    PointToPlaneIcpOptions o = subset;
    o.whole_cloud_convergence_translation = bad;
    CHECK_THROWS_WITH(PointToPlaneIcp(o).refine(source, tree, normals, T_start), Catch::Contains("finite and >= 0"));
    o = subset;
    o.convergence_rotation = bad;
    CHECK_THROWS_WITH(PointToPlaneIcp(o).refine(source, tree, normals, T_start), Catch::Contains("finite and >= 0"));
  }
}

TEST_CASE("weak_direction_support: a shift along a straight street keeps its walls but not its kerb boxes", "[icp]") {
  const Points3f target = street();
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.0f, 16}, Eigen::Vector3f(0, 0, 2)});
  const Transform aligned = Transform::Identity();
  Transform along_street = Transform::Identity();
  along_street(0, 3) = 5.0;  // half the box spacing
  const Eigen::Vector2d weak = least_constrained_direction(normals);

  CHECK(weak_direction_support(tree, aligned, target, normals, weak, 0.3) > 0.9);
  CHECK(weak_direction_support(tree, along_street, target, normals, weak, 0.3) < 0.2);
  // The structure ratio cannot tell the two apart: the facades match either way.
  PointToPlaneIcpOptions one_step;
  one_step.max_iterations = 1;
  const PointToPlaneIcpResult shifted = PointToPlaneIcp(one_step).refine(target, tree, normals, along_street);
  CHECK(shifted.structure_ratio > 0.4);
  CHECK_THROWS_AS(weak_direction_support(tree, aligned, target, normals.leftCols(10), weak, 0.3), invalid_argument);
}

TEST_CASE("answer_support: ranks the right coarse answer above one off along the street or with only its ground",
          "[icp]") {
  const Points3f target = street();
  const KdTree3f tree(target);
  const Points3f normals = estimate_normals(tree, NormalOptions{Neighbourhood{1.0f, 16}, Eigen::Vector3f(0, 0, 2)});
  const Eigen::Vector2d along_x = least_constrained_direction(normals);
  CHECK(std::abs(along_x.x()) > 0.99);

  const auto shifted = [](double x, double y) {
    Transform T = Transform::Identity();
    T.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, 0.1);
    return T;
  };
  const AnswerSupport right = answer_support(target, shifted(0.4, -0.3), tree, normals, along_x, 1.0);
  const AnswerSupport along_street = answer_support(target, shifted(5.0, 0.0), tree, normals, along_x, 1.0);
  const AnswerSupport across = answer_support(target, shifted(0.0, 4.0), tree, normals, along_x, 1.0);
  CHECK(right.structure > 0.3);
  CHECK(right.weak_direction > 0.01);
  // Off along the street: the facades still match, the kerb boxes' ends do not.
  CHECK(along_street.structure > 0.3);
  CHECK(along_street.weak_direction < 0.5 * right.weak_direction);
  // Across the street: only the ground lies on the ground.
  CHECK(across.structure < 0.1);
  CHECK(answer_support(target, shifted(0.4, -0.3), tree, normals, along_x, 0.01).structure < 0.05);  // the gate applies
  CHECK(answer_support(Points3f(3, 0), shifted(0, 0), tree, normals, along_x, 1.0).structure == 0.0);
  CHECK_THROWS_AS(answer_support(target, shifted(0, 0), tree, normals.leftCols(10), along_x, 1.0), invalid_argument);
}

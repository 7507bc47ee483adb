#pragma once
// Dense point-to-plane ICP, warm-started from the fine stage. Not part of the
// paper: the default preset adds it because it measurably improves accuracy
// (docs/ablations.md); the `paper` preset turns it off (DenseStageOptions::enabled).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include "eadreg/core/error.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/search/kdtree.hpp"

namespace eadreg {

struct PointToPlaneIcpOptions {
  int max_iterations = 20;
  double max_correspondence_distance = 1.0;  ///< metres; pairs farther apart are ignored
  double final_correspondence_distance = 0.3;  ///< the gate shrinks geometrically to this
  double huber_delta = 0.05;                 ///< metres; robust kernel on the plane residual
  /// A step below both is converged: the gate jumps to its final value for
  /// the last iteration (on every point), so a good start costs ~5
  /// iterations instead of all of them (docs/pipeline.md).
  double convergence_rotation = 3e-4;        ///< radians per iteration
  double convergence_translation = 3e-3;     ///< metres per iteration
  /// Source points the iterations use (an even stride through the cloud; 0:
  /// all). The last iteration uses every point, so the ratios, the
  /// degeneracy test and the information describe the whole cloud.
  int max_source_points = 2048;
  /// Once the subset has converged, the iterations on every point end at a
  /// step below these. Their first step mostly carries the subset's answer
  /// over to the whole cloud's; a second one, which the subset's
  /// tolerances above ask for, buys ~0.3 mm on KITTI at a whole-cloud
  /// search (docs/pipeline.md). Set them to the values above for that.
  double whole_cloud_convergence_rotation = 5e-4;     ///< radians per iteration
  double whole_cloud_convergence_translation = 5e-3;  ///< metres per iteration
  /// OpenMP threads for the correspondence search. The sums are taken over
  /// fixed blocks of points in a fixed order, so any count gives the same answer.
  int threads = 1;
  /// Smallest eigenvalue of the normalised 6x6 information matrix below which
  /// the problem is called degenerate (a plane, a tunnel).
  double degeneracy_eigenvalue = 1e-3;
  /// Target normals with |n_z| below this count as structure (walls, poles,
  /// cars) in `structure_ratio`.
  double structure_max_normal_z = 0.7;
};

struct PointToPlaneIcpResult {
  Transform T_target_source = Transform::Identity();
  int iterations = 0;
  /// The last step, on every point, was below both convergence thresholds
  /// (the whole-cloud ones after a converged subset).
  /// False when the iterations ran out while the pose was still moving: a
  /// slow valley, not an answer (docs/result.md).
  bool converged = false;
  int correspondences = 0;  ///< at the last iteration: source points matched to a target plane
  double inlier_ratio = 0.0;  ///< source points with a target within the gate (plane or not) / source points
  /// Correspondences on structure (target normal not near vertical) / source
  /// points. Ground points find a plane at any horizontal offset, so only
  /// these support the horizontal part of the answer.
  double structure_ratio = 0.0;
  /// Target points on structure (a plane normal with |n_z| below
  /// structure_max_normal_z) / target points: how much structure_ratio a
  /// right answer can reach at all (open country: ~0.1, streets: ~0.5).
  double target_structure_share = 0.0;
  double rmse = 0.0;          ///< point-to-plane, over correspondences, metres
  double min_information_eigenvalue = 0.0;  ///< of the normalised information matrix
  bool degenerate = false;
  /// Information of T_target_source at the last iteration: H / sigma^2, with
  /// H = sum w J J^T the Gauss-Newton normal matrix (Huber weights w,
  /// J = [p x n, n]) and sigma^2 = sum w r^2 / (correspondences - 6) the
  /// plane residuals' variance, so H^-1 sigma^2 is the covariance of the
  /// step. Order (omega, v): the true pose is [Exp(omega) | v] * T_target_source.
  /// It assumes independent residuals, so it describes the spread from point
  /// noise, not from wrong correspondences or motion distortion. Zero when
  /// the last iteration had fewer than 7 correspondences.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
};

/// Dense refinement policy: point-to-plane Gauss-Newton with a Huber kernel.
class PointToPlaneIcp {
 public:
  PointToPlaneIcpOptions options;

  PointToPlaneIcp() = default;
  explicit PointToPlaneIcp(PointToPlaneIcpOptions o) : options(o) {}

  /// Refines T_target_source so that source points land on the target's
  /// planes. `target_normals` are unit normals, one per column of
  /// `target_tree.points()`, or zero where the target has no plane (a line:
  /// features/voxel_normals.hpp); such a target counts as an inlier but
  /// constrains nothing.
  PointToPlaneIcpResult refine(const Points3f& source, const KdTree3f& target_tree, const Points3f& target_normals,
                               const Transform& T_target_source_initial) const {
    if (source.cols() < 6) throw invalid_argument("PointToPlaneIcp: source needs at least 6 points");
    if (target_normals.cols() != target_tree.size()) {
      throw invalid_argument("PointToPlaneIcp: " + std::to_string(target_normals.cols()) + " normals for " +
                             std::to_string(target_tree.size()) + " target points");
    }
    if (!T_target_source_initial.allFinite()) throw invalid_argument("PointToPlaneIcp: initial transform is not finite");
    if (options.threads < 1) throw invalid_argument("PointToPlaneIcp: threads must be >= 1");
    for (const double tolerance : {options.convergence_rotation, options.convergence_translation,
                                   options.whole_cloud_convergence_rotation, options.whole_cloud_convergence_translation}) {
      if (!(tolerance >= 0.0 && std::isfinite(tolerance))) {
        throw invalid_argument("PointToPlaneIcp: convergence tolerances must be finite and >= 0, found " +
                               std::to_string(tolerance));
      }
    }
    const Points3d source_d = source.cast<double>();
    const Points3f& target = target_tree.points();
    PointToPlaneIcpResult result;
    Eigen::Index target_structure = 0;
    for (Eigen::Index j = 0; j < target_normals.cols(); ++j) {
      const Eigen::Vector3f n = target_normals.col(j);
      if (has_plane(n) && std::abs(n.z()) < options.structure_max_normal_z) ++target_structure;
    }
    result.target_structure_share =
        target.cols() > 0 ? static_cast<double>(target_structure) / static_cast<double>(target.cols()) : 0.0;
    Transform T = T_target_source_initial;
    const int iterations = std::max(1, options.max_iterations);
    const double shrink = iterations > 1 ? std::pow(options.final_correspondence_distance / options.max_correspondence_distance,
                                                    1.0 / (iterations - 1))
                                         : 1.0;
    double gate = options.max_correspondence_distance;
    const Eigen::Index n_source = source_d.cols();
    const Eigen::Index subset_stride =
        options.max_source_points > 0 ? std::max<Eigen::Index>(1, n_source / options.max_source_points) : 1;
    // Each point's match of the previous iteration: its distance bounds the
    // next search from the start, which finds the same nearest point with
    // fewer subtrees visited.
    std::vector<std::uint32_t> previous_match(static_cast<std::size_t>(n_source), kNoMatch);
    bool last = false, subset_converged = false;
    for (int it = 0; it < iterations; ++it) {
      last = last || it == iterations - 1 || subset_stride == 1;
      const Eigen::Index stride = last ? 1 : subset_stride;
      const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
      const Eigen::Vector3d t = T.topRightCorner<3, 1>();
      const Sums sums = accumulate(source_d, stride, R, t, target_tree, target_normals, gate, previous_match);
      const Eigen::Matrix<double, 6, 6>& H = sums.H;
      const Eigen::Matrix<double, 6, 1>& g = sums.g;
      const int count = sums.count;
      const double weighted_squared_sum = sums.weighted_squared;
      const auto visited = static_cast<double>(sums.visited);
      result.iterations = it + 1;
      result.correspondences = count;
      result.inlier_ratio = static_cast<double>(sums.inliers) / visited;
      result.structure_ratio = static_cast<double>(sums.structure) / visited;
      result.rmse = count > 0 ? std::sqrt(sums.squared / count) : 0.0;
      if (count < 6) {
        result.degenerate = true;
        result.information.setZero();
        break;
      }
      result.information.setZero();
      if (count > 6 && weighted_squared_sum > 0.0) result.information = H * ((count - 6) / weighted_squared_sum);
      // Degeneracy: eigenvalues of the information matrix with rotation
      // expressed at a 10 m lever arm, per correspondence, so the threshold
      // does not depend on point count or scene scale units.
      Eigen::Matrix<double, 6, 6> Hn = H / count;
      Hn.topLeftCorner<3, 3>() /= 100.0;
      Hn.topRightCorner<3, 3>() /= 10.0;
      Hn.bottomLeftCorner<3, 3>() /= 10.0;
      // Hn is symmetric positive semi-definite, so its singular values are its
      // eigenvalues (JacobiSVD also avoids a g++ 12 false warning in the
      // tridiagonalisation of SelfAdjointEigenSolver).
      result.min_information_eigenvalue = Eigen::JacobiSVD<Eigen::Matrix<double, 6, 6>>(Hn).singularValues()(5);
      result.degenerate = result.min_information_eigenvalue < options.degeneracy_eigenvalue;
      const Eigen::Matrix<double, 6, 1> delta = -H.ldlt().solve(g);
      if (!delta.allFinite()) {
        result.degenerate = true;
        break;
      }
      Transform step = Transform::Identity();
      const double angle = delta.head<3>().norm();
      if (angle > 0) step.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle, delta.head<3>() / angle).toRotationMatrix();
      step.topRightCorner<3, 1>() = delta.tail<3>();
      T = step * T;
      gate = std::max(options.final_correspondence_distance, gate * shrink);
      const double max_angle = subset_converged ? options.whole_cloud_convergence_rotation : options.convergence_rotation;
      const double max_moved = subset_converged ? options.whole_cloud_convergence_translation : options.convergence_translation;
      const bool converged = angle < max_angle && delta.tail<3>().norm() < max_moved;
      if (converged && last) {
        result.converged = true;
        break;
      }
      // Converged on the subset: on to every point, at the final gate.
      if (converged) {
        last = true;
        subset_converged = true;
        gate = options.final_correspondence_distance;
      }
    }
    result.T_target_source = T;
    return result;
  }

 private:
  static constexpr std::uint32_t kNoMatch = std::numeric_limits<std::uint32_t>::max();
  /// Points per block of the sums: the order of the additions is fixed.
  static constexpr Eigen::Index kBlock = 1024;

  /// One iteration's Gauss-Newton sums and counts.
  struct Sums {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    Eigen::Index visited = 0;
    int count = 0, inliers = 0, structure = 0;
    double squared = 0.0, weighted_squared = 0.0;
    void add(const Sums& o) {
      H += o.H;
      g += o.g;
      visited += o.visited;
      count += o.count;
      inliers += o.inliers;
      structure += o.structure;
      squared += o.squared;
      weighted_squared += o.weighted_squared;
    }
  };

  /// The sums over every `stride`-th source point warped by (R, t), each
  /// matched to its nearest target within `gate`; blocks of kBlock points
  /// are summed on their own, then in order.
  Sums accumulate(const Points3d& source, Eigen::Index stride, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                  const KdTree3f& target_tree, const Points3f& target_normals, double gate,
                  std::vector<std::uint32_t>& previous_match) const {
    const Points3f& target = target_tree.points();
    const Eigen::Index visits = (source.cols() + stride - 1) / stride;
    const Eigen::Index blocks = (visits + kBlock - 1) / kBlock;
    std::vector<Sums> block_sums(static_cast<std::size_t>(blocks));
    const float gate2 = static_cast<float>(gate * gate);
    parallel_for(options.threads, blocks, [&](Eigen::Index b) {
      Sums s;
      const Eigen::Index end = std::min(visits, (b + 1) * kBlock);
      for (Eigen::Index v = b * kBlock; v < end; ++v) {
        const Eigen::Index i = v * stride;
        ++s.visited;
        const Eigen::Vector3d p = R * source.col(i) + t;
        const Eigen::Vector3f p_f = p.cast<float>();
        std::uint32_t& match = previous_match[static_cast<std::size_t>(i)];
        float bound2 = gate2;
        if (match != kNoMatch) {
          // The margin keeps the previous match inside the bound whatever the
          // rounding of the tree's own distance.
          const float d2 = (target.col(match) - p_f).squaredNorm() * (1.0f + 1e-5f) + 1e-12f;
          bound2 = std::min(bound2, d2);
        }
        const auto found = target_tree.nearest_within(p_f, bound2);
        if (!found) {
          match = kNoMatch;
          continue;
        }
        const std::uint32_t j = found->first;
        match = j;
        ++s.inliers;
        if (!has_plane(target_normals.col(j))) continue;
        const Eigen::Vector3d q = target.col(j).cast<double>();
        const Eigen::Vector3d n = target_normals.col(j).cast<double>();
        const double r = n.dot(p - q);
        // Jacobian of n.(exp(w) p + dt - q) at w = 0: [p x n, n].
        Eigen::Matrix<double, 6, 1> J;
        J.head<3>() = p.cross(n);
        J.tail<3>() = n;
        const double w = std::abs(r) <= options.huber_delta ? 1.0 : options.huber_delta / std::abs(r);
        s.H.noalias() += w * J * J.transpose();
        s.g.noalias() += w * J * r;
        s.squared += r * r;
        s.weighted_squared += w * r * r;
        ++s.count;
        if (std::abs(n.z()) < options.structure_max_normal_z) ++s.structure;
      }
      block_sums[static_cast<std::size_t>(b)] = s;
    });
    Sums total;
    for (const Sums& s : block_sums) total.add(s);
    return total;
  }
};

/// A short refinement of a trial pose, as the final checks run them
/// (SymmetryCheck, WeakAxisCheck): `iterations` steps, the gate shrinking
/// from start_gate_m to final_gate_m.
inline PointToPlaneIcp brief_point_to_plane(int iterations, double start_gate_m, double final_gate_m) {
  PointToPlaneIcpOptions options;
  options.max_iterations = iterations;
  options.max_correspondence_distance = start_gate_m;
  options.final_correspondence_distance = final_gate_m;
  return PointToPlaneIcp(options);
}

}  // namespace eadreg

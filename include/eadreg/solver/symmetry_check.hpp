#pragma once
// Symmetric-alternatives check of a final answer. Not part of the paper.
//
// A room looks alike after a quarter or half turn: walls land on walls and
// floor on floor, so an answer 90 or 180 degrees off passes every support
// test of the dense refinement. This check builds the answer's symmetric
// alternatives (the answer turned by +-90 and 180 degrees about the scene's
// vertical, and by 180 degrees about each dominant wall normal, all through
// the warped source centroid; and shifted along the less constrained wall
// axis, as along a corridor of evenly spaced doors), refines each briefly,
// and scores the answer
// and every alternative with the same support measure. The answer passes
// only if its support exceeds every alternative's by `min_support_margin`
// (a fraction of the points; docs/result.md gives the measured margin). An
// absolute margin, not a ratio: in a room the symmetric shell supports any
// symmetric answer alike, and only the few points that break the symmetry
// (furniture, doors, stairs) tell the answers apart. In larger scenes
// (streets) the answer is also shifted along the less constrained axis, and
// there it must only not be beaten (`street_shift_margin`): a right answer
// shifted along a street keeps nearly all its support, while a wrong one
// shifted back onto the truth gains the poles, car ends and cross streets.
// Street shifts are scored on structure only (`street_max_normal_vertical`):
// a sparse scanner's rings on the ground move with it, so between scans
// taken a metre or two apart a shift back by the motion lays the source's
// ground rings onto the target's and gains the ground (docs/result.md).
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "eadreg/core/error.hpp"
#include "eadreg/core/metrics.hpp"
#include "eadreg/core/parallel.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sampling/stride_subset.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/point_to_plane_icp.hpp"
#include "eadreg/solver/upright_prior.hpp"

namespace eadreg {

struct SymmetryCheckOptions {
  bool enabled = true;
  /// Source points scored, and the fewer used to refine each alternative (an
  /// even stride through the cloud): keeps the cost bounded whatever the cloud size.
  int max_source_points = 1000;
  int refine_source_points = 400;
  /// A warped source point is supported when its nearest target point is
  /// within nn_gate_m and it lies within plane_gate_m of that point's plane.
  double nn_gate_m = 0.3;
  double plane_gate_m = 0.06;
  /// Points count only on target surfaces whose normal is at most this
  /// along the vertical (1: every surface, the default). 0.7 (structure
  /// only) left right sparse rural VLP-16 answers within 1.4-2.6 % of a 2 m
  /// shift along the road (docs/result.md).
  double max_normal_vertical = 1.0;
  /// Brief point-to-plane refinement of each alternative (iterations, gates).
  int refine_iterations = 4;
  double refine_start_gate_m = 2.0;
  double refine_final_gate_m = 0.3;
  /// An alternative that refines back to within these of the answer is the
  /// answer itself, not an alternative.
  double same_rotation_deg = 10.0;
  double same_translation_m = 0.5;
  /// Ambiguous unless the answer's support exceeds every alternative's by
  /// this much (fraction of the sampled source points).
  double min_support_margin = 0.03;
  /// Also flip the answer by 180 degrees about the dominant wall normals.
  bool flip_about_walls = true;
  /// Alternatives that tilt the vertical by more than this (tilt_deg(),
  /// solver/upright_prior.hpp) are not tested: under an upright prior they
  /// could never be the answer. The pipeline passes coarse.upright's 90, which
  /// leaves out the wall flips; 180 tests every alternative.
  double max_tilt_deg = 180.0;
  /// Also shift the answer by +-these (m) along the wall axis that the
  /// target's normals constrain less (the corridor's axis), in scenes whose
  /// largest horizontal principal standard deviation is below
  /// shifts_below_std_m (rooms and corridors, 4-8.6 m simulated; outdoor
  /// scans >= 11.6 m get street_shifts_m instead). Empty: none.
  std::vector<double> shifts_m = {1.0, 2.0};
  double shifts_below_std_m = 10.0;
  /// In larger scenes (streets), shifts by +-these (m) along the less
  /// constrained wall axis, which the answer must beat by street_shift_margin
  /// only (docs/result.md). Empty: none.
  std::vector<double> street_shifts_m = {1.0, 2.0};
  double street_shift_margin = 0.0;
  /// max_normal_vertical of the support that street shifts and the answer
  /// are compared by: structure only, not the ground.
  double street_max_normal_vertical = 0.7;
  /// OpenMP threads: the alternatives are refined and scored side by side;
  /// any count gives the same result.
  int threads = 1;
  /// Metres per unit of the clouds, for the lengths in messages only (the
  /// pipeline's scene scale s: its clouds are the input divided by s).
  double metres_per_unit = 1.0;
};

/// One symmetric alternative and its support after the brief refinement.
struct SymmetryAlternative {
  std::string name;  ///< e.g. "+90 deg about the vertical"
  Transform T_target_source = Transform::Identity();
  double support = 0.0;
  bool structure_only = false;  ///< scored, and compared with the answer, on structure only (street shifts)
  bool same_as_answer = false;  ///< refined back onto the answer: not counted
  double required_margin = 0.0;  ///< the answer's support must exceed this one's by this much
};

struct SymmetryCheckResult {
  bool ok = true;                      ///< no alternative comes within the margin
  /// An alternative that refined back to within the same-pose radius of the
  /// answer but is better supported than it by min_support_margin: the
  /// refinement stopped in a local minimum next to it (-1: none).
  int better_nearby = -1;
  double answer_support = 0.0;         ///< support() of the answer, every surface
  double answer_structure_support = 0.0;  ///< the same on structure only, where street shifts ran
  double best_alternative_support = 0.0;  ///< of the alternative with the least margin
  /// The least answer's support minus an alternative's, each pair in its own
  /// measure (1 when none counted).
  double margin = 0.0;
  int best_alternative = -1;           ///< index into alternatives, -1 when none counted
  Eigen::Vector3d vertical{0.0, 0.0, 1.0};  ///< the scene's vertical in the target frame
  std::vector<SymmetryAlternative> alternatives;
  std::string message;  ///< why not ok (empty when ok)
};

/// The named policy: see the file comment.
class SymmetryCheck {
 public:
  SymmetryCheckOptions options;

  SymmetryCheck() = default;
  explicit SymmetryCheck(SymmetryCheckOptions o) : options(o) {}

  /// Fraction of `source` points that, warped by T_target_source, lie on a
  /// target surface (nearest point within nn_gate_m, plane distance within
  /// plane_gate_m, its normal at most `max_normal_vertical` along `up`).
  double support(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                 const Points3f& target_normals, const Eigen::Vector3d& up, double max_normal_vertical) const {
    const Eigen::Vector3f upf = up.cast<float>();
    if (source.cols() == 0) return 0.0;
    const float nn2 = static_cast<float>(options.nn_gate_m * options.nn_gate_m);
    Eigen::Index supported = 0;
    const Eigen::Matrix3f R = T_target_source.topLeftCorner<3, 3>().cast<float>();
    const Eigen::Vector3f t = T_target_source.topRightCorner<3, 1>().cast<float>();
    for (Eigen::Index i = 0; i < source.cols(); ++i) {
      const Eigen::Vector3f p = R * source.col(i) + t;
      const auto found = target_tree.nearest_within(p, nn2);
      if (!found) continue;
      const std::uint32_t j = found->first;
      const Eigen::Vector3f q = target_tree.points().col(j);
      if (!has_plane(target_normals.col(j))) continue;
      if (std::abs(target_normals.col(j).dot(upf)) > max_normal_vertical) continue;
      if (std::abs(target_normals.col(j).dot(p - q)) <= options.plane_gate_m) ++supported;
    }
    return static_cast<double>(supported) / static_cast<double>(source.cols());
  }

  /// Checks T_target_source against its symmetric alternatives. `source` is
  /// the dense source cloud, `target_tree` the dense target's tree and
  /// `target_normals` one unit normal per target point.
  SymmetryCheckResult check(const Points3f& source, const Transform& T_target_source, const KdTree3f& target_tree,
                            const Points3f& target_normals) const {
    validate();
    if (target_normals.cols() != target_tree.size()) {
      throw invalid_argument("SymmetryCheck: " + std::to_string(target_normals.cols()) + " normals for " +
                             std::to_string(target_tree.size()) + " target points");
    }
    if (source.cols() < 6) throw invalid_argument("SymmetryCheck: the source needs at least 6 points");
    if (!T_target_source.allFinite()) throw invalid_argument("SymmetryCheck: the answer is not finite");
    SymmetryCheckResult result;
    if (!options.enabled) return result;

    const Points3f sample = stride_subset(source, options.max_source_points);
    const Points3f refine_sample = stride_subset(source, std::min(options.refine_source_points, options.max_source_points));

    // Axes: the vertical is the principal normal direction nearest the
    // target's z (floor and ceiling, or the ground); the wall normals are the
    // Manhattan orientation of the other normals (angle-quadrupled mean).
    Eigen::Vector3d up, wall_a, wall_b;
    dominant_axes(target_normals, up, wall_a, wall_b);
    result.vertical = up;
    result.answer_support = support(sample, T_target_source, target_tree, target_normals, up, options.max_normal_vertical);
    const Eigen::Vector3d centre = (T_target_source.topLeftCorner<3, 3>() * sample.cast<double>().rowwise().mean() +
                                    T_target_source.topRightCorner<3, 1>());
    struct Turn {
      const char* name;
      Eigen::Vector3d axis;
      double angle;
    };
    struct Shift {
      std::string name;
      Eigen::Vector3d offset;
    };
    std::vector<Shift> shifts;
    const bool room = horizontal_std(target_tree.points(), up) < options.shifts_below_std_m;
    const std::vector<double>& shift_lengths = room ? options.shifts_m : options.street_shifts_m;
    if (!room && !shift_lengths.empty()) {
      result.answer_structure_support =
          support(sample, T_target_source, target_tree, target_normals, up, options.street_max_normal_vertical);
    }
    if (!shift_lengths.empty()) {
      const Eigen::Vector3d axis = less_constrained(target_normals, wall_a, wall_b);
      for (double d : shift_lengths) {
        for (double sign : {1.0, -1.0}) {
          shifts.push_back({(sign > 0 ? "+" : "-") + std::to_string(options.metres_per_unit * d).substr(0, 4) +
                                " m along the less constrained wall axis",
                            sign * d * axis});
        }
      }
    }
    std::vector<Turn> turns = {{"+90 deg about the vertical", up, 0.5 * detail::kPi},
                               {"-90 deg about the vertical", up, -0.5 * detail::kPi},
                               {"180 deg about the vertical", up, detail::kPi}};
    if (options.flip_about_walls) {
      turns.push_back({"180 deg about the first wall normal", wall_a, detail::kPi});
      turns.push_back({"180 deg about the second wall normal", wall_b, detail::kPi});
    }

    const PointToPlaneIcp icp =
        brief_point_to_plane(options.refine_iterations, options.refine_start_gate_m, options.refine_final_gate_m);
    std::vector<std::pair<std::string, Transform>> moves;
    for (const Turn& turn : turns) {
      Transform turned = Transform::Identity();
      const Eigen::Matrix3d R = Eigen::AngleAxisd(turn.angle, turn.axis).toRotationMatrix();
      turned.topLeftCorner<3, 3>() = R;
      turned.topRightCorner<3, 1>() = centre - R * centre;  // about the axis through the centre
      if (options.max_tilt_deg < 180.0 && tilt_deg(turned * T_target_source) > options.max_tilt_deg) continue;
      moves.emplace_back(turn.name, turned);
    }
    const std::size_t turn_count = moves.size();
    for (const Shift& shift : shifts) {
      Transform shifted = Transform::Identity();
      shifted.topRightCorner<3, 1>() = shift.offset;
      moves.emplace_back(shift.name, shifted);
    }
    result.alternatives.resize(moves.size());
    parallel_for(options.threads, static_cast<std::ptrdiff_t>(moves.size()), [&](std::ptrdiff_t m) {
      const auto& move = moves[static_cast<std::size_t>(m)];
      SymmetryAlternative& alt = result.alternatives[static_cast<std::size_t>(m)];
      alt.name = move.first;
      const bool street_shift = static_cast<std::size_t>(m) >= turn_count && !room;
      alt.required_margin = street_shift ? options.street_shift_margin : options.min_support_margin;
      alt.T_target_source = move.second * T_target_source;
      if (options.refine_iterations > 0) {
        alt.T_target_source = icp.refine(refine_sample, target_tree, target_normals, alt.T_target_source).T_target_source;
      }
      alt.structure_only = street_shift;
      alt.support = support(sample, alt.T_target_source, target_tree, target_normals, up,
                            street_shift ? options.street_max_normal_vertical : options.max_normal_vertical);
      alt.same_as_answer = same_pose(alt.T_target_source, T_target_source);
    });
    const auto answer_support_for = [&result](const SymmetryAlternative& alt) {
      return alt.structure_only ? result.answer_structure_support : result.answer_support;
    };
    int failed = -1;  // the alternative with the least margin among those within theirs
    double failed_margin = 0.0;
    for (std::size_t a = 0; a < result.alternatives.size(); ++a) {
      const SymmetryAlternative& alt = result.alternatives[a];
      if (alt.same_as_answer) {
        const bool better = alt.support - answer_support_for(alt) > options.min_support_margin;
        if (better && (result.better_nearby < 0 ||
                       alt.support > result.alternatives[static_cast<std::size_t>(result.better_nearby)].support)) {
          result.better_nearby = static_cast<int>(a);
        }
        continue;
      }
      const double margin = answer_support_for(alt) - alt.support;
      if (result.best_alternative < 0 || margin < result.margin) {
        result.best_alternative = static_cast<int>(a);
        result.best_alternative_support = alt.support;
        result.margin = margin;
      }
      if (margin < alt.required_margin && (failed < 0 || margin < failed_margin)) {
        failed = static_cast<int>(a);
        failed_margin = margin;
      }
    }
    if (result.best_alternative < 0) result.margin = 1.0;
    if (failed >= 0) {
      result.ok = false;
      const SymmetryAlternative& best = result.alternatives[static_cast<std::size_t>(failed)];
      result.message = std::string("ambiguous: the answer turned ") + best.name + " is " +
                       (failed_margin < 0.0 ? "better" : "about as well") + " supported (" +
                       std::to_string(best.support * 100.0) + "% of the points on target " +
                       (best.structure_only ? "structure" : "surfaces") + " against " +
                       std::to_string(answer_support_for(best) * 100.0) + "%, margin below " +
                       std::to_string(best.required_margin * 100.0) + " points): a symmetric scene?";
    }
    return result;
  }

  /// Of two wall axes, the one the normals constrain less (along the street or corridor).
  static Eigen::Vector3d less_constrained(const Points3f& normals, const Eigen::Vector3d& wall_a, const Eigen::Vector3d& wall_b) {
    double weight_a = 0.0, weight_b = 0.0;
    for (Eigen::Index j = 0; j < normals.cols(); ++j) {
      const Eigen::Vector3d n = normals.col(j).cast<double>();
      weight_a += n.dot(wall_a) * n.dot(wall_a);
      weight_b += n.dot(wall_b) * n.dot(wall_b);
    }
    return weight_a < weight_b ? wall_a : wall_b;
  }

  /// Largest principal standard deviation of the cloud in the plane normal to `up`.
  static double horizontal_std(const Points3f& cloud, const Eigen::Vector3d& up) {
    const Eigen::Vector3d e1 = up.unitOrthogonal(), e2 = up.cross(e1);
    const Eigen::Vector3d mean = cloud.cast<double>().rowwise().mean();
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    for (Eigen::Index j = 0; j < cloud.cols(); ++j) {
      const Eigen::Vector3d d = cloud.col(j).cast<double>() - mean;
      const Eigen::Vector2d h(d.dot(e1), d.dot(e2));
      cov += h * h.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov / static_cast<double>(std::max<Eigen::Index>(1, cloud.cols())));
    return std::sqrt(std::max(0.0, eig.eigenvalues()(1)));
  }

  /// The vertical (the principal normal direction nearest z: floor and
  /// ceiling, or the ground) and the wall normals (the Manhattan orientation
  /// of the other normals, an angle-quadrupled mean).
  static void dominant_axes(const Points3f& normals, Eigen::Vector3d& up, Eigen::Vector3d& wall_a, Eigen::Vector3d& wall_b) {
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (Eigen::Index j = 0; j < normals.cols(); ++j) {
      const Eigen::Vector3d n = normals.col(j).cast<double>();
      scatter += n * n.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
    int best = 2;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(eig.eigenvectors()(2, k)) > std::abs(eig.eigenvectors()(2, best))) best = k;
    }
    up = eig.eigenvectors().col(best).normalized();
    if (up.z() < 0.0) up = -up;
    const Eigen::Vector3d e1 = up.unitOrthogonal(), e2 = up.cross(e1);
    double c4 = 0.0, s4 = 0.0;
    for (Eigen::Index j = 0; j < normals.cols(); ++j) {
      const Eigen::Vector3d n = normals.col(j).cast<double>();
      const double x = n.dot(e1), y = n.dot(e2), w = x * x + y * y;
      if (w < 0.8) continue;  // walls only (normals within ~27 degrees of horizontal)
      const double theta = std::atan2(y, x);
      c4 += w * std::cos(4.0 * theta);
      s4 += w * std::sin(4.0 * theta);
    }
    const double phi = 0.25 * std::atan2(s4, c4);
    wall_a = std::cos(phi) * e1 + std::sin(phi) * e2;
    wall_b = up.cross(wall_a);
  }
 private:
  void validate() const {
    const SymmetryCheckOptions& o = options;
    if (!(o.shifts_below_std_m >= 0.0)) throw invalid_argument("SymmetryCheckOptions: shifts_below_std_m must be >= 0");
    if (o.max_source_points < 6 || o.refine_source_points < 6) {
      throw invalid_argument("SymmetryCheckOptions: max_source_points and refine_source_points must be >= 6");
    }
    for (double d : o.shifts_m) {
      if (!(d > 0.0 && std::isfinite(d))) throw invalid_argument("SymmetryCheckOptions: shifts_m must be finite and > 0");
    }
    for (double d : o.street_shifts_m) {
      if (!(d > 0.0 && std::isfinite(d))) throw invalid_argument("SymmetryCheckOptions: street_shifts_m must be finite and > 0");
    }
    if (!(o.street_shift_margin >= -1.0 && o.street_shift_margin <= 1.0)) {
      throw invalid_argument("SymmetryCheckOptions: street_shift_margin must be in [-1, 1]");
    }
    if (!(o.nn_gate_m > 0.0) || !(o.plane_gate_m > 0.0)) throw invalid_argument("SymmetryCheckOptions: gates must be > 0");
    if (!(o.max_normal_vertical > 0.0 && o.max_normal_vertical <= 1.0) ||
        !(o.street_max_normal_vertical > 0.0 && o.street_max_normal_vertical <= 1.0)) {
      throw invalid_argument("SymmetryCheckOptions: max_normal_vertical and street_max_normal_vertical must be in (0, 1]");
    }
    if (o.threads < 1) throw invalid_argument("SymmetryCheckOptions: threads must be >= 1");
    require_valid(UprightPriorOptions{o.max_tilt_deg}, "SymmetryCheckOptions");
    if (!(o.metres_per_unit > 0.0 && std::isfinite(o.metres_per_unit))) {
      throw invalid_argument("SymmetryCheckOptions: metres_per_unit must be finite and > 0");
    }
    if (o.refine_iterations < 0) throw invalid_argument("SymmetryCheckOptions: refine_iterations must be >= 0");
    if (!(o.refine_start_gate_m > 0.0) || !(o.refine_final_gate_m > 0.0) || o.refine_final_gate_m > o.refine_start_gate_m) {
      throw invalid_argument("SymmetryCheckOptions: need 0 < refine_final_gate_m <= refine_start_gate_m");
    }
    if (!(o.same_rotation_deg >= 0.0) || !(o.same_translation_m >= 0.0)) {
      throw invalid_argument("SymmetryCheckOptions: same_rotation_deg and same_translation_m must be >= 0");
    }
    if (!(o.min_support_margin >= 0.0 && o.min_support_margin < 1.0)) {
      throw invalid_argument("SymmetryCheckOptions: min_support_margin must be in [0, 1)");
    }
  }

  bool same_pose(const Transform& a, const Transform& b) const {
    const Eigen::Matrix3d dR = a.topLeftCorner<3, 3>().transpose() * b.topLeftCorner<3, 3>();
    const double angle = detail::arccos_angle_deg(dR);
    const double shift = (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
    return angle < options.same_rotation_deg && shift < options.same_translation_m;
  }
};

}  // namespace eadreg

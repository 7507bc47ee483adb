#pragma once
// The coordinates the stages run in: the input minus an origin (subtracted
// in double, before the float stages) and divided by the scene scale s
// (docs/pipeline.md, docs/indoor.md).
#include <Eigen/Core>

#include "eadreg/core/transform.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/pipeline/result.hpp"

namespace eadreg {

/// The local origin of a cloud with this centroid: zero within
/// `recentre_beyond_m` of the origin (sensor-frame scans are not shifted),
/// else the centroid (InputOptions::recentre_beyond_m).
inline Eigen::Vector3d local_origin(const Eigen::Vector3d& centroid, double recentre_beyond_m) {
  return centroid.norm() <= recentre_beyond_m ? Eigen::Vector3d::Zero() : centroid;
}

/// A pair's local coordinates: source points p_local = (p - o_s) / s,
/// target points (q - o_t) / s. An input-frame T_target_source is then
/// translation(o_t) * [R | s t_local] * translation(-o_s).
struct LocalFrame {
  Eigen::Vector3d source_origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_origin = Eigen::Vector3d::Zero();
  double scale = 1.0;

  /// An input-frame T_target_source (a motion prior) in local coordinates.
  Transform to_local(const Transform& T) const {
    Transform local = T;
    local.block<3, 1>(0, 3) += T.block<3, 3>(0, 0) * source_origin - target_origin;
    local.block<3, 1>(0, 3) /= scale;
    return local;
  }

  /// The result's transforms and information matrix in input coordinates.
  void to_input(RegistrationResult& r) const {
    r.scale = scale;
    if (scale != 1.0) unscale(r);
    if (!source_origin.isZero() || !target_origin.isZero()) shift_back(r);
  }

 private:
  void unscale(RegistrationResult& r) const {
    const auto unscale_one = [this](Transform& T) { T.block<3, 1>(0, 3) *= scale; };
    unscale_one(r.T_target_source);
    unscale_one(r.T_coarse);
    for (Transform& T : r.T_fine_steps) unscale_one(T);
    // The translation part of the tangent (v) is in scaled units: v = s v_local.
    Information6d D_inverse = Information6d::Identity();
    D_inverse.bottomRightCorner<3, 3>() /= scale;
    r.information = D_inverse * r.information * D_inverse;
  }

  void shift_back(RegistrationResult& r) const {
    const Eigen::Vector3d& o_s = source_origin;
    const Eigen::Vector3d& o_t = target_origin;
    const auto shift_back_one = [&o_s, &o_t](Transform& T) { T.block<3, 1>(0, 3) += o_t - T.block<3, 3>(0, 0) * o_s; };
    shift_back_one(r.T_target_source);
    shift_back_one(r.T_coarse);
    for (Transform& T : r.T_fine_steps) shift_back_one(T);
    // The perturbation [Exp(w) | v] rotates about the target's local
    // origin; about the input origin it is (w, v + o_t x w) = A (w, v).
    Information6d A_inverse = Information6d::Identity();
    A_inverse.bottomLeftCorner<3, 3>() = -skew(o_t);
    r.information = A_inverse.transpose() * r.information * A_inverse;
  }
};

}  // namespace eadreg

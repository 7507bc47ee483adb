// eadreg demo (first version, geometry core only). Until the learned
// pipeline lands, this exercises what exists end to end on a synthetic pair:
// a scene of planes and boxes is sampled twice, the source sample is moved by
// a known random T_target_source, both clouds are voxel-downsampled and
// subset as the pipeline will do, correspondences come from the k-d tree
// using the ground truth (plus 30% random outliers with weight zero), and
// the weighted Kabsch solver (eq. 9) estimates T_target_source.
// Correspondences come from the ground truth, so this checks the geometry,
// not the networks. Exit status: 0 on success (RTE < 2 m, RRE < 5°).
//
// Usage: example_demo [seed]
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <random>
#include <string>

#include <eadreg/core/metrics.hpp>
#include <eadreg/core/transform.hpp>
#include <eadreg/sampling/random_subset.hpp>
#include <eadreg/sampling/voxel_grid.hpp>
#include <eadreg/search/kdtree.hpp>
#include <eadreg/solver/weighted_kabsch.hpp>

namespace {
// n points on a ground plane, a wall and two boxes, with 1 cm noise; the
// scene frame is the target frame.
eadreg::Points3f sample_scene(Eigen::Index n, std::mt19937_64& rng) {
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  const auto in = [&](float lo, float hi) { return lo + (hi - lo) * unit(rng); };
  // Boxes as min/max corners; a point goes on one of the five visible faces.
  const Eigen::Vector3f box_lo[2] = {{5, -4, 0}, {-12, 6, 0}}, box_hi[2] = {{9, 2, 3}, {-8, 14, 6}};
  eadreg::Points3f points(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const float surface = unit(rng);
    Eigen::Vector3f p;
    if (surface < 0.55f) {
      p = {in(-30, 30), in(-30, 30), 0.0f};  // ground
    } else if (surface < 0.75f) {
      p = {25.0f, in(-30, 30), in(0, 8)};  // wall
    } else {
      const int b = surface < 0.87f ? 0 : 1;
      p = {in(box_lo[b].x(), box_hi[b].x()), in(box_lo[b].y(), box_hi[b].y()), in(box_lo[b].z(), box_hi[b].z())};
      const int face = static_cast<int>(unit(rng) * 5.0f) % 5;  // x-, x+, y-, y+, top
      if (face == 4) {
        p.z() = box_hi[b].z();
      } else {
        const int axis = face / 2;
        p(axis) = face % 2 == 0 ? box_lo[b](axis) : box_hi[b](axis);
      }
    }
    points.col(i) = p + Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
  }
  return points;
}

double elapsed_ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since).count();
}
}  // namespace

int main(int argc, char** argv) {
  try {
    const std::uint64_t seed = argc > 1 ? std::stoull(argv[1]) : 7;
    std::mt19937_64 rng(seed);
    const eadreg::Transform T_target_source = eadreg::random_rigid_transform(rng, 20.0, 8.0);

    const auto start = std::chrono::steady_clock::now();
    const eadreg::Points3f target_raw = sample_scene(120000, rng);
    const eadreg::Points3f source_raw =
        eadreg::transform_points(eadreg::inverse_rigid(T_target_source), sample_scene(120000, rng));

    // Preprocessing as DESIGN.md §1: voxel 0.3 m, then 16384 points.
    const auto t_pre = std::chrono::steady_clock::now();
    const auto source_voxels = eadreg::voxel_grid(source_raw);
    const auto target_voxels = eadreg::voxel_grid(target_raw);
    const auto source = eadreg::random_subset(source_voxels.points, 16384, seed + 1);
    const auto target = eadreg::random_subset(target_voxels.points, 16384, seed + 2);
    const double preprocess_ms = elapsed_ms(t_pre);

    // Ground-truth correspondences: nearest target point to each warped
    // source point; then 30% replaced by random targets with weight zero.
    const auto t_corr = std::chrono::steady_clock::now();
    const eadreg::KdTree3f target_tree(target.points);
    const eadreg::Points3f warped = eadreg::transform_points(T_target_source, source.points);
    const Eigen::Index n = source.points.cols();
    eadreg::Points3f matched(3, n);
    Eigen::VectorXd weights = Eigen::VectorXd::Ones(n);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::uniform_int_distribution<Eigen::Index> any_target(0, target.points.cols() - 1);
    Eigen::Index outliers = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      matched.col(i) = target.points.col(target_tree.nearest(warped.col(i)).first);
      if (unit(rng) < 0.3) {
        matched.col(i) = target.points.col(any_target(rng));
        weights(i) = 0.0;
        ++outliers;
      }
    }
    const double correspondence_ms = elapsed_ms(t_corr);

    const auto t_solve = std::chrono::steady_clock::now();
    const auto solved = eadreg::weighted_kabsch(source.points, matched, weights);
    const double solve_ms = elapsed_ms(t_solve);
    const double total_ms = elapsed_ms(start);

    const Eigen::IOFormat matrix_format(6, 0, " ", "\n", "  [", "]");
    std::cout << "eadreg demo (geometry core; the learned pipeline is not in place yet), seed " << seed << "\n"
              << "  source: " << source_raw.cols() << " points -> " << source_voxels.points.cols()
              << " voxels (0.3 m) -> " << n << " sampled\n"
              << "  target: " << target_raw.cols() << " points -> " << target_voxels.points.cols()
              << " voxels (0.3 m) -> " << target.points.cols() << " sampled\n"
              << "  correspondences: " << n << " from the ground truth, " << outliers
              << " replaced by random outliers with weight 0\n"
              << "  solver status: " << eadreg::to_string(solved.status)
              << ", effective points " << solved.effective_points << "\n\n"
              << "ground truth T_target_source:\n" << T_target_source.format(matrix_format) << "\n"
              << "estimated T_target_source:\n" << solved.T_target_source.format(matrix_format) << "\n\n";
    if (!solved.ok()) {
      std::cout << "FAILED: the solver could not produce a transform\n";
      return 2;
    }
    const auto metrics = eadreg::evaluate_pair(solved.T_target_source, T_target_source, total_ms);
    // What the weights are worth: the same correspondences, outliers included.
    const auto unweighted = eadreg::weighted_kabsch(source.points, matched, Eigen::VectorXd::Ones(n));
    const auto unweighted_metrics =
        eadreg::evaluate_pair(unweighted.ok() ? unweighted.T_target_source : eadreg::Transform::Identity(),
                              T_target_source);
    std::cout << "RTE " << metrics.rte_m << " m, RRE " << metrics.rre_deg << " deg -> "
              << (metrics.success ? "success" : "FAILURE") << " (RTE < 2 m and RRE < 5 deg)\n"
              << "(with the outliers at weight 1: RTE " << unweighted_metrics.rte_m << " m, RRE "
              << unweighted_metrics.rre_deg << " deg)\n"
              << "time: preprocess " << preprocess_ms << " ms, correspondences " << correspondence_ms
              << " ms, solver " << solve_ms << " ms, total with scene sampling " << total_ms << " ms\n";
    return metrics.success ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "demo failed: " << e.what() << "\n";
    return 3;
  }
}

// Tests of the collapse check (include/eadreg/solver/collapse_check.hpp) on
// a synthetic straight street seen from two sensors 36 m apart.
#include <catch2/catch.hpp>

#include <random>
#include <vector>

#include "eadreg/core/transform.hpp"
#include "eadreg/search/kdtree.hpp"
#include "eadreg/solver/collapse_check.hpp"

namespace {

// Points of the street (ground, two facades, posts that face along it) with
// a unit normal each, in the world frame; x runs along the street.
struct Street {
  std::vector<Eigen::Vector3f> points, normals;

  void patch(const Eigen::Vector3d& corner, const Eigen::Vector3d& u, const Eigen::Vector3d& v, double spacing,
             std::mt19937& rng) {
    std::uniform_real_distribution<double> jitter(-0.4, 0.4);
    const Eigen::Vector3d n = u.cross(v).normalized();
    const int nu = std::max(1, static_cast<int>(u.norm() / spacing)), nv = std::max(1, static_cast<int>(v.norm() / spacing));
    for (int i = 0; i < nu; ++i) {
      for (int j = 0; j < nv; ++j) {
        points.push_back((corner + u * ((i + 0.5 + jitter(rng)) / nu) + v * ((j + 0.5 + jitter(rng)) / nv)).cast<float>());
        normals.push_back(n.cast<float>());
      }
    }
  }
  void post(double x, double y, std::mt19937& rng) {
    const double h = 0.3, sp = 0.1;
    patch({x - h, y - h, 0}, {0, 2 * h, 0}, {0, 0, 3}, sp, rng);      // faces -x
    patch({x + h, y - h, 0}, {0, 0, 3}, {0, 2 * h, 0}, sp, rng);      // faces +x
    patch({x - h, y - h, 0}, {0, 0, 3}, {2 * h, 0, 0}, sp, rng);      // faces -y
    patch({x - h, y + h, 0}, {2 * h, 0, 0}, {0, 0, 3}, sp, rng);      // faces +y
  }
  // Both sides: buildings of irregular widths, each set back from the kerb
  // by its own depth, and the steps between them (facing along x).
  void facades(std::mt19937& rng) {
    std::mt19937 layout(1);  // one layout for both samplings
    std::uniform_real_distribution<double> width(6.0, 15.0), setback(9.0, 12.0);
    for (double side : {-1.0, 1.0}) {
      double x = -60.0, previous = setback(layout);
      while (x < 60.0) {
        const double x1 = std::min(60.0, x + width(layout)), y = setback(layout);
        const Eigen::Vector3d along(x1 - x, 0, 0), up(0, 0, 8);
        if (side > 0) patch({x, y, 0}, along, up, 0.3, rng);           // faces -y
        else patch({x, -y, 0}, up, along, 0.3, rng);                   // faces +y
        const double near = std::min(previous, y), far = std::max(previous, y);
        const Eigen::Vector3d step(0, side * (far - near), 0);
        if (x > -60.0) patch({x, side * near, 0}, side > 0 ? up : step, side > 0 ? step : up, 0.3, rng);
        previous = y;
        x = x1;
      }
    }
  }
  static Street make(unsigned seed) {
    std::mt19937 rng(seed);
    Street s;
    s.patch({-60, -10, 0}, {120, 0, 0}, {0, 20, 0}, 0.5, rng);  // ground, +z
    s.facades(rng);
    const double xs[] = {-47, -31, -22, -9, 4, 13, 29, 41, 52};
    for (int i = 0; i < 9; ++i) s.post(xs[i], i % 2 ? 7.0 : -7.0, rng);
    return s;
  }
  // The points within `range` of (x, 0), in the frame of a sensor there.
  void seen_from(double x, double range, eadreg::Points3f& cloud, eadreg::Points3f* cloud_normals) const {
    std::vector<std::size_t> kept;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (std::hypot(points[i].x() - x, points[i].y()) <= range) kept.push_back(i);
    }
    cloud.resize(3, static_cast<Eigen::Index>(kept.size()));
    if (cloud_normals) cloud_normals->resize(3, cloud.cols());
    for (std::size_t k = 0; k < kept.size(); ++k) {
      cloud.col(static_cast<Eigen::Index>(k)) = points[kept[k]] - Eigen::Vector3f(static_cast<float>(x), 0, 0);
      if (cloud_normals) cloud_normals->col(static_cast<Eigen::Index>(k)) = normals[kept[k]];
    }
  }
};

struct Pair {
  eadreg::Points3f source, target, target_normals;
  eadreg::Transform T_target_source = eadreg::Transform::Identity();
};

// Target at x = 0, source 36 m along the street: a third of the view shared.
Pair far_pair() {
  Pair p;
  Street::make(5).seen_from(0.0, 35.0, p.target, &p.target_normals);
  Street::make(6).seen_from(36.0, 35.0, p.source, nullptr);
  p.T_target_source(0, 3) = 36.0;
  return p;
}

}  // namespace

TEST_CASE("collapse: an answer collapsed along a straight street is caught, the right one is kept", "[collapse]") {
  const Pair p = far_pair();
  const eadreg::KdTree3f tree(p.target);
  const eadreg::SymmetryCheck scoring;
  const eadreg::CollapseCheck check;
  const eadreg::CollapseCheckResult right = check.check(p.source, p.T_target_source, tree, p.target_normals, scoring, 0.0);
  CAPTURE(right.ratio, right.best_shift, right.answer_support, right.message);
  CHECK(right.ok);
  CHECK(right.ratio < 0.9);
  // No motion: facades on facades and ground on ground, every post off.
  const eadreg::Transform collapsed = eadreg::Transform::Identity();
  const eadreg::CollapseCheckResult wrong = check.check(p.source, collapsed, tree, p.target_normals, scoring, 0.0);
  CAPTURE(wrong.ratio, wrong.best_shift, wrong.answer_support, wrong.message);
  CHECK_FALSE(wrong.ok);
  CHECK(wrong.ratio > 1.0);
  CHECK(wrong.best_shift == Approx(36.0).margin(2.0));
  CHECK(wrong.message.find("along the less constrained wall axis") != std::string::npos);
  // Above the weak-direction gate, or disabled, it does not run.
  CHECK(check.check(p.source, collapsed, tree, p.target_normals, scoring, 0.5).ok);
  eadreg::CollapseCheckOptions off;
  off.enabled = false;
  CHECK(eadreg::CollapseCheck{off}.check(p.source, collapsed, tree, p.target_normals, scoring, 0.0).ok);
}

TEST_CASE("collapse: several threads give one thread's result", "[collapse][parallel]") {
  const Pair p = far_pair();
  const eadreg::KdTree3f tree(p.target);
  eadreg::CollapseCheckOptions threaded;
  threaded.threads = 2;
  const eadreg::SymmetryCheck scoring;
  const auto one = eadreg::CollapseCheck{}.check(p.source, eadreg::Transform::Identity(), tree, p.target_normals, scoring, 0.0);
  const auto two = eadreg::CollapseCheck{threaded}.check(p.source, eadreg::Transform::Identity(), tree, p.target_normals, scoring, 0.0);
  CHECK(one.ratio == two.ratio);
  CHECK(one.best_shift == two.best_shift);
}

TEST_CASE("collapse: bad options throw eadreg::invalid_argument", "[collapse]") {
  const auto refused = [](void (*set)(eadreg::CollapseCheckOptions&)) {
    eadreg::CollapseCheckOptions o;
    set(o);
    return eadreg::CollapseCheck{o};
  };
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.step_m = 0.0; }).validate(), eadreg::invalid_argument);
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.max_shift_m = 1.0; }).validate(), eadreg::invalid_argument);
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.max_support_ratio = 1.5; }).validate(), eadreg::invalid_argument);
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.refined_shifts = 0; }).validate(), eadreg::invalid_argument);
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.threads = 0; }).validate(), eadreg::invalid_argument);
  CHECK_THROWS_AS(refused([](eadreg::CollapseCheckOptions& o) { o.below_weak_direction_support = -1.0; }).validate(),
                  eadreg::invalid_argument);
}

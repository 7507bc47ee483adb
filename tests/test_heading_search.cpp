// Tests of the heading search (include/eadreg/pipeline/heading_search.hpp)
// and the yaw profiles it compares (include/eadreg/features/yaw_profile.hpp).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <eadreg/eadreg.hpp>
#include <eadreg/pipeline/heading_search.hpp>
#include <eadreg/sampling/voxel_grid.hpp>

#include "suburban_pair.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

double yaw_deg(const eadreg::Transform& T) { return std::atan2(T(1, 0), T(0, 0)) * 180.0 / kPi; }
double angle_between_deg(double a, double b) { return std::abs(std::remainder(a - b, 360.0)); }

// The suburban pair with its source turned by `deg` about the sensor's z:
// the source points and the ground truth of the turned pair.
struct TurnedPair {
  eadreg::Points3f source, target;
  eadreg::Transform T_target_source;
};
TurnedPair turned_pair(double deg) {
  const eadreg::sim::ScanPair& pair = eadreg_test::suburban_pair();
  const eadreg::Transform turn = eadreg::heading_turn(deg * kPi / 180.0);
  TurnedPair t;
  t.source = turn.topLeftCorner<3, 3>().cast<float>() * pair.source.xyz;
  t.target = pair.target.xyz;
  t.T_target_source = pair.T_target_source * turn.transpose();
  return t;
}

}  // namespace

TEST_CASE("heading: the best agreement of the yaw profiles is the turn between the scans", "[heading]") {
  for (double deg : {-150.0, -60.0, 45.0, 120.0, 180.0}) {
    const TurnedPair p = turned_pair(deg);
    const std::vector<double> headings = eadreg::source_headings(p.source, p.target, eadreg::HeadingSearchOptions{});
    // The two best estimates, then the source as given unless one of them was.
    REQUIRE(headings.size() >= 2);
    REQUIRE(headings.size() <= 3);
    CHECK(std::count(headings.begin(), headings.end(), 0.0) == 1);
    CAPTURE(deg, headings[0] * 180.0 / kPi, headings[1] * 180.0 / kPi, yaw_deg(p.T_target_source));
    // Turning the source by one of them leaves the pair's own small turn (a
    // street looks alike both ways: the other is about 180 degrees off).
    const bool found = angle_between_deg(headings[0] * 180.0 / kPi, yaw_deg(p.T_target_source)) < 12.0 ||
                       angle_between_deg(headings[1] * 180.0 / kPi, yaw_deg(p.T_target_source)) < 12.0;
    CHECK(found);
  }
  // A pair facing the same way: the source as given first.
  const TurnedPair same = turned_pair(0.0);
  const std::vector<double> forward = eadreg::source_headings(same.source, same.target, eadreg::HeadingSearchOptions{});
  REQUIRE_FALSE(forward.empty());
  CHECK(forward[0] == 0.0);
  eadreg::HeadingSearchOptions off;
  off.enabled = false;
  CHECK(eadreg::source_headings(turned_pair(120.0).source, same.target, off) == std::vector<double>{0.0});
}

TEST_CASE("heading: a source seen from the other direction is registered with the learned model", "[heading]") {
  eadreg::AlignOptions options;
  options.model = eadreg::Model::load(std::string(EADREG_SOURCE_DIR) + "/models/eadreg.eadw");
  const TurnedPair p = turned_pair(150.0);
  const eadreg::RegistrationResult r = eadreg::align(p.source, p.target, options);
  CAPTURE(eadreg::to_string(r.status), r.message);
  CHECK(r.ok());
  CHECK(eadreg::relative_translation_error_m(r.T_target_source, p.T_target_source) < 0.3);
  CHECK(eadreg::relative_rotation_error_deg(r.T_target_source, p.T_target_source) < 1.0);
  // Without the search the learned stages see the source as given: no right answer.
  options.pipeline.heading.enabled = false;
  const eadreg::RegistrationResult as_given = eadreg::align(p.source, p.target, options);
  CAPTURE(eadreg::to_string(as_given.status), as_given.message);
  CHECK_FALSE((as_given.ok() && eadreg::relative_translation_error_m(as_given.T_target_source, p.T_target_source) < 2.0));
}

TEST_CASE("heading: bad profile options throw eadreg::invalid_argument", "[heading]") {
  const eadreg::Points3f cloud = eadreg_test::suburban_pair().target.xyz;
  eadreg::YawProfileOptions o;
  o.sectors = 2;
  CHECK_THROWS_AS(eadreg::yaw_profile(cloud, o), eadreg::invalid_argument);
  o = {};
  o.max_range_m = -1.0;
  CHECK_THROWS_AS(eadreg::yaw_profile(cloud, o), eadreg::invalid_argument);
  o = {};
  o.ground_quantile = 2.0;
  CHECK_THROWS_AS(eadreg::yaw_profile(cloud, o), eadreg::invalid_argument);
  CHECK_THROWS_AS(eadreg::yaw_agreement(eadreg::YawProfile::Zero(20, 60), eadreg::YawProfile::Zero(20, 30)),
                  eadreg::invalid_argument);
}

namespace {

// A result at `yaw` degrees with the given status and supports.
eadreg::RegistrationResult trial(double yaw, eadreg::Status status, double structure, double weak_direction) {
  eadreg::RegistrationResult r;
  r.T_target_source = eadreg::heading_turn(yaw * kPi / 180.0);
  r.status = status;
  r.structure_ratio = structure;
  r.weak_direction_support = weak_direction;
  return r;
}

// best_heading over `trials`, as if found at `headings` (radians; by default
// turned ones, so that only support settles an answer).
eadreg::RegistrationResult best_of_trials(const std::vector<eadreg::RegistrationResult>& trials, int* calls,
                                          std::vector<double> headings = {}) {
  if (headings.empty()) headings.assign(trials.size(), 1.0);
  return eadreg::best_heading(headings, eadreg::HeadingSearchOptions{}, [&](double, int i) {
    ++*calls;
    return trials[static_cast<std::size_t>(i)];
  });
}

}  // namespace

TEST_CASE("heading: answers of different headings are compared by their support", "[heading]") {
  using eadreg::Status;
  int calls = 0;
  // A settled ok answer ends the search; so does any ok answer of the source as given.
  CHECK(best_of_trials({trial(0, Status::ok, 0.3, 0.6), trial(180, Status::ok, 0.3, 0.6)}, &calls).ok());
  CHECK(calls == 1);
  calls = 0;
  CHECK(best_of_trials({trial(0, Status::ok, 0.1, 0.1), trial(180, Status::ok, 0.3, 0.6)}, &calls, {0.0, 3.14}).ok());
  CHECK(calls == 1);
  // A thin ok answer (a street seen the wrong way round) loses to a far better supported one.
  calls = 0;
  const eadreg::RegistrationResult right =
      best_of_trials({trial(36, Status::ok, 0.064, 0.15), trial(-138, Status::ok, 0.26, 0.61)}, &calls);
  CHECK(calls == 2);
  CHECK(right.ok());
  CHECK(right.structure_ratio == 0.26);
  // An ok answer that a failed one of another heading comes close to: a room alike both ways.
  calls = 0;
  const eadreg::RegistrationResult room =
      best_of_trials({trial(0, Status::low_confidence, 0.47, 0.03), trial(180, Status::ok, 0.53, 0.07)}, &calls);
  CHECK(room.status == Status::ambiguous);
  CHECK(room.message.find("another heading") != std::string::npos);
  // The same answer found from two headings is not ambiguous.
  calls = 0;
  CHECK(best_of_trials({trial(0, Status::low_confidence, 0.47, 0.03), trial(2, Status::ok, 0.5, 0.1)}, &calls).ok());
  // No ok answer: the best failed one.
  calls = 0;
  CHECK(best_of_trials({trial(0, Status::low_confidence, 0.1, 0.0), trial(90, Status::low_confidence, 0.2, 0.0)}, &calls)
            .structure_ratio == 0.2);
}

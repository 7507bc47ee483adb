// A PCL program using eadreg through <eadreg/adapters/pcl.hpp>: every PCL
// point type with x, y, z is a cloud eadreg reads, and a simulated KITTI-like
// HDL-64E pair held in pcl::PointCloud<pcl::PointXYZI> registers through
// eadreg::align and through eadreg::pcl::Registration within 0.1 m / 0.5°.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <limits>
#include <string>
#include <tuple>
#include <typeinfo>

#include <pcl/point_types.h>

#include <eadreg/adapters/pcl.hpp>
#include <eadreg/sim/simulator.hpp>

namespace {

using SupportedPoints =
    std::tuple<pcl::PointXYZ, pcl::PointXYZI, pcl::PointXYZL, pcl::PointXYZRGB, pcl::PointXYZRGBA, pcl::PointXYZRGBL,
               pcl::PointXYZINormal, pcl::PointXYZRGBNormal, pcl::PointXYZLNormal, pcl::PointNormal,
               pcl::PointWithRange, pcl::PointWithViewpoint, pcl::PointWithScale, pcl::PointSurfel, pcl::InterestPoint>;

// Types without x, y, z must stay unsupported (a clear static_assert, not a wrong read).
static_assert(!eadreg::cloud_traits<pcl::PointCloud<pcl::Normal>>::is_specialized);
static_assert(!eadreg::cloud_traits<pcl::PointCloud<pcl::FPFHSignature33>>::is_specialized);

int failures = 0;
void check(bool condition, const std::string& what) {
  if (!condition) {
    std::printf("consumer_pcl: FAILED %s\n", what.c_str());
    ++failures;
  }
}

/// The traits read x, y, z of a two-point cloud of PointT, whatever else it
/// holds; both entry points compile for PointT.
template <typename PointT>
void check_traits(const char* name) {
  static_assert(eadreg::cloud_traits<pcl::PointCloud<PointT>>::is_specialized);
  [[maybe_unused]] const auto wrapper_align = &eadreg::pcl::Registration<PointT>::align;
  [[maybe_unused]] const auto one_call = &eadreg::align<pcl::PointCloud<PointT>, pcl::PointCloud<PointT>>;
  pcl::PointCloud<PointT> cloud;
  cloud.resize(2);
  for (int i = 0; i < 2; ++i) {
    cloud[i].x = 1.0f + 3 * i;
    cloud[i].y = 2.0f + 3 * i;
    cloud[i].z = 3.0f + 3 * i;
  }
  eadreg::Points3f expected(3, 2);
  expected << 1, 4, 2, 5, 3, 6;
  check(eadreg::cloud_size(cloud) == 2 && eadreg::to_points3f(cloud).isApprox(expected),
        std::string("traits of pcl::PointCloud<") + name + ">");
}
template <typename... Points>
void check_all_traits(std::tuple<Points...>*) {
  const char* names[] = {typeid(Points).name()...};
  int i = 0;
  (check_traits<Points>(names[i++]), ...);
}

pcl::PointCloud<pcl::PointXYZI> to_pcl(const eadreg::sim::SimulatedScan& scan) {
  pcl::PointCloud<pcl::PointXYZI> cloud;
  cloud.resize(scan.size());
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    cloud[i].x = scan.xyz(0, k);
    cloud[i].y = scan.xyz(1, k);
    cloud[i].z = scan.xyz(2, k);
    cloud[i].intensity = scan.intensity(k);
  }
  return cloud;
}

void check_pose(const eadreg::Transform& T, const eadreg::Transform& truth, const char* via) {
  const double rte = eadreg::relative_translation_error_m(T, truth);
  const double rre = eadreg::relative_rotation_error_deg(T, truth);
  std::printf("consumer_pcl: %s: RTE %.3f m, RRE %.3f deg\n", via, rte, rre);
  check(rte < 0.1 && rre < 0.5, std::string(via) + ": error against the simulator's truth");
}

template <typename Call>
void check_throws_invalid(Call call, const char* what) {
  try {
    call();
    check(false, std::string(what) + " did not throw");
  } catch (const eadreg::invalid_argument& e) {
    std::printf("consumer_pcl: %s: %s\n", what, e.what());
  }
}

void check_bad_inputs(const pcl::PointCloud<pcl::PointXYZI>::ConstPtr& cloud) {
  using Registration = eadreg::pcl::Registration<pcl::PointXYZI>;
  pcl::PointCloud<pcl::PointXYZI> out;
  check_throws_invalid([] { Registration r(nullptr); }, "null model");
  eadreg::PipelineOptions no_threads = eadreg::presets::kitti();
  no_threads.threads = 0;
  check_throws_invalid([&] { Registration r(eadreg::embedded_model(), no_threads); }, "unusable options");
  check_throws_invalid([&] { Registration r; r.align(out); }, "align with no inputs");
  check_throws_invalid([&] { Registration r; r.setInputSource(cloud); r.align(out); }, "align with no target");
  check_throws_invalid([&] { Registration r; r.setInputSource(nullptr); }, "null source");
  check_throws_invalid(
      [&] {
        Registration r;
        r.setInputSource(cloud);
        r.setInputTarget(pcl::PointCloud<pcl::PointXYZI>::ConstPtr(new pcl::PointCloud<pcl::PointXYZI>));
        r.align(out);
      },
      "empty target");
  check_throws_invalid([&] { eadreg::align(*cloud, pcl::PointCloud<pcl::PointXYZI>(), {eadreg::embedded_model()}); },
                       "align() with an empty target");
  // A missing return of an organized cloud (NaN) is refused, not registered.
  pcl::PointCloud<pcl::PointXYZI> with_nan = *cloud;
  with_nan[7].x = std::numeric_limits<float>::quiet_NaN();
  check_throws_invalid([&] { eadreg::align(with_nan, *cloud, {eadreg::embedded_model()}); }, "align() with a NaN point");
}

void register_simulated_pair() {
  const eadreg::sim::ScanPair pair = eadreg::sim::make_pair(eadreg::sim::SimConfig{}, 0, 10);  // seed 1, HDL-64E
  const auto source = pcl::make_shared<pcl::PointCloud<pcl::PointXYZI>>(to_pcl(pair.source));
  const auto target = pcl::make_shared<pcl::PointCloud<pcl::PointXYZI>>(to_pcl(pair.target));
  std::printf("consumer_pcl: simulated pair, %zu and %zu points\n", source->size(), target->size());

  const eadreg::RegistrationResult direct = eadreg::align(*source, *target, {eadreg::embedded_model()});
  check(direct.ok(), "eadreg::align status: " + direct.message);
  check_pose(direct.T_target_source, pair.T_target_source, "eadreg::align");

  eadreg::pcl::Registration<pcl::PointXYZI> reg;
  check(!reg.hasConverged(), "hasConverged before align");
  reg.setInputSource(source);
  reg.setInputTarget(target);
  pcl::PointCloud<pcl::PointXYZI> aligned;
  reg.align(aligned);
  check(reg.hasConverged(), "Registration::hasConverged: " + reg.result().message);
  check_pose(reg.getFinalTransformation().cast<double>(), pair.T_target_source, "Registration");
  // align(output) is the source moved by the answer, intensities kept.
  const Eigen::Matrix4f T = reg.getFinalTransformation();
  double worst = 0.0;
  bool intensities_kept = aligned.size() == source->size();
  for (std::size_t i = 0; intensities_kept && i < aligned.size(); ++i) {
    const Eigen::Vector3f moved = T.topLeftCorner<3, 3>() * (*source)[i].getVector3fMap() + T.topRightCorner<3, 1>();
    worst = std::max(worst, static_cast<double>((moved - aligned[i].getVector3fMap()).norm()));
    intensities_kept = aligned[i].intensity == (*source)[i].intensity;
  }
  check(intensities_kept && worst < 1e-4, "align(output) is the transformed source");

  check_bad_inputs(source);
}

}  // namespace

int main() {
  try {
    check_all_traits(static_cast<SupportedPoints*>(nullptr));
    register_simulated_pair();
  } catch (const std::exception& e) {
    std::printf("consumer_pcl: FAILED with an exception: %s\n", e.what());
    return 1;
  }
  if (failures != 0) return 1;
  std::printf("consumer_pcl: ok (%zu point types)\n", std::tuple_size_v<SupportedPoints>);
  return 0;
}

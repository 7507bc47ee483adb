#pragma once
// Spinning LiDAR models for the simulator: beam elevations, azimuth steps,
// range limits, range noise, dropout and the reflectivity-limited detection
// range. Figures are the manufacturers' nominal ones (HDL-64E as on KITTI's
// car); per-laser calibration offsets are not modelled.
#include <cmath>
#include <string>
#include <vector>

#include "eadreg/core/error.hpp"

namespace eadreg {
namespace sim {

/// The sensors the simulator knows.
enum class SensorKind { hdl64e, vlp32c, vlp16, os1_128 };

/// A spinning LiDAR. Rings are numbered from the highest beam (ring 0)
/// down, as in KITTI's files.
struct SensorModel {
  std::string name;
  /// Beam elevations in degrees, highest first; one per ring.
  std::vector<double> elevation_deg;
  /// Height of each ring's laser above the sensor origin (metres); empty = 0.
  /// A point is reported as laser origin + range · beam direction.
  std::vector<double> beam_height;
  /// Firings per revolution (azimuth resolution = 360° / azimuth_steps).
  int azimuth_steps = 2083;
  /// Revolutions per second; a sweep lasts 1 / rotation_hz seconds.
  double rotation_hz = 10.0;
  /// Returns closer than this are discarded (metres).
  double min_range = 1.0;
  /// Hard limit of the range (metres); dimmer targets are lost sooner (detection_range).
  double max_range = 120.0;
  /// Standard deviation of the Gaussian range noise (metres).
  double range_noise_sigma = 0.02;
  /// Probability that a detectable return is lost anyway.
  double dropout = 0.01;
  /// Height of the optical centre above the ground under the vehicle (metres).
  double mount_height = 1.73;

  int rings() const { return static_cast<int>(elevation_deg.size()); }
  double ring_height(int ring) const {
    return beam_height.empty() ? 0.0 : beam_height[static_cast<std::size_t>(ring)];
  }
  /// Highest and lowest beam elevations (degrees).
  double max_elevation_deg() const { return elevation_deg.front(); }
  double min_elevation_deg() const { return elevation_deg.back(); }
  /// Range up to which a target of reflectivity `rho` seen at incidence
  /// cosine `cos_incidence` is still detected: the received power falls
  /// as rho·f(cos)/r², so the limit scales with its square root. Scaled so
  /// that a 10 % target head-on is seen to ~50 m at max_range 120 m (the
  /// HDL-64E's data sheet); f keeps a large constant part because rough
  /// surfaces (asphalt, grass, plaster) scatter back even at grazing incidence.
  double detection_range(double rho, double cos_incidence) const {
    const double signal = rho * (0.7 + 0.3 * cos_incidence) / 0.55;
    return max_range * std::sqrt(signal > 0.0 ? signal : 0.0);
  }
};

namespace detail {
inline std::vector<double> linspace_deg(double first, double last, int n) {
  std::vector<double> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = first + (last - first) * i / (n - 1);
  return v;
}
}  // namespace detail

/// Velodyne HDL-64E as on KITTI's car: an upper block of 32 lasers from +2°
/// to −8.33° (1/3° apart) and a lower block of 32 from −8.83° to −24.8°.
inline SensorModel hdl64e() {
  SensorModel s;
  s.name = "hdl64e";
  s.elevation_deg = detail::linspace_deg(2.0, -8.33, 32);
  const std::vector<double> lower = detail::linspace_deg(-8.83, -24.8, 32);
  s.elevation_deg.insert(s.elevation_deg.end(), lower.begin(), lower.end());
  // The lasers fire from about 0.1 m above the origin of KITTI's Velodyne
  // frame: seen from that origin, its rings look shallower near the car
  // (the lowest one meets the ground at ~4.0 m, not 3.75 m), as in KITTI.
  s.beam_height.assign(64, 0.1);
  s.azimuth_steps = 2083;  // ≈0.173° at 10 Hz, ~2000 returns per ring in KITTI
  s.min_range = 1.0;
  s.max_range = 120.0;
  s.range_noise_sigma = 0.02;
  s.dropout = 0.01;
  s.mount_height = 1.73;
  return s;
}

/// Velodyne VLP-32C: 32 lasers from +15° to −25°, dense around the horizon.
inline SensorModel vlp32c() {
  SensorModel s;
  s.name = "vlp32c";
  s.elevation_deg = {15.0,   10.333, 7.0,    4.667,  3.333,  2.333,  1.667,   1.333,
                     1.0,    0.667,  0.333,  0.0,    -0.333, -0.667, -1.0,    -1.333,
                     -1.667, -2.0,   -2.333, -2.667, -3.0,   -3.333, -3.667,  -4.0,
                     -4.667, -5.333, -6.148, -7.254, -8.843, -11.31, -15.639, -25.0};
  s.azimuth_steps = 1800;  // 0.2° at 10 Hz
  s.min_range = 1.0;
  s.max_range = 200.0;
  s.range_noise_sigma = 0.015;
  s.dropout = 0.01;
  s.mount_height = 1.73;
  return s;
}

/// Velodyne VLP-16: 16 lasers from +15° to −15°, 2° apart.
inline SensorModel vlp16() {
  SensorModel s;
  s.name = "vlp16";
  s.elevation_deg = detail::linspace_deg(15.0, -15.0, 16);
  s.azimuth_steps = 1800;  // 0.2° at 10 Hz
  s.min_range = 1.0;
  s.max_range = 100.0;
  s.range_noise_sigma = 0.015;
  s.dropout = 0.01;
  s.mount_height = 1.73;
  return s;
}

/// Ouster OS1-128: 128 beams uniformly over ±22.5°, 2048 columns at 10 Hz.
inline SensorModel os1_128() {
  SensorModel s;
  s.name = "os1_128";
  s.elevation_deg = detail::linspace_deg(22.5, -22.5, 128);
  s.azimuth_steps = 2048;
  s.min_range = 0.5;
  s.max_range = 120.0;
  s.range_noise_sigma = 0.015;
  s.dropout = 0.01;
  s.mount_height = 1.73;
  return s;
}

/// The model of a kind.
inline SensorModel sensor_model(SensorKind kind) {
  switch (kind) {
    case SensorKind::hdl64e: return hdl64e();
    case SensorKind::vlp32c: return vlp32c();
    case SensorKind::vlp16: return vlp16();
    case SensorKind::os1_128: return os1_128();
  }
  throw invalid_argument("sim::sensor_model: unknown sensor kind");
}

/// Name used on the command line: hdl64e, vlp32c, vlp16, os1_128.
inline std::string sensor_name(SensorKind kind) { return sensor_model(kind).name; }

/// Parses a sensor name; invalid_argument lists the accepted names.
inline SensorKind parse_sensor(const std::string& name) {
  if (name == "hdl64e") return SensorKind::hdl64e;
  if (name == "vlp32c") return SensorKind::vlp32c;
  if (name == "vlp16") return SensorKind::vlp16;
  if (name == "os1_128") return SensorKind::os1_128;
  throw invalid_argument("sim: unknown sensor '" + name + "', expected one of hdl64e, vlp32c, vlp16, os1_128");
}

/// Throws invalid_argument when a (possibly user-edited) model is unusable.
inline void validate_sensor(const SensorModel& s) {
  const std::string who = "sim sensor '" + s.name + "': ";
  if (s.elevation_deg.empty() || s.elevation_deg.size() > 1024) {
    throw invalid_argument(who + "expected 1 to 1024 beams, found " + std::to_string(s.elevation_deg.size()));
  }
  for (std::size_t i = 0; i < s.elevation_deg.size(); ++i) {
    const double e = s.elevation_deg[i];
    if (!std::isfinite(e) || e <= -89.0 || e >= 89.0) {
      throw invalid_argument(who + "beam " + std::to_string(i) + " elevation must be within (-89, 89) degrees");
    }
    if (i > 0 && e > s.elevation_deg[i - 1]) {
      throw invalid_argument(who + "beam elevations must be sorted highest first");
    }
  }
  if (!s.beam_height.empty()) {
    if (s.beam_height.size() != s.elevation_deg.size()) {
      throw invalid_argument(who + "expected " + std::to_string(s.elevation_deg.size()) + " beam heights (one per ring), found " +
                             std::to_string(s.beam_height.size()));
    }
    for (double h : s.beam_height) {
      if (!std::isfinite(h) || std::abs(h) > 1.0) throw invalid_argument(who + "beam heights must be within [-1, 1] m");
    }
  }
  if (s.azimuth_steps < 8 || s.azimuth_steps > 100000) {
    throw invalid_argument(who + "azimuth_steps must be within [8, 100000], found " + std::to_string(s.azimuth_steps));
  }
  if (!(s.rotation_hz > 0.0 && s.rotation_hz <= 100.0)) throw invalid_argument(who + "rotation_hz must be in (0, 100]");
  if (!(s.min_range >= 0.0 && s.max_range > s.min_range && s.max_range <= 1000.0)) {
    throw invalid_argument(who + "need 0 <= min_range < max_range <= 1000 m");
  }
  if (!(s.range_noise_sigma >= 0.0 && s.range_noise_sigma < 1.0)) {
    throw invalid_argument(who + "range_noise_sigma must be in [0, 1) m");
  }
  if (!(s.dropout >= 0.0 && s.dropout < 1.0)) throw invalid_argument(who + "dropout must be in [0, 1)");
  if (!(s.mount_height > 0.2 && s.mount_height < 10.0)) throw invalid_argument(who + "mount_height must be in (0.2, 10) m");
}

}  // namespace sim
}  // namespace eadreg

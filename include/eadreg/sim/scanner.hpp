#pragma once
// Ray casting of a spinning LiDAR sweep through a Scene.
//
// Acceleration: the primitives near the sensor are binned by world azimuth
// as seen from the sensor (their bounding cylinders give an angular
// interval, widened by how far the sensor and the object move during the
// sweep) and each bin is sorted by the nearest distance the object can be.
// A ray tests only its bin and stops at the first entry farther than its
// best hit so far; the ground is solved analytically first, so objects
// behind the ground hit are never touched. Per-scan work is O(rays + objects).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"
#include "eadreg/sim/primitives.hpp"
#include "eadreg/sim/scene.hpp"
#include "eadreg/sim/sensor.hpp"

namespace eadreg {
namespace sim {

/// Options of one sweep.
struct ScanOptions {
  /// Fire each column from the pose at its own time (the sweep takes
  /// 1 / rotation_hz seconds) and report it in the sensor frame of that
  /// instant, as a raw sensor does. Off: the whole sweep is taken at the
  /// reference time (as if perfectly motion-compensated).
  bool motion_distortion = false;
  /// Drop the lowest beams' returns that the ego car's bonnet and boot block.
  bool ego_occlusion = true;
  /// Range noise, random dropout and the reflectivity-limited range. Off:
  /// exact ranges, every hit within [min_range, max_range] returns.
  bool noise = true;
  /// Seed of the per-ray randomness (noise, foliage, glass).
  std::uint64_t noise_seed = 0;
};

/// One simulated sweep. Points are in the sensor frame, ordered ring by ring
/// (ring 0 = highest beam), each ring from the forward direction
/// counter-clockwise, as in KITTI's files.
struct SimulatedScan {
  Points3f xyz;
  /// Per point, in [0, 1]: reflectivity attenuated by incidence.
  Eigen::VectorXf intensity;
  std::vector<std::uint16_t> ring;
  std::vector<PointLabel> label;
  /// Reference time (s): the sweep starts facing forward at this instant.
  double time = 0.0;
  /// Sensor pose at the reference time (maps sensor points to world).
  Transform T_world_sensor = Transform::Identity();

  std::size_t size() const { return static_cast<std::size_t>(xyz.cols()); }
  /// Number of points on moving objects.
  std::size_t moving_count() const {
    std::size_t n = 0;
    for (PointLabel l : label) n += is_moving(l) ? 1 : 0;
    return n;
  }
};

namespace detail {

/// Ground evaluation tabulated along x for one scan: the road centreline,
/// its slope and the along-road height are sampled on a global 0.25 m grid
/// (so every scan sees the same values at the same place) and interpolated.
class GroundWindow {
 public:
  static constexpr double kStep = 0.25;

  GroundWindow(Scene& scene, double x_lo, double x_hi) : scene_(&scene) {
    first_ = std::floor(x_lo / kStep) - 1.0;
    const std::size_t n = static_cast<std::size_t>(std::ceil(x_hi / kStep) - first_) + 3;
    yc_.resize(n);
    inv_sec_.resize(n);
    along_.resize(n);
    slope_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double x = (first_ + static_cast<double>(i)) * kStep;
      const double d = scene.road_slope_y(x);
      yc_[i] = scene.road_center_y(x);
      inv_sec_[i] = 1.0 / std::sqrt(1.0 + d * d);
      along_[i] = scene.along_height(x);
      slope_[i] = scene.along_slope(x);
    }
    scene.openings_between(x_lo, x_hi, openings_);
    kerb_ = scene.layout().kerb_height;
  }

  /// Lateral offset, smooth height and along-road slope at (x, y).
  void eval(double x, double y, double& lat, double& z, double& slope) const {
    double f = x / kStep - first_;
    if (f < 0.0) f = 0.0;
    const double maxf = static_cast<double>(yc_.size() - 2);
    if (f > maxf) f = maxf;
    const std::size_t i = static_cast<std::size_t>(f);
    const double w = f - static_cast<double>(i);
    const double yc = yc_[i] + w * (yc_[i + 1] - yc_[i]);
    const double is = inv_sec_[i] + w * (inv_sec_[i + 1] - inv_sec_[i]);
    lat = (y - yc) * is;
    z = along_[i] + w * (along_[i + 1] - along_[i]) + scene_->relief(x, y, lat);
    slope = slope_[i] + w * (slope_[i + 1] - slope_[i]);
  }
  double height(double x, double y) const {
    double lat, z, slope;
    eval(x, y, lat, z, slope);
    return z;
  }
  bool raised(double x, double y) const {
    if (kerb_ <= 0.0) return false;
    double lat, z, slope;
    eval(x, y, lat, z, slope);
    return scene_->raised(x, lat, openings_);
  }
  double kerb() const { return kerb_; }
  const Scene& scene() const { return *scene_; }

 private:
  const Scene* scene_;
  double first_ = 0.0;
  std::vector<double> yc_, inv_sec_, along_, slope_;
  std::vector<Opening> openings_;
  double kerb_ = 0.0;
};

/// First t > 0 where the ray o + t d meets the smooth ground lifted by
/// `offset`, by secant iteration from t_guess (for a falling ray, where it
/// meets the level ground under the sensor); +inf when there is none within t_max.
inline double solve_ground(const GroundWindow& g, const double o[3], const double d[3], double offset, double t_max,
                           double t_guess) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const auto h = [&](double t) { return o[2] + t * d[2] - g.height(o[0] + t * d[0], o[1] + t * d[1]) - offset; };
  constexpr double tol = 2e-4;
  if (d[2] > -1e-3) {
    // Level or rising ray: only rising terrain can stop it. Bisect if it does.
    double lo = 0.0, hi = t_max;
    if (h(hi) > 0.0) return inf;
    for (int it = 0; it < 40 && hi - lo > 1e-3; ++it) {
      const double mid = 0.5 * (lo + hi);
      (h(mid) > 0.0 ? lo : hi) = mid;
    }
    return hi;
  }
  double ta = t_guess;
  if (ta > 2.0 * t_max) {
    if (h(t_max) > 0.0) return inf;
    ta = t_max;
  }
  if (ta < 0.0) ta = 0.01;
  double ha = h(ta);
  if (std::abs(ha) < tol) return ta;
  double tb = ta + ha / -d[2];
  if (tb < 0.01) tb = 0.01;
  double hb = h(tb);
  for (int it = 0; it < 12; ++it) {
    if (std::abs(hb) < tol) return tb;
    const double denom = hb - ha;
    if (std::abs(denom) < 1e-12) break;
    const double tc = tb - hb * (tb - ta) / denom;
    if (!(tc > 0.0) || tc > 3.0 * t_max) return inf;
    ta = tb;
    ha = hb;
    tb = tc;
    hb = h(tb);
  }
  return std::abs(hb) < 1e-2 ? tb : inf;
}

struct RayHit {
  double t = std::numeric_limits<double>::infinity();
  double cos_incidence = 1.0;
  float reflectivity = 0.0f;
  PointLabel label = PointLabel::road;
  bool absorbed = false;  // glass: the ray ends here without a return
};

/// Per-ray random numbers, a pure function of (seed, ray, salt).
class RayRandom {
 public:
  explicit RayRandom(std::uint64_t state) : state_(state) {}
  double uniform() {
    state_ = splitmix64(state_);
    return unit_from_hash(state_);
  }
  double normal() {
    const double u1 = 1.0 - uniform();
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  std::uint64_t state_;
};

}  // namespace detail

/// Casts sweeps of one sensor. Holds reusable buffers: one Scanner per thread.
class Scanner {
 public:
  static constexpr int kBins = 1024;

  explicit Scanner(SensorModel sensor) : sensor_(std::move(sensor)) {
    validate_sensor(sensor_);
    const double deg = detail::kPi / 180.0;
    for (double e : sensor_.elevation_deg) {
      cos_el_.push_back(std::cos(e * deg));
      sin_el_.push_back(std::sin(e * deg));
    }
    const int n = sensor_.azimuth_steps;
    for (int c = 0; c < n; ++c) {
      const double a = 2.0 * detail::kPi * (c + 0.5) / n;
      cos_az_.push_back(std::cos(a));
      sin_az_.push_back(std::sin(a));
    }
  }

  const SensorModel& sensor() const { return sensor_; }

  /// Scans `scene` with the sensor at pose_at(t) (a callable returning
  /// T_world_sensor at time t) starting at time t_ref. `moving` holds the
  /// moving primitives (position at their t_ref, with velocity).
  template <typename PoseAt>
  SimulatedScan scan(Scene& scene, const PoseAt& pose_at, double t_ref, const std::vector<Primitive>& moving,
                     const ScanOptions& options) {
    if (!std::isfinite(t_ref)) throw invalid_argument("sim::Scanner::scan: reference time must be finite");
    const int columns = sensor_.azimuth_steps;
    const int rings = sensor_.rings();
    const double sweep = 1.0 / sensor_.rotation_hz;
    const double reach = sensor_.max_range;

    // Poses per column (one pose without motion distortion).
    const Transform T_ref = pose_at(t_ref);
    col_R_.resize(static_cast<std::size_t>(options.motion_distortion ? columns : 1));
    col_o_.resize(col_R_.size());
    double origin_drift = 0.0;
    for (std::size_t c = 0; c < col_R_.size(); ++c) {
      const Transform T = options.motion_distortion ? pose_at(t_ref + sweep * static_cast<double>(c) / columns) : T_ref;
      if (!T.allFinite()) throw invalid_argument("sim::Scanner::scan: pose_at returned a non-finite pose");
      col_R_[c] = T.topLeftCorner<3, 3>();
      col_o_[c] = T.topRightCorner<3, 1>();
      origin_drift = std::max(origin_drift, (col_o_[c] - T_ref.topRightCorner<3, 1>()).norm());
    }
    const Eigen::Vector3d o_ref = T_ref.topRightCorner<3, 1>();

    // Scenery within reach, and the ground table.
    const double margin = 80.0;  // objects of a tile may lie this far across in x
    prims_.clear();
    scene.static_primitives(o_ref.x() - reach - margin - origin_drift, o_ref.x() + reach + margin + origin_drift, prims_);
    const std::size_t n_static = prims_.size();
    prims_.insert(prims_.end(), moving.begin(), moving.end());
    detail::GroundWindow ground(scene, o_ref.x() - reach - 2.0 * origin_drift - 5.0,
                                o_ref.x() + reach + 2.0 * origin_drift + 5.0);
    build_bins(o_ref, origin_drift, sweep, n_static, options.motion_distortion);
    z_below.resize(col_o_.size());
    for (std::size_t c = 0; c < col_o_.size(); ++c) z_below[c] = ground.height(col_o_[c].x(), col_o_[c].y());

    SimulatedScan out;
    out.time = t_ref;
    out.T_world_sensor = T_ref;
    const std::size_t capacity = static_cast<std::size_t>(rings) * static_cast<std::size_t>(columns);
    xyz_.clear();
    xyz_.reserve(capacity * 3);
    inten_.clear();
    inten_.reserve(capacity);
    out.ring.reserve(capacity);
    out.label.reserve(capacity);

    const double bin_scale = kBins / (2.0 * detail::kPi);
    for (int r = 0; r < rings; ++r) {
      const double ce = cos_el_[static_cast<std::size_t>(r)], se = sin_el_[static_cast<std::size_t>(r)];
      const double lift = sensor_.ring_height(r);
      for (int c = 0; c < columns; ++c) {
        const std::size_t ci = static_cast<std::size_t>(c);
        const double ds[3] = {ce * cos_az_[ci], ce * sin_az_[ci], se};
        if (options.ego_occlusion && blocked_by_ego(ds)) continue;
        const std::size_t pc = options.motion_distortion ? ci : 0;
        const Eigen::Matrix3d& R = col_R_[pc];
        const double o[3] = {col_o_[pc].x() + R(0, 2) * lift, col_o_[pc].y() + R(1, 2) * lift,
                             col_o_[pc].z() + R(2, 2) * lift};
        const double d[3] = {R(0, 0) * ds[0] + R(0, 1) * ds[1] + R(0, 2) * ds[2],
                             R(1, 0) * ds[0] + R(1, 1) * ds[1] + R(1, 2) * ds[2],
                             R(2, 0) * ds[0] + R(2, 1) * ds[1] + R(2, 2) * ds[2]};
        const double tau = options.motion_distortion ? t_ref + sweep * static_cast<double>(c) / columns : t_ref;
        const std::uint64_t ray_id = static_cast<std::uint64_t>(r) * static_cast<std::uint64_t>(columns) + ci;
        detail::RayRandom random(detail::hash_combine(options.noise_seed, ray_id));

        detail::RayHit hit;
        cast_ground(ground, o, d, reach, z_below[pc], hit);
        const double rho = std::sqrt(d[0] * d[0] + d[1] * d[1]);
        int bin = static_cast<int>((std::atan2(d[1], d[0]) + detail::kPi) * bin_scale);
        if (bin >= kBins) bin = kBins - 1;
        if (bin < 0) bin = 0;
        cast_objects(bin, o, d, rho, tau, reach, random, hit);
        if (!std::isfinite(hit.t) || hit.absorbed) continue;

        double range = hit.t;
        if (options.noise) {
          const double limit = sensor_.detection_range(hit.reflectivity, hit.cos_incidence);
          if (range > 1.1 * limit) continue;
          if (range > 0.9 * limit && random.uniform() < (range - 0.9 * limit) / (0.2 * limit)) continue;
          if (random.uniform() < sensor_.dropout) continue;
          range += sensor_.range_noise_sigma * random.normal();
        }
        if (range < sensor_.min_range || range > sensor_.max_range) continue;
        double inten = hit.reflectivity * (0.4 + 0.6 * hit.cos_incidence);
        if (options.noise) inten *= 1.0 + 0.08 * random.normal();
        inten = std::min(1.0, std::max(0.0, inten));
        xyz_.push_back(static_cast<float>(ds[0] * range));
        xyz_.push_back(static_cast<float>(ds[1] * range));
        xyz_.push_back(static_cast<float>(ds[2] * range + lift));
        inten_.push_back(static_cast<float>(inten));
        out.ring.push_back(static_cast<std::uint16_t>(r));
        out.label.push_back(hit.label);
      }
    }
    const Eigen::Index n = static_cast<Eigen::Index>(inten_.size());
    out.xyz = Eigen::Map<const Points3f>(xyz_.data(), 3, n);
    out.intensity = Eigen::Map<const Eigen::VectorXf>(inten_.data(), n);
    return out;
  }

 private:
  struct BinEntry {
    double near;  // horizontal distance below which the primitive cannot be
    std::uint32_t index;
  };

  // The ego car as two boxes in the sensor frame, fitted to KITTI's scans:
  // the bonnet hides beams below about -20 degrees within ±16 degrees of
  // forward, the boot those below about -18 degrees within ±23 degrees of
  // backward. A ray through them never returns.
  bool blocked_by_ego(const double ds[3]) const {
    if (ds[2] > -0.3) return false;  // only beams below about -17.5 degrees reach them
    const double h = sensor_.mount_height;
    const double boxes[2][6] = {{1.3, 2.1, -0.6, 0.6, -h, -0.75}, {-2.3, -1.2, -0.9, 0.9, -h, -0.68}};
    for (const auto& b : boxes) {
      double t0 = 0.0, t1 = 1e9;
      bool hit = true;
      for (int k = 0; k < 3 && hit; ++k) {
        const double lo = b[2 * k], hi = b[2 * k + 1];
        if (std::abs(ds[k]) < 1e-12) {
          if (lo > 0.0 || hi < 0.0) hit = false;
          continue;
        }
        double ta = lo / ds[k], tb = hi / ds[k];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        if (t0 > t1) hit = false;
      }
      if (hit) return true;
    }
    return false;
  }

  void build_bins(const Eigen::Vector3d& o_ref, double origin_drift, double sweep, std::size_t n_static,
                  bool distortion) {
    const double reach = sensor_.max_range;
    const double bin_width = 2.0 * detail::kPi / kBins;
    counts_.assign(kBins + 1, 0);
    ranges_.clear();
    ranges_.reserve(prims_.size());
    for (std::size_t i = 0; i < prims_.size(); ++i) {
      const Primitive& p = prims_[i];
      double slack = origin_drift;
      if (i >= n_static && distortion) slack += std::hypot(p.vx, p.vy) * sweep;
      const double dx = p.cx - o_ref.x(), dy = p.cy - o_ref.y();
      const double dist = std::hypot(dx, dy);
      const double radius = p.bound_radius() + slack;
      const double near = dist - radius;
      if (near > reach) {
        ranges_.push_back({0, -1, 0.0});
        continue;
      }
      int b0 = 0, b1 = kBins - 1;
      if (near > 0.0) {
        const double half = std::asin(std::min(1.0, radius / dist));
        const double az = std::atan2(dy, dx) + detail::kPi;
        b0 = static_cast<int>(std::floor((az - half) / bin_width));
        b1 = static_cast<int>(std::floor((az + half) / bin_width));
        if (b1 - b0 >= kBins) {
          b0 = 0;
          b1 = kBins - 1;
        }
      }
      ranges_.push_back({b0, b1, near > 0.0 ? near : 0.0});
      for (int b = b0; b <= b1; ++b) ++counts_[static_cast<std::size_t>(((b % kBins) + kBins) % kBins) + 1];
    }
    for (int b = 0; b < kBins; ++b) counts_[static_cast<std::size_t>(b) + 1] += counts_[static_cast<std::size_t>(b)];
    entries_.resize(counts_[kBins]);
    fill_.assign(counts_.begin(), counts_.end() - 1);
    for (std::size_t i = 0; i < ranges_.size(); ++i) {
      const Range& r = ranges_[i];
      for (int b = r.b0; b <= r.b1; ++b) {
        const std::size_t bb = static_cast<std::size_t>(((b % kBins) + kBins) % kBins);
        entries_[fill_[bb]++] = {r.near, static_cast<std::uint32_t>(i)};
      }
    }
    for (int b = 0; b < kBins; ++b) {
      std::sort(entries_.begin() + static_cast<std::ptrdiff_t>(counts_[static_cast<std::size_t>(b)]),
                entries_.begin() + static_cast<std::ptrdiff_t>(counts_[static_cast<std::size_t>(b) + 1]),
                [](const BinEntry& a, const BinEntry& c) { return a.near < c.near || (a.near == c.near && a.index < c.index); });
    }
  }

  void cast_ground(const detail::GroundWindow& g, const double o[3], const double d[3], double t_max, double z_below,
                   detail::RayHit& hit) const {
    const double guess = d[2] < 0.0 ? (o[2] - z_below) / -d[2] : t_max;
    const double tr = detail::solve_ground(g, o, d, 0.0, t_max, guess);
    double t = tr;
    bool kerb_face = false;
    const auto raised_at = [&](double tt) { return g.raised(o[0] + tt * d[0], o[1] + tt * d[1]); };
    // The sensor is above the road, so a ray whose road-level hit is not
    // raised hit the road; otherwise it met the raised top or the kerb face.
    if (g.kerb() > 0.0 && std::isfinite(tr) && raised_at(tr)) {
      const double ts = detail::solve_ground(g, o, d, g.kerb(), t_max, d[2] < 0.0 ? tr - g.kerb() / -d[2] : tr);
      if (std::isfinite(ts) && ts < tr && raised_at(ts)) {
        t = ts;
      } else {
        double lo = std::isfinite(ts) && ts < tr ? ts : 0.0, hi = tr;
        for (int it = 0; it < 10 && hi - lo > 0.005; ++it) {
          const double mid = 0.5 * (lo + hi);
          (raised_at(mid) ? hi : lo) = mid;
        }
        t = hi;
        kerb_face = true;
      }
    }
    if (!std::isfinite(t) || t >= t_max) return;
    const double x = o[0] + t * d[0], y = o[1] + t * d[1];
    double lat, z, slope;
    g.eval(x, y, lat, z, slope);
    const bool is_raised = kerb_face || g.raised(x, y);
    double cos_inc;
    if (kerb_face) {
      cos_inc = std::sqrt(d[0] * d[0] + d[1] * d[1]);
    } else {
      // Roughness moves the hit along the ray by r / |dh/dt|.
      const double nz = 1.0 / std::sqrt(1.0 + slope * slope);
      cos_inc = std::abs(d[2] * nz - d[0] * slope * nz);
      const double r = g.scene().roughness(x, y, !is_raised);
      const double rate = std::max(0.05, std::abs(d[2] - slope * d[0]));
      t -= std::max(-0.5, std::min(0.5, r / rate));
    }
    PointLabel label;
    float refl;
    g.scene().ground_material(x, lat, is_raised, label, refl);
    if (kerb_face) label = PointLabel::sidewalk;
    hit.t = t;
    hit.cos_incidence = std::max(0.02, std::min(1.0, cos_inc));
    hit.reflectivity = refl;
    hit.label = label;
  }

  void cast_objects(int bin, const double o[3], const double d[3], double rho, double tau, double reach,
                    detail::RayRandom& random, detail::RayHit& hit) const {
    const std::size_t b = static_cast<std::size_t>(bin);
    PrimitiveHit ph;
    for (std::size_t e = counts_[b]; e < counts_[b + 1]; ++e) {
      const BinEntry& entry = entries_[e];
      const double best = std::min(hit.t, reach);
      if (entry.near >= best * rho) break;
      const Primitive& p = prims_[entry.index];
      const double cx = p.cx + p.vx * (tau - p.t_ref), cy = p.cy + p.vy * (tau - p.t_ref);
      if (!intersect(p, o[0] - cx, o[1] - cy, o[2], d[0], d[1], d[2], best, ph)) continue;
      double t = ph.t;
      double cos_inc = std::abs(ph.nx * d[0] + ph.ny * d[1] + ph.nz * d[2]);
      float refl = p.reflectivity;
      bool absorbed = false;
      if (p.porosity > 0.0f) {
        // Foliage and fences: some rays pass, the rest stop a little inside.
        if (random.uniform() < p.porosity) continue;
        if (p.label == PointLabel::vegetation) {
          const double depth = -0.3 * std::log(1.0 - 0.95 * random.uniform());
          t += std::min(depth, 0.8 * (ph.t_exit - ph.t));
          cos_inc = 0.3 + 0.7 * random.uniform();
        }
      }
      if (ph.side_face && p.facade.column_pitch > 0.0f) {
        const Facade& f = p.facade;
        const double margin = 0.5 * (f.column_pitch - f.window_width);
        const double u = std::fmod(ph.face_u, static_cast<double>(f.column_pitch));
        const double v = std::fmod(o[2] + t * d[2] - (p.z0 + 0.5), static_cast<double>(f.floor_height));
        if (u > margin && u < margin + f.window_width && v > f.sill && v < f.sill + f.window_height) {
          if (random.uniform() < f.glass_pass) {
            absorbed = true;
          } else {
            t += f.recess / std::max(0.2, cos_inc);  // the recessed pane
            refl = 0.1f;
          }
        }
      }
      if (t >= hit.t) continue;
      hit.t = t;
      hit.cos_incidence = std::max(0.02, std::min(1.0, cos_inc));
      hit.reflectivity = refl;
      hit.label = p.label;
      hit.absorbed = absorbed;
    }
  }

  struct Range {
    int b0, b1;
    double near;
  };

  SensorModel sensor_;
  std::vector<double> cos_el_, sin_el_, cos_az_, sin_az_;
  std::vector<Eigen::Matrix3d, Eigen::aligned_allocator<Eigen::Matrix3d>> col_R_;
  std::vector<Eigen::Vector3d, Eigen::aligned_allocator<Eigen::Vector3d>> col_o_;
  std::vector<Primitive> prims_;
  std::vector<Range> ranges_;
  std::vector<std::size_t> counts_, fill_;
  std::vector<BinEntry> entries_;
  std::vector<float> xyz_, inten_;
  std::vector<double> z_below;
};

}  // namespace sim
}  // namespace eadreg

#pragma once
// Procedural outdoor scenes for the simulator.
//
// The road is the graph of a smooth function: its centreline is
// (x, road_center_y(x)), so any world point has a road coordinate s = x and
// a signed lateral offset (left positive). The ground is an analytic height
// z(x, y): a road grade with long undulations along x, rougher terrain away
// from the road, ditches on rural roads, and surfaces raised by a kerb
// (sidewalks, yards, the parking lot's surroundings) where the style has
// them. Everything above the ground is a list of analytic primitives.
//
// Memory is bounded whatever the sequence length: static scenery is built
// lazily in tiles of kTileLength metres along x, each a pure function of
// (seed, style, tile index), and only the kMaxCachedTiles tiles nearest the
// last request are kept. Moving traffic is a closed-form function of time.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/transform.hpp"
#include "eadreg/sim/primitives.hpp"

namespace eadreg {
namespace sim {

/// Scene styles.
enum class SceneStyle { urban_canyon, suburban, rural_road, parking_lot, indoor };

/// Names used on the command line: urban, suburban, rural, parking, indoor.
inline std::string style_name(SceneStyle style) {
  switch (style) {
    case SceneStyle::urban_canyon: return "urban";
    case SceneStyle::suburban: return "suburban";
    case SceneStyle::rural_road: return "rural";
    case SceneStyle::parking_lot: return "parking";
    case SceneStyle::indoor: return "indoor";
  }
  return "unknown";
}

/// Parses a style name; invalid_argument lists the accepted names.
inline SceneStyle parse_style(const std::string& name) {
  if (name == "urban") return SceneStyle::urban_canyon;
  if (name == "suburban") return SceneStyle::suburban;
  if (name == "rural") return SceneStyle::rural_road;
  if (name == "parking") return SceneStyle::parking_lot;
  if (name == "indoor") return SceneStyle::indoor;
  throw invalid_argument("sim: unknown style '" + name + "', expected one of urban, suburban, rural, parking, indoor");
}

/// Cross-section of the road, drawn once per scene from its seed.
struct RoadLayout {
  int lanes = 2;                // driving lanes, half in each direction
  double lane_width = 3.25;
  double parking_width = 0.0;   // parking strip inside the kerb, each side
  double half_width = 3.25;     // centreline to kerb (or road edge)
  double kerb_height = 0.0;     // 0: no kerb
  double sidewalk_width = 0.0;
  double raised_from = 1e9;     // |lateral| beyond which the ground is raised
  double shoulder = 0.0;        // rural gravel shoulder width
  double ego_lateral = -1.625;  // lateral offset of the ego lane's centre
  bool lot = false;             // parking-lot style: open asphalt up to raised_from
  bool field = false;           // parking-lot style without cars: a flat field
};

/// A gap in the kerb and the building rows where a side street joins.
struct Opening {
  double x0 = 0.0, x1 = 0.0;
  int side = 1;  // +1 left, -1 right
};

namespace detail {
using eadreg::detail::kPi;
inline double smoothstep01(double u) {
  if (u <= 0.0) return 0.0;
  if (u >= 1.0) return 1.0;
  return u * u * (3.0 - 2.0 * u);
}
/// sin(x) from a 4096-entry table with linear interpolation (error < 3e-7):
/// the terrain relief is evaluated millions of times per scan.
inline double table_sin(double x) {
  constexpr int kSize = 4096;
  struct Table {
    double v[kSize + 1];
    Table() {
      for (int i = 0; i <= kSize; ++i) v[i] = std::sin(2.0 * kPi * i / kSize);
    }
  };
  static const Table table;
  double f = x * (kSize / (2.0 * kPi));
  f -= kSize * std::floor(f / kSize);
  int i = static_cast<int>(f);
  if (i >= kSize) i = kSize - 1;
  const double w = f - i;
  return table.v[i] + w * (table.v[i + 1] - table.v[i]);
}
}  // namespace detail

/// A deterministic procedural scene.
class Scene {
 public:
  static constexpr double kTileLength = 40.0;
  static constexpr std::size_t kMaxCachedTiles = 24;

  Scene(std::uint64_t seed, SceneStyle style) : seed_(seed), style_(style) { draw_parameters(); }

  std::uint64_t seed() const { return seed_; }
  SceneStyle style() const { return style_; }
  const RoadLayout& layout() const { return layout_; }

  // --- road geometry -------------------------------------------------------
  double road_center_y(double x) const {
    double y = 0.0;
    for (int k = 0; k < 2; ++k) y += curve_amp_[k] * std::sin(curve_freq_[k] * x + curve_phase_[k]);
    return y;
  }
  double road_slope_y(double x) const {  // d road_center_y / dx
    double d = 0.0;
    for (int k = 0; k < 2; ++k) d += curve_amp_[k] * curve_freq_[k] * std::cos(curve_freq_[k] * x + curve_phase_[k]);
    return d;
  }
  double road_heading(double x) const { return std::atan(road_slope_y(x)); }
  /// World xy of road coordinate (s, lateral).
  void road_to_world(double s, double lateral, double& x, double& y) const {
    const double h = road_heading(s);
    x = s - lateral * std::sin(h);
    y = road_center_y(s) + lateral * std::cos(h);
  }
  /// Signed lateral offset of a world point from the centreline (left positive).
  double lateral(double x, double y) const {
    const double d = road_slope_y(x);
    return (y - road_center_y(x)) / std::sqrt(1.0 + d * d);
  }

  // --- ground --------------------------------------------------------------
  /// Height along the road (grade plus long undulations) and its x derivative.
  double along_height(double x) const {
    double z = grade_ * x;
    for (int k = 0; k < 2; ++k) z += along_amp_[k] * std::sin(along_freq_[k] * x + along_phase_[k]);
    return z;
  }
  double along_slope(double x) const {
    double d = grade_;
    for (int k = 0; k < 2; ++k) d += along_amp_[k] * along_freq_[k] * std::cos(along_freq_[k] * x + along_phase_[k]);
    return d;
  }
  /// Off-road relief given the along-road height is already accounted for.
  double relief(double x, double y, double lat) const {
    const double a = std::abs(lat);
    double z = 0.0;
    const double mask = detail::smoothstep01((a - layout_.half_width - relief_start_) / relief_ramp_);
    if (mask > 0.0) {
      double u = 0.0;
      for (int m = 0; m < 2; ++m) u += relief_amp_[m] * detail::table_sin(relief_kx_[m] * x + relief_ky_[m] * y + relief_phase_[m]);
      z += mask * u;
    }
    if (ditch_depth_ > 0.0) {
      const double u = (a - ditch_center_) / ditch_half_width_;
      if (u > -1.0 && u < 1.0) z -= ditch_depth_ * 0.5 * (1.0 + std::cos(detail::kPi * u));
    }
    return z;
  }
  /// Smooth ground height (without kerbs and roughness).
  double smooth_ground(double x, double y) const { return along_height(x) + relief(x, y, lateral(x, y)); }
  /// True where the ground is raised by the kerb height.
  bool raised(double x, double lat, const std::vector<Opening>& openings) const {
    if (layout_.kerb_height <= 0.0 || std::abs(lat) <= layout_.raised_from) return false;
    const int side = lat > 0.0 ? 1 : -1;
    for (const Opening& o : openings) {
      if (o.side == side && x > o.x0 && x < o.x1) return false;
    }
    return true;
  }
  /// Exact ground height, kerbs included (roughness excluded), for placing objects.
  double ground_height(double x, double y) {
    std::vector<Opening> openings;
    if (layout_.kerb_height > 0.0) openings_between(x - 1.0, x + 1.0, openings);
    return ground_height(x, y, openings);
  }
  /// The same with the openings near (x, y) given (no tile is touched).
  double ground_height(double x, double y, const std::vector<Opening>& openings) const {
    const double lat = lateral(x, y);
    double z = along_height(x) + relief(x, y, lat);
    if (raised(x, lat, openings)) z += layout_.kerb_height;
    return z;
  }
  /// Small-scale roughness added to the ground where a ray hits it.
  double roughness(double x, double y, bool on_road) const {
    const double amp = style_ == SceneStyle::indoor ? 0.002 : on_road ? 0.006 : roughness_amp_;
    return amp * detail::value_noise(x, y, 0.45, seed_ ^ 0x5EEDull) +
           0.5 * amp * detail::value_noise(x, y, 0.13, seed_ ^ 0xF00Dull);
  }
  /// Ground label and reflectivity at a point (lane markings included).
  void ground_material(double x, double lat, bool is_raised, PointLabel& label, float& reflectivity) const {
    const double a = std::abs(lat);
    if (style_ == SceneStyle::indoor) {
      label = PointLabel::floor;
      reflectivity = floor_refl_;
      return;
    }
    if (is_raised) {
      const bool paved = !layout_.lot && a < layout_.raised_from + layout_.sidewalk_width;
      label = paved ? PointLabel::sidewalk : PointLabel::terrain;
      reflectivity = paved ? 0.25f : 0.32f;
      return;
    }
    if (layout_.lot && a < layout_.raised_from) {
      label = layout_.field ? PointLabel::terrain : PointLabel::road;
      reflectivity = layout_.field ? 0.3f : asphalt_;
      if (!layout_.field && on_parking_line(x, a)) reflectivity = 0.55f;
      return;
    }
    if (a <= layout_.half_width) {
      label = PointLabel::road;
      reflectivity = asphalt_;
      if (on_lane_marking(x, lat)) reflectivity = 0.6f;
      return;
    }
    if (a <= layout_.half_width + layout_.shoulder) {
      label = PointLabel::terrain;
      reflectivity = 0.22f;
      return;
    }
    // Side streets behind an opening are road; elsewhere beyond the edge, terrain.
    label = layout_.kerb_height > 0.0 ? PointLabel::road : PointLabel::terrain;
    reflectivity = layout_.kerb_height > 0.0 ? asphalt_ : 0.3f;
  }

  /// Tiles currently cached (never more than kMaxCachedTiles).
  std::size_t cached_tiles() const { return cache_.size(); }

  // --- scenery -------------------------------------------------------------
  /// Side-street openings overlapping [x_lo, x_hi] (appended to `out`).
  void openings_between(double x_lo, double x_hi, std::vector<Opening>& out) {
    for (long k = tile_index(x_lo); k <= tile_index(x_hi); ++k) {
      for (const Opening& o : tile(k).openings) {
        if (o.x1 > x_lo && o.x0 < x_hi) out.push_back(o);
      }
    }
  }
  /// Static primitives of the tiles overlapping [x_lo, x_hi] (appended to `out`).
  void static_primitives(double x_lo, double x_hi, std::vector<Primitive>& out) {
    for (long k = tile_index(x_lo); k <= tile_index(x_hi); ++k) {
      const Tile& t = tile(k);
      out.insert(out.end(), t.primitives.begin(), t.primitives.end());
    }
  }
  /// Moving traffic (vehicles, pedestrians) at time t whose road coordinate
  /// is within [x_lo, x_hi]; each primitive carries its velocity.
  void moving_primitives(double t, double x_lo, double x_hi, std::vector<Primitive>& out) {
    for (std::size_t si = 0; si < streams_.size(); ++si) {
      const Stream& st = streams_[si];
      const double shift = st.direction * st.speed * t;
      const long k_lo = static_cast<long>(std::floor((x_lo - shift - st.jitter) / st.spacing)) - 1;
      const long k_hi = static_cast<long>(std::ceil((x_hi - shift + st.jitter) / st.spacing)) + 1;
      for (long k = k_lo; k <= k_hi; ++k) {
        const std::uint64_t h = detail::hash_combine(detail::hash_combine(seed_, 0xC0FFEEull + si), static_cast<std::uint64_t>(k));
        detail::Rng rng(h);
        if (!rng.chance(st.occupancy)) continue;
        const double s = k * st.spacing + rng.uniform(-st.jitter, st.jitter) + shift;
        if (s < x_lo || s > x_hi) continue;
        const double speed = st.speed;
        const double heading = road_heading(s) + (st.direction < 0 ? detail::kPi : 0.0);
        // Velocity follows the road tangent; x advances at direction * speed.
        const double d = road_slope_y(s);
        const double vx = st.direction * speed;
        const double vy = st.direction * speed * d;
        const std::uint32_t id = static_cast<std::uint32_t>(h >> 32);
        const std::size_t first = out.size();
        if (st.pedestrians) {
          add_pedestrian(rng, s, st.lateral + rng.uniform(-0.4, 0.4), id, out);
        } else {
          add_vehicle(rng, s, st.lateral, heading - road_heading(s), PointLabel::moving_vehicle, id, out, nullptr);
        }
        for (std::size_t i = first; i < out.size(); ++i) {
          out[i].vx = vx;
          out[i].vy = vy;
          out[i].t_ref = t;
        }
      }
    }
  }
  /// Adds a car-shaped vehicle at road coordinate (s, lateral), rotated by
  /// `yaw_offset` from the road heading (used for the lead car too).
  /// Adds a walking person (torso box and head) at road coordinate (s, lateral).
  void add_pedestrian(detail::Rng& rng, double s, double lat, std::uint32_t id, std::vector<Primitive>& out) {
    double x, y;
    road_to_world(s, lat, x, y);
    const double zg = ground_height(x, y);
    const double height = rng.uniform(1.55, 1.9);
    Primitive body;
    body.shape = Shape::box;
    body.label = PointLabel::pedestrian;
    body.reflectivity = static_cast<float>(rng.uniform(0.15, 0.5));
    body.cx = x;
    body.cy = y;
    body.set_yaw(road_heading(s) + rng.uniform(-0.3, 0.3));
    body.hx = rng.uniform(0.15, 0.22);
    body.hy = rng.uniform(0.22, 0.3);
    body.z0 = zg;
    body.z1 = zg + height - 0.25;
    body.id = id;
    out.push_back(body);
    Primitive head = body;
    head.shape = Shape::ellipsoid;
    head.hx = head.hy = 0.11;
    head.z0 = body.z1 - 0.02;
    head.z1 = zg + height;
    head.id = id + 1;
    out.push_back(head);
  }
  /// `openings`: the kerb openings near s, or nullptr to look them up.
  void add_vehicle(detail::Rng& rng, double s, double lat, double yaw_offset, PointLabel label, std::uint32_t id,
                   std::vector<Primitive>& out, const std::vector<Opening>* openings) {
    double x, y;
    road_to_world(s, lat, x, y);
    const double yaw = road_heading(s) + yaw_offset;
    const double zg = openings != nullptr ? ground_height(x, y, *openings) : ground_height(x, y);
    const bool van = rng.chance(0.15);
    const double len = van ? rng.uniform(4.8, 5.6) : rng.uniform(3.8, 4.9);
    const double wid = van ? rng.uniform(1.9, 2.05) : rng.uniform(1.7, 1.9);
    const float paint = static_cast<float>(rng.uniform(0.08, 0.7));
    Primitive body;
    body.shape = Shape::box;
    body.label = label;
    body.reflectivity = paint;
    body.cx = x;
    body.cy = y;
    body.set_yaw(yaw);
    body.hx = 0.5 * len;
    body.hy = 0.5 * wid;
    body.z0 = zg + 0.22;
    body.z1 = zg + (van ? rng.uniform(1.7, 2.1) : rng.uniform(0.85, 1.0));
    body.id = id;
    out.push_back(body);
    if (!van) {
      Primitive cabin = body;
      const double clen = len * rng.uniform(0.45, 0.6);
      const double back = rng.uniform(-0.35, 0.05) * len;  // cabin sits towards the rear
      cabin.cx = x + back * std::cos(yaw);
      cabin.cy = y + back * std::sin(yaw);
      cabin.hx = 0.5 * clen;
      cabin.hy = 0.5 * wid - 0.08;
      cabin.z0 = body.z1 - 0.01;
      cabin.z1 = zg + rng.uniform(1.35, 1.55);
      cabin.reflectivity = 0.08f;  // mostly glass
      cabin.id = id + 1;
      out.push_back(cabin);
    }
  }

 private:
  struct Tile {
    std::vector<Primitive> primitives;
    std::vector<Opening> openings;
  };
  struct Stream {
    double lateral = 0.0;
    int direction = -1;
    double speed = 10.0;
    double spacing = 50.0;
    double jitter = 10.0;
    double occupancy = 1.0;
    bool pedestrians = false;
  };

  static long tile_index(double x) { return static_cast<long>(std::floor(x / kTileLength)); }

  bool on_lane_marking(double x, double lat) const {
    const double a = std::abs(lat);
    const double edge = layout_.half_width - layout_.parking_width - 0.25;
    if (std::abs(a - edge) < 0.07) return true;  // solid edge lines
    const double dash = std::fmod(std::fmod(x, 9.0) + 9.0, 9.0);
    if (std::abs(lat) < 0.07 && dash < 3.0) return true;  // dashed centre line
    if (layout_.lanes >= 4 && std::abs(a - layout_.lane_width) < 0.07 && dash > 4.5 && dash < 7.5) return true;
    return false;
  }
  bool on_parking_line(double x, double a) const {
    for (int r = 0; r < 2; ++r) {
      const double lo = 5.0 + 18.0 * r, hi = lo + 10.5;
      if (a > lo && a < hi && a < layout_.raised_from - 1.0) {
        if (std::abs(a - 0.5 * (lo + hi)) < 0.06) return true;
        const double m = std::fmod(std::fmod(x, 2.6) + 2.6, 2.6);
        if (m < 0.12) return true;
      }
    }
    return false;
  }

  void draw_parameters() {
    detail::Rng rng(detail::hash_combine(seed_, 0x5CE7Eull + static_cast<std::uint64_t>(style_)));
    const double max_heading_deg = style_ == SceneStyle::rural_road ? 26.0 : style_ == SceneStyle::urban_canyon ? 12.0 : 20.0;
    for (int k = 0; k < 2; ++k) {
      const double wavelength = k == 0 ? rng.uniform(350.0, 900.0) : rng.uniform(120.0, 300.0);
      curve_freq_[k] = 2.0 * detail::kPi / wavelength;
      curve_phase_[k] = rng.uniform(0.0, 2.0 * detail::kPi);
      const double slope = std::tan(max_heading_deg * detail::kPi / 180.0) * 0.5 * rng.uniform(0.3, 1.0);
      curve_amp_[k] = slope / curve_freq_[k];
    }
    grade_ = rng.uniform(-0.02, 0.02);
    for (int k = 0; k < 2; ++k) {
      const double wavelength = k == 0 ? rng.uniform(200.0, 500.0) : rng.uniform(60.0, 150.0);
      along_freq_[k] = 2.0 * detail::kPi / wavelength;
      along_phase_[k] = rng.uniform(0.0, 2.0 * detail::kPi);
      along_amp_[k] = (k == 0 ? rng.uniform(0.5, 2.5) : rng.uniform(0.05, 0.3)) *
                      (style_ == SceneStyle::parking_lot ? 0.25 : 1.0);
    }
    double relief_scale = 0.08;
    relief_start_ = 1.0;
    relief_ramp_ = 4.0;
    roughness_amp_ = 0.02;
    asphalt_ = static_cast<float>(rng.uniform(0.14, 0.22));
    RoadLayout& L = layout_;
    switch (style_) {
      case SceneStyle::urban_canyon: {
        L.lanes = rng.chance(0.5) ? 4 : 2;
        L.lane_width = rng.uniform(3.0, 3.5);
        L.parking_width = rng.chance(0.8) ? rng.uniform(2.0, 2.4) : 0.0;
        L.half_width = 0.5 * L.lanes * L.lane_width + L.parking_width + 0.25;
        L.kerb_height = rng.uniform(0.1, 0.16);
        L.sidewalk_width = rng.uniform(2.5, 5.0);
        L.raised_from = L.half_width;
        relief_scale = 0.04;
        break;
      }
      case SceneStyle::suburban: {
        L.lanes = 2;
        L.lane_width = rng.uniform(3.5, 4.2);  // residential: a wide carriageway without lane lines
        L.parking_width = rng.chance(0.7) ? rng.uniform(2.0, 2.4) : 0.0;
        L.half_width = L.lane_width + L.parking_width + 0.25;
        L.kerb_height = rng.uniform(0.08, 0.15);
        L.sidewalk_width = rng.uniform(1.5, 3.0);
        L.raised_from = L.half_width;
        relief_scale = 0.15;
        relief_start_ = L.sidewalk_width + 1.0;
        break;
      }
      case SceneStyle::rural_road: {
        L.lanes = 2;
        L.lane_width = rng.uniform(3.0, 3.5);
        L.half_width = L.lane_width + 0.3;
        L.shoulder = rng.uniform(0.5, 1.5);
        relief_scale = rng.uniform(0.3, 0.8);
        relief_start_ = L.shoulder + 3.5;
        relief_ramp_ = 8.0;
        roughness_amp_ = 0.03;
        ditch_depth_ = rng.chance(0.8) ? rng.uniform(0.3, 0.8) : 0.0;
        ditch_center_ = L.half_width + L.shoulder + rng.uniform(1.2, 2.0);
        ditch_half_width_ = rng.uniform(1.0, 1.6);
        break;
      }
      case SceneStyle::parking_lot: {
        L.lanes = 2;
        L.lane_width = 3.0;
        L.half_width = 3.25;
        L.lot = true;
        L.field = rng.chance(0.35);
        L.kerb_height = L.field ? 0.0 : rng.uniform(0.1, 0.15);
        L.raised_from = rng.uniform(30.0, 45.0);
        L.sidewalk_width = 0.0;
        relief_scale = L.field ? 0.2 : 0.03;
        relief_start_ = L.field ? 0.0 : L.raised_from - L.half_width;
        relief_ramp_ = 10.0;
        roughness_amp_ = L.field ? 0.03 : 0.01;
        break;
      }
      case SceneStyle::indoor: {
        // A building along x: the floor is level (z = 0) and the walking line is y = 0.
        L.lanes = 2;
        L.lane_width = 1.0;
        L.half_width = 1.0;
        relief_scale = 0.0;
        storey_height_ = rng.uniform(2.6, 3.4);
        floor_refl_ = static_cast<float>(rng.uniform(0.2, 0.5));
        wall_refl_ = static_cast<float>(rng.uniform(0.4, 0.8));
        break;
      }
    }
    // Two-lane streets: drivers keep towards the middle, away from parked cars.
    L.ego_lateral = L.lanes >= 4 ? -0.5 * L.lane_width : (style_ == SceneStyle::suburban ? -0.3 : -0.4) * L.lane_width;
    if (style_ == SceneStyle::indoor) {
      L.ego_lateral = 0.0;
      for (int k = 0; k < 2; ++k) curve_amp_[k] = along_amp_[k] = 0.0;
      grade_ = 0.0;
    }
    for (int m = 0; m < 2; ++m) {
      const double wavelength = rng.uniform(15.0, 50.0);
      const double dir = rng.uniform(0.0, 2.0 * detail::kPi);
      relief_kx_[m] = 2.0 * detail::kPi / wavelength * std::cos(dir);
      relief_ky_[m] = 2.0 * detail::kPi / wavelength * std::sin(dir);
      relief_phase_[m] = rng.uniform(0.0, 2.0 * detail::kPi);
      relief_amp_[m] = relief_scale * rng.uniform(0.4, 1.0);
    }
    draw_streams(rng);
  }

  void draw_streams(detail::Rng& rng) {
    const RoadLayout& L = layout_;
    const auto add = [&](double lat, int dir, double speed, double spacing, double occupancy, bool peds) {
      Stream s;
      s.lateral = lat;
      s.direction = dir;
      s.speed = speed;
      s.spacing = spacing;
      s.jitter = 0.3 * spacing - (peds ? 0.5 : 3.0);
      s.occupancy = occupancy;
      s.pedestrians = peds;
      streams_.push_back(s);
    };
    switch (style_) {
      case SceneStyle::urban_canyon:
        add(0.5 * L.lane_width, -1, rng.uniform(7.0, 13.0), rng.uniform(22.0, 45.0), 0.8, false);
        if (L.lanes >= 4) {
          add(1.5 * L.lane_width, -1, rng.uniform(6.0, 12.0), rng.uniform(25.0, 50.0), 0.7, false);
          add(-1.5 * L.lane_width, 1, rng.uniform(4.0, 9.0), rng.uniform(30.0, 60.0), 0.6, false);
        }
        for (int side = -1; side <= 1; side += 2) {
          add(side * (L.half_width + 0.5 * L.sidewalk_width), rng.chance(0.5) ? 1 : -1, rng.uniform(1.0, 1.6),
              rng.uniform(12.0, 30.0), 0.7, true);
        }
        break;
      case SceneStyle::suburban:
        add(0.6 * L.lane_width, -1, rng.uniform(7.0, 12.0), rng.uniform(60.0, 150.0), 0.6, false);
        add(L.half_width + 0.5 * L.sidewalk_width, 1, rng.uniform(1.0, 1.5), rng.uniform(30.0, 70.0), 0.5, true);
        break;
      case SceneStyle::rural_road:
        add(0.5 * L.lane_width, -1, rng.uniform(12.0, 20.0), rng.uniform(80.0, 200.0), 0.7, false);
        break;
      case SceneStyle::parking_lot:
        if (!L.field) {
          add(0.5 * L.lane_width, -1, rng.uniform(2.5, 5.0), rng.uniform(50.0, 120.0), 0.6, false);
          add(rng.chance(0.5) ? 10.25 : -10.25, 1, rng.uniform(1.0, 1.5), rng.uniform(25.0, 60.0), 0.6, true);
        }
        break;
      case SceneStyle::indoor:  // no traffic: the walls are the only scenery
        break;
    }
  }

  const Tile& tile(long k) {
    auto it = cache_.find(k);
    if (it != cache_.end()) return it->second;
    if (cache_.size() >= kMaxCachedTiles) {
      // Evict the tile farthest from this request: scans move along x.
      auto far = cache_.begin();
      for (auto jt = cache_.begin(); jt != cache_.end(); ++jt) {
        if (std::labs(jt->first - k) > std::labs(far->first - k)) far = jt;
      }
      cache_.erase(far);
    }
    Tile t = build_tile(k);
    return cache_.emplace(k, std::move(t)).first->second;
  }

  // --- tile construction ---------------------------------------------------
  struct Builder {
    Scene& scene;
    Tile& tile;
    detail::Rng rng;
    std::uint32_t next_id;
    double x0, x1;

    std::uint32_t id() { return next_id += 2; }
    bool blocked(double s_lo, double s_hi, int side) const {
      for (const Opening& o : tile.openings) {
        if (o.side == side && s_hi > o.x0 - 1.0 && s_lo < o.x1 + 1.0) return true;
      }
      return false;
    }
    Primitive& box(double s, double lat, double half_along, double half_across, double z0, double z1, PointLabel label,
                   float refl, double yaw_offset = 0.0) {
      Primitive p;
      p.shape = Shape::box;
      p.label = label;
      p.reflectivity = refl;
      scene.road_to_world(s, lat, p.cx, p.cy);
      const double h = scene.road_heading(s);
      p.set_yaw(h + yaw_offset);
      p.hx = half_along / std::cos(h);
      p.hy = half_across;
      p.z0 = z0;
      p.z1 = z1;
      p.id = id();
      tile.primitives.push_back(p);
      return tile.primitives.back();
    }
    double ground_at(double s, double lat) {
      double x, y;
      scene.road_to_world(s, lat, x, y);
      return scene.ground_height(x, y, tile.openings);
    }
    void cylinder(double s, double lat, double radius, double z0, double z1, PointLabel label, float refl) {
      Primitive p;
      p.shape = Shape::cylinder;
      p.label = label;
      p.reflectivity = refl;
      scene.road_to_world(s, lat, p.cx, p.cy);
      p.hx = p.hy = radius;
      p.z0 = z0;
      p.z1 = z1;
      p.id = id();
      tile.primitives.push_back(p);
    }
    void ellipsoid(double s, double lat, double rx, double ry, double zc, double rz, PointLabel label, float refl,
                   float porosity) {
      Primitive p;
      p.shape = Shape::ellipsoid;
      p.label = label;
      p.reflectivity = refl;
      p.porosity = porosity;
      scene.road_to_world(s, lat, p.cx, p.cy);
      p.set_yaw(rng.uniform(0.0, detail::kPi));
      p.hx = rx;
      p.hy = ry;
      p.z0 = zc - rz;
      p.z1 = zc + rz;
      p.id = id();
      tile.primitives.push_back(p);
    }
    void tree(double s, double lat, double scale) {
      const double zg = ground_at(s, lat);
      const double trunk_h = rng.uniform(1.8, 3.5) * scale;
      const double trunk_r = rng.uniform(0.12, 0.25) * std::sqrt(scale);
      cylinder(s, lat, trunk_r, zg - 0.3, zg + trunk_h + 0.5, PointLabel::trunk, 0.35f);
      const double crown_r = rng.uniform(1.6, 3.4) * scale;
      const double crown_rz = crown_r * rng.uniform(0.8, 1.3);
      const float refl = static_cast<float>(rng.uniform(0.3, 0.5));
      ellipsoid(s, lat, crown_r, crown_r * rng.uniform(0.8, 1.0), zg + trunk_h + 0.8 * crown_rz, crown_rz,
                PointLabel::vegetation, refl, 0.12f);
      if (rng.chance(0.5)) {  // a second, offset lobe breaks the perfect ellipsoid
        const double off = crown_r * 0.5;
        ellipsoid(s + rng.uniform(-off, off), lat + rng.uniform(-off, off), crown_r * 0.7, crown_r * 0.6,
                  zg + trunk_h + crown_rz * rng.uniform(0.8, 1.4), crown_rz * 0.6, PointLabel::vegetation, refl, 0.15f);
      }
    }
    void bush(double s, double lat, double size) {
      const double zg = ground_at(s, lat);
      const double r = size * rng.uniform(0.6, 1.2);
      const double rz = size * rng.uniform(0.4, 0.8);
      ellipsoid(s, lat, r, r * rng.uniform(0.6, 1.0), zg + 0.6 * rz, rz, PointLabel::vegetation,
                static_cast<float>(rng.uniform(0.3, 0.5)), 0.08f);
    }
    void street_light(double s, double lat, double height) {
      const double zg = ground_at(s, lat);
      cylinder(s, lat, rng.uniform(0.08, 0.14), zg - 0.2, zg + height, PointLabel::pole, 0.45f);
      const int toward_road = lat > 0 ? -1 : 1;
      const double arm = rng.uniform(1.0, 2.2);
      box(s, lat + toward_road * arm * 0.5, 0.1, arm * 0.5, zg + height - 0.15, zg + height + 0.05, PointLabel::pole, 0.45f);
    }
    void sign(double s, double lat) {
      const double zg = ground_at(s, lat);
      const double h = rng.uniform(2.0, 2.8);
      cylinder(s, lat, 0.04, zg - 0.2, zg + h, PointLabel::pole, 0.4f);
      const double half = rng.uniform(0.3, 0.45);
      box(s, lat, 0.02, half, zg + h - 2.0 * half, zg + h, PointLabel::sign, 0.9f, 0.0);
    }
    void parked_car(double s, double lat, double yaw_offset) {
      scene.add_vehicle(rng, s, lat, yaw_offset, PointLabel::parked_vehicle, id(), tile.primitives, &tile.openings);
      next_id += 2;
    }
    Facade facade() {
      Facade f;
      if (rng.chance(0.15)) return f;  // blank wall
      f.column_pitch = static_cast<float>(rng.uniform(2.2, 4.0));
      f.window_width = static_cast<float>(rng.uniform(0.9, std::min(2.0, f.column_pitch - 0.6)));
      f.floor_height = static_cast<float>(rng.uniform(2.8, 3.6));
      f.sill = static_cast<float>(rng.uniform(0.7, 1.0));
      f.window_height = static_cast<float>(rng.uniform(1.2, 1.8));
      f.recess = static_cast<float>(rng.uniform(0.1, 0.35));
      f.glass_pass = static_cast<float>(rng.uniform(0.2, 0.7));
      return f;
    }
    /// A building whose street face is at |lat| = front on `side`, spanning [s0, s1].
    void building(double s0, double s1, int side, double front, double depth, double height, bool balconies) {
      const double sm = 0.5 * (s0 + s1);
      const double lat_c = side * (front + 0.5 * depth);
      const double zg = std::min(ground_at(s0, side * front), ground_at(s1, side * front));
      const float refl = static_cast<float>(rng.uniform(0.2, 0.6));
      Primitive& b = box(sm, lat_c, 0.5 * (s1 - s0), 0.5 * depth, zg - 0.5, zg + height, PointLabel::building, refl);
      b.facade = facade();
      const Facade f = b.facade;
      if (rng.chance(0.3) && height > 9.0) {  // set-back top floors
        const double top = rng.uniform(2.5, 4.0);
        Primitive& u = box(sm, lat_c + side * rng.uniform(1.0, 2.5), 0.5 * (s1 - s0) - rng.uniform(0.0, 1.0),
                           0.5 * depth - 1.0, zg + height - 0.1, zg + height + top, PointLabel::building, refl);
        u.facade = f;
      }
      if (balconies && f.column_pitch > 0.0f && height > 7.0) {
        const int floors = static_cast<int>(height / f.floor_height);
        const double pitch = 2.0 * f.column_pitch;
        const double proj = rng.uniform(0.8, 1.4);
        for (double s = s0 + pitch * 0.5; s + 1.3 < s1; s += pitch) {
          for (int fl = 1; fl < floors && fl <= 6; ++fl) {
            const double zf = zg + fl * f.floor_height;
            box(s, side * (front - 0.5 * proj), 1.2, 0.5 * proj, zf, zf + 1.0, PointLabel::building,
                static_cast<float>(rng.uniform(0.2, 0.5)));
          }
        }
      }
    }
    void boundary(double s0, double s1, int side, double lat_abs) {
      // Hedge, wall or fence along a property line.
      const double r = rng.uniform();
      const double zg = ground_at(0.5 * (s0 + s1), side * lat_abs);
      if (r < 0.4) {
        Primitive& h = box(0.5 * (s0 + s1), side * lat_abs, 0.5 * (s1 - s0), rng.uniform(0.3, 0.6), zg - 0.2,
                           zg + rng.uniform(1.0, 2.0), PointLabel::vegetation, static_cast<float>(rng.uniform(0.3, 0.5)));
        h.porosity = 0.1f;
      } else if (r < 0.7) {
        box(0.5 * (s0 + s1), side * lat_abs, 0.5 * (s1 - s0), 0.12, zg - 0.2, zg + rng.uniform(0.6, 1.8), PointLabel::wall,
            static_cast<float>(rng.uniform(0.2, 0.5)));
      } else {
        Primitive& f = box(0.5 * (s0 + s1), side * lat_abs, 0.5 * (s1 - s0), 0.03, zg - 0.2, zg + rng.uniform(1.0, 1.6),
                           PointLabel::wall, 0.4f);
        f.porosity = 0.55f;  // lattice fence
      }
    }
  };

  Tile build_tile(long k) {
    Tile t;
    Builder b{*this, t, detail::Rng(detail::hash_combine(detail::hash_combine(seed_, 0x711Eull + static_cast<std::uint64_t>(style_)),
                                                        static_cast<std::uint64_t>(k))),
              static_cast<std::uint32_t>(detail::hash_combine(seed_, static_cast<std::uint64_t>(k)) & 0xFFFF0000u),
              k * kTileLength, (k + 1) * kTileLength};
    switch (style_) {
      case SceneStyle::urban_canyon: build_urban(b); break;
      case SceneStyle::suburban: build_suburban(b); break;
      case SceneStyle::rural_road: build_rural(b); break;
      case SceneStyle::parking_lot: build_parking(b); break;
      case SceneStyle::indoor: build_indoor(b); break;
    }
    return t;
  }

  void maybe_opening(Builder& b, double probability) {
    if (!b.rng.chance(probability)) return;
    const double width = b.rng.uniform(9.0, 14.0);
    const double start = b.rng.uniform(b.x0 + 3.0, b.x1 - width - 3.0);
    const double r = b.rng.uniform();
    if (r < 0.4 || r >= 0.7) b.tile.openings.push_back({start, start + width, 1});
    if (r >= 0.4) b.tile.openings.push_back({start, start + width, -1});
  }

  void parked_row(Builder& b, int side, double occupancy) {
    const RoadLayout& L = layout_;
    if (L.parking_width <= 0.0) return;
    const double lat = side * (L.half_width - 0.45 - 0.9);  // about 0.2 m from the kerb
    double s = b.x0 + b.rng.uniform(0.0, 3.0);
    while (s + 5.0 < b.x1) {
      const double len = 5.5;
      if (!b.blocked(s, s + len, side) && b.rng.chance(occupancy)) {
        b.parked_car(s + 0.5 * len, lat + b.rng.uniform(-0.15, 0.15), b.rng.uniform(-0.03, 0.03) + (b.rng.chance(0.1) ? detail::kPi : 0.0));
      }
      s += len + b.rng.uniform(0.3, 1.5);
    }
  }

  void build_urban(Builder& b) {
    const RoadLayout& L = layout_;
    maybe_opening(b, 0.2);
    const double occ = 0.55 + 0.4 * detail::unit_from_hash(detail::hash_combine(seed_, 77));
    const bool street_trees = detail::unit_from_hash(detail::hash_combine(seed_, 78)) < 0.5;
    for (int side = -1; side <= 1; side += 2) {
      parked_row(b, side, occ);
      const double front = L.half_width + L.sidewalk_width;
      double s = b.x0 + b.rng.uniform(0.0, 0.5);
      while (s < b.x1 - 3.0) {
        double len = b.rng.uniform(8.0, 30.0);
        if (s + len > b.x1) len = b.x1 - s;
        if (b.blocked(s, s + len, side)) {
          s += 2.0;
          continue;
        }
        const double height = b.rng.chance(0.2) ? b.rng.uniform(20.0, 30.0) : b.rng.uniform(9.0, 20.0);
        const double depth = b.rng.uniform(10.0, 20.0);
        b.building(s, s + len, side, front + b.rng.uniform(0.0, 0.6), depth, height, b.rng.chance(0.3));
        if (b.rng.chance(0.6)) {  // the block behind, seen above the roofs and through gaps
          b.building(s, s + len, side, front + depth + b.rng.uniform(6.0, 20.0), b.rng.uniform(12.0, 25.0),
                     height + b.rng.uniform(-3.0, 12.0), false);
        }
        s += len + (b.rng.chance(0.15) ? b.rng.uniform(2.0, 6.0) : 0.05);
      }
      // Street lights, alternating sides, and signs near the kerb.
      for (double sl = b.x0 + (side > 0 ? 5.0 : 20.0) + b.rng.uniform(-2.0, 2.0); sl < b.x1; sl += 32.0) {
        if (!b.blocked(sl, sl, side)) b.street_light(sl, side * (L.half_width + 0.5), b.rng.uniform(6.5, 9.0));
      }
      if (b.rng.chance(0.5)) {
        const double ss = b.rng.uniform(b.x0, b.x1);
        if (!b.blocked(ss, ss, side)) b.sign(ss, side * (L.half_width + 0.4));
      }
      if (street_trees) {
        for (double st = b.x0 + b.rng.uniform(0.0, 6.0); st < b.x1; st += b.rng.uniform(8.0, 14.0)) {
          if (!b.blocked(st - 2.0, st + 2.0, side)) b.tree(st, side * (L.half_width + 1.3), b.rng.uniform(0.8, 1.1));
        }
      }
      if (b.rng.chance(0.3)) {  // bollards or a bike rack
        const double sb = b.rng.uniform(b.x0, b.x1 - 6.0);
        for (int i = 0; i < 4; ++i) {
          const double si = sb + 1.5 * i;
          if (!b.blocked(si, si, side)) {
            const double zg = b.ground_at(si, side * (L.half_width + 0.6));
            b.cylinder(si, side * (L.half_width + 0.6), 0.08, zg - 0.1, zg + 0.9, PointLabel::pole, 0.4f);
          }
        }
      }
    }
  }

  void build_suburban(Builder& b) {
    const RoadLayout& L = layout_;
    maybe_opening(b, 0.12);
    const double occ = 0.2 + 0.35 * detail::unit_from_hash(detail::hash_combine(seed_, 79));
    const bool street_trees = detail::unit_from_hash(detail::hash_combine(seed_, 80)) < 0.75;
    for (int side = -1; side <= 1; side += 2) {
      parked_row(b, side, occ);
      const double property = L.half_width + L.sidewalk_width + b.rng.uniform(0.0, 0.5);
      double s = b.x0 + b.rng.uniform(0.0, 2.0);
      while (s < b.x1 - 6.0) {
        double len = b.rng.uniform(13.0, 24.0);
        if (s + len > b.x1) len = b.x1 - s;
        if (b.blocked(s, s + len, side)) {
          s += 2.0;
          continue;
        }
        if (b.rng.chance(0.75)) {
          const double drive = b.rng.uniform(0.1, 0.7) * len;
          if (drive > 1.5) b.boundary(s + 0.2, s + drive - 1.5, side, property);
          if (len - drive > 4.5) b.boundary(s + drive + 1.5, s + len - 0.2, side, property);
        }
        if (b.rng.chance(0.92)) {
          const double hl = std::min(len - 1.5, b.rng.uniform(9.0, 16.0));
          const double hs = s + b.rng.uniform(0.5, len - hl - 0.5);
          const double setback = b.rng.uniform(1.5, 5.5);
          const double depth = b.rng.uniform(8.0, 12.0);
          b.building(hs, hs + hl, side, property + setback, depth, b.rng.uniform(5.5, 9.5), false);
          // The next street's houses and gardens behind: what the upward
          // beams see through the gaps.
          const double back = property + setback + depth + b.rng.uniform(8.0, 25.0);
          if (b.rng.chance(0.75)) {
            const double bl = std::min(len - 1.0, b.rng.uniform(8.0, 16.0));
            const double bs = s + b.rng.uniform(0.0, len - bl);
            b.building(bs, bs + bl, side, back, b.rng.uniform(8.0, 14.0), b.rng.uniform(6.0, 12.0), false);
          }
          if (b.rng.chance(0.5)) b.tree(b.rng.uniform(s, s + len), side * (back - b.rng.uniform(2.0, 6.0)), b.rng.uniform(1.0, 1.6));
          if (b.rng.chance(0.35)) {
            b.parked_car(s + 0.5 * len, side * (property + b.rng.uniform(1.5, setback - 1.0)),
                         0.5 * detail::kPi + b.rng.uniform(-0.1, 0.1));
          }
        }
        // Gardens: trees and bushes in front of and between the houses.
        const int trees = b.rng.integer(1, 3);
        for (int i = 0; i < trees; ++i) {
          b.tree(b.rng.uniform(s, s + len), side * (property + b.rng.uniform(1.0, 12.0)), b.rng.uniform(0.8, 1.5));
        }
        const int bushes = b.rng.integer(1, 5);
        for (int i = 0; i < bushes; ++i) {
          b.bush(b.rng.uniform(s, s + len), side * (property + b.rng.uniform(0.6, 6.0)), b.rng.uniform(0.5, 1.4));
        }
        s += len;
      }
      if (street_trees) {
        for (double st = b.x0 + b.rng.uniform(0.0, 8.0); st < b.x1; st += b.rng.uniform(7.0, 13.0)) {
          if (!b.blocked(st - 2.0, st + 2.0, side)) b.tree(st, side * (L.half_width + 0.5 * L.sidewalk_width), b.rng.uniform(0.8, 1.2));
        }
      }
      for (double sl = b.x0 + (side > 0 ? 10.0 : 30.0) + b.rng.uniform(-3.0, 3.0); sl < b.x1; sl += 40.0) {
        if (!b.blocked(sl, sl, side)) b.street_light(sl, side * (L.half_width + 0.4), b.rng.uniform(5.5, 8.0));
      }
      if (b.rng.chance(0.35)) {
        const double ss = b.rng.uniform(b.x0, b.x1);
        if (!b.blocked(ss, ss, side)) b.sign(ss, side * (L.half_width + 0.4));
      }
    }
  }

  void build_rural(Builder& b) {
    const RoadLayout& L = layout_;
    const double edge = L.half_width + L.shoulder;
    for (int side = -1; side <= 1; side += 2) {
      const bool alley = detail::unit_from_hash(detail::hash_combine(seed_, 81 + static_cast<std::uint64_t>(side + 1))) < 0.35;
      if (alley) {
        for (double st = b.x0 + b.rng.uniform(0.0, 5.0); st < b.x1; st += b.rng.uniform(8.0, 14.0)) {
          b.tree(st, side * (edge + b.rng.uniform(3.5, 5.0)), b.rng.uniform(1.0, 1.5));
        }
      }
      const int scattered = b.rng.integer(0, 4);
      for (int i = 0; i < scattered; ++i) {
        b.tree(b.rng.uniform(b.x0, b.x1), side * b.rng.uniform(edge + 5.0, 60.0), b.rng.uniform(0.8, 1.6));
      }
      if (b.rng.chance(0.3)) {  // a patch of woodland
        const double cs = b.rng.uniform(b.x0, b.x1), cl = b.rng.uniform(edge + 8.0, 45.0);
        const int n = b.rng.integer(8, 20);
        for (int i = 0; i < n; ++i) {
          b.tree(cs + b.rng.uniform(-15.0, 15.0), side * (cl + b.rng.uniform(0.0, 20.0)), b.rng.uniform(0.9, 1.6));
        }
      }
      const int bushes = b.rng.integer(1, 5);
      for (int i = 0; i < bushes; ++i) {
        b.bush(b.rng.uniform(b.x0, b.x1), side * b.rng.uniform(edge + 1.0, edge + 12.0), b.rng.uniform(0.5, 1.5));
      }
      if (b.rng.chance(0.2)) {  // guard rail on posts
        const double zg = b.ground_at(0.5 * (b.x0 + b.x1), side * (edge + 0.3));
        b.box(0.5 * (b.x0 + b.x1), side * (edge + 0.3), 0.5 * kTileLength - 0.05, 0.05, zg + 0.45, zg + 0.8,
              PointLabel::wall, 0.5f);
        for (double sp = b.x0 + 1.0; sp < b.x1; sp += 4.0) {
          const double zp = b.ground_at(sp, side * (edge + 0.38));
          b.box(sp, side * (edge + 0.38), 0.05, 0.05, zp - 0.2, zp + 0.75, PointLabel::wall, 0.4f);
        }
      }
      if (b.rng.chance(0.12)) {  // farm buildings
        const double fs = b.rng.uniform(b.x0 + 5.0, b.x1 - 5.0);
        const double len = b.rng.uniform(12.0, 30.0);
        b.building(fs - 0.5 * len, fs + 0.5 * len, side, b.rng.uniform(18.0, 60.0), b.rng.uniform(8.0, 20.0),
                   b.rng.uniform(4.5, 10.0), false);
      }
      if (b.rng.chance(0.25)) b.sign(b.rng.uniform(b.x0, b.x1), side * (edge + 0.6));
    }
    const int pole_side = (seed_ & 1) ? 1 : -1;
    for (double sp = b.x0 + 7.0; sp < b.x1; sp += 50.0) {
      const double lat = pole_side * (edge + 4.0);
      const double zg = b.ground_at(sp, lat);
      b.cylinder(sp, lat, 0.14, zg - 0.3, zg + b.rng.uniform(7.5, 9.5), PointLabel::pole, 0.35f);
    }
  }

  void build_parking(Builder& b) {
    const RoadLayout& L = layout_;
    const double occ = L.field ? 0.0 : 0.2 + 0.5 * detail::unit_from_hash(detail::hash_combine(seed_, 83));
    for (int side = -1; side <= 1; side += 2) {
      if (!L.field) {
        for (int r = 0; r < 2; ++r) {
          const double lo = 5.0 + 18.0 * r;
          if (lo + 10.5 > L.raised_from - 1.0) break;
          for (int half = 0; half < 2; ++half) {
            const double lat = side * (lo + 2.6 + half * 5.3);
            for (double s = b.x0 + 1.3; s < b.x1; s += 2.6) {
              if (b.rng.chance(occ)) {
                b.parked_car(s, lat + b.rng.uniform(-0.2, 0.2), 0.5 * detail::kPi + b.rng.uniform(-0.06, 0.06) +
                                                                     (b.rng.chance(0.5) ? detail::kPi : 0.0));
              }
            }
          }
          const double lamp_lat = side * (lo + 5.25);
          for (double sl = b.x0 + 15.0; sl < b.x1; sl += 30.0) {
            const double zg = b.ground_at(sl, lamp_lat);
            b.cylinder(sl, lamp_lat, 0.15, zg - 0.3, zg + b.rng.uniform(8.0, 11.0), PointLabel::pole, 0.4f);
          }
        }
      } else if (b.rng.chance(0.3)) {
        b.tree(b.rng.uniform(b.x0, b.x1), side * b.rng.uniform(8.0, L.raised_from), b.rng.uniform(0.8, 1.4));
      }
      // Surroundings: a planted strip, then big low buildings far out.
      for (double st = b.x0 + b.rng.uniform(0.0, 6.0); st < b.x1; st += b.rng.uniform(6.0, 16.0)) {
        if (b.rng.chance(0.6)) {
          b.tree(st, side * (L.raised_from + b.rng.uniform(2.0, 6.0)), b.rng.uniform(0.8, 1.3));
        } else {
          b.bush(st, side * (L.raised_from + b.rng.uniform(1.0, 4.0)), b.rng.uniform(0.6, 1.4));
        }
      }
      if (b.rng.chance(0.35)) {
        b.building(b.x0 + 0.5, b.x1 - 0.5, side, L.raised_from + b.rng.uniform(10.0, 40.0), b.rng.uniform(20.0, 50.0),
                   b.rng.uniform(6.0, 12.0), false);
      }
    }
  }

  // --- indoor ------------------------------------------------------------------
  static constexpr double kIndoorOuter = 14.0;  // cross walls and ceilings span |y| <= this
  static constexpr double kIndoorTop = 8.0;     // walls rise to this height (above every ceiling)
  static constexpr double kWallHalf = 0.075;    // half the thickness of a wall

  struct IndoorSpace {
    double x0, x1, hw, height;
    int kind;  // 0 corridor, 1 room, 2 hall, 3 stair hall
  };

  Primitive& indoor_box(Builder& b, double x, double y, double hx, double hy, double z0, double z1, PointLabel label,
                        float refl, double yaw = 0.0) {
    return b.box(x, y, hx, hy, z0, z1, label, refl, yaw);
  }
  /// A wall along x at y = side * y_abs over [x_lo, x_hi], with doorways
  /// (x intervals, sorted) that leave a lintel above door height.
  void indoor_wall_x(Builder& b, int side, double y_abs, double x_lo, double x_hi, double z1,
                     const std::vector<std::pair<double, double>>& doors, double door_height) {
    double x = x_lo;
    const double y = side * y_abs;
    for (const auto& d : doors) {
      if (d.first > x) indoor_box(b, 0.5 * (x + d.first), y, 0.5 * (d.first - x), kWallHalf, -0.1, z1, PointLabel::wall, wall_refl_);
      indoor_box(b, 0.5 * (d.first + d.second), y, 0.5 * (d.second - d.first), kWallHalf, door_height, z1, PointLabel::wall,
                 wall_refl_);
      x = d.second;
    }
    if (x_hi > x) indoor_box(b, 0.5 * (x + x_hi), y, 0.5 * (x_hi - x), kWallHalf, -0.1, z1, PointLabel::wall, wall_refl_);
  }
  /// A table (top and four legs) centred at (x, y).
  void indoor_table(Builder& b, double x, double y, double hx, double hy, double yaw) {
    const double top = b.rng.uniform(0.70, 0.78);
    const float refl = static_cast<float>(b.rng.uniform(0.2, 0.7));
    indoor_box(b, x, y, hx, hy, top - 0.04, top, PointLabel::furniture, refl, yaw);
    const double c = std::cos(yaw), s = std::sin(yaw);
    for (int i = -1; i <= 1; i += 2) {
      for (int j = -1; j <= 1; j += 2) {
        const double lx = i * (hx - 0.05), ly = j * (hy - 0.05);
        indoor_box(b, x + c * lx - s * ly, y + s * lx + c * ly, 0.025, 0.025, 0.0, top - 0.04, PointLabel::furniture, refl, yaw);
      }
    }
  }
  /// A chair (seat and back) at (x, y) facing yaw.
  void indoor_chair(Builder& b, double x, double y, double yaw) {
    const float refl = static_cast<float>(b.rng.uniform(0.1, 0.5));
    indoor_box(b, x, y, 0.22, 0.22, 0.0, 0.46, PointLabel::furniture, refl, yaw);
    indoor_box(b, x - 0.2 * std::cos(yaw), y - 0.2 * std::sin(yaw), 0.03, 0.22, 0.46, b.rng.uniform(0.85, 1.0),
               PointLabel::furniture, refl, yaw);
  }
  /// Furniture against the side walls and in the two halves of a space
  /// beside the walking line, keeping |y| < clear free.
  void indoor_furnish(Builder& b, const IndoorSpace& sp, double clear) {
    const double len = sp.x1 - sp.x0;
    for (int side = -1; side <= 1; side += 2) {
      // Shelves and cabinets against the wall.
      for (double x = sp.x0 + b.rng.uniform(0.4, 1.5); x + 0.5 < sp.x1 - 0.3; x += b.rng.uniform(1.0, 3.5)) {
        if (!b.rng.chance(0.55)) continue;
        const double depth = b.rng.uniform(0.3, 0.6), width = b.rng.uniform(0.4, 1.2);
        if (sp.hw - depth < clear + 0.1) continue;
        const double h = b.rng.chance(0.5) ? b.rng.uniform(1.6, 2.2) : b.rng.uniform(0.7, 1.1);
        const double xc = std::min(x + width, sp.x1 - 0.2 - width);
        indoor_box(b, xc, side * (sp.hw - 0.5 * depth - 0.01), width, 0.5 * depth, 0.0, h, PointLabel::furniture,
                   static_cast<float>(b.rng.uniform(0.15, 0.7)));
        x = xc + width;
      }
      // Tables with chairs in the free band between the lane and the wall.
      const double band_lo = clear + 0.5, band_hi = sp.hw - 0.9;
      if (band_hi - band_lo < 0.8) continue;
      const int tables = static_cast<int>(len * (band_hi - band_lo) / 9.0) + (b.rng.chance(0.5) ? 1 : 0);
      for (int i = 0; i < tables; ++i) {
        const double hx = b.rng.uniform(0.35, 0.9), hy = std::min(b.rng.uniform(0.35, 0.6), 0.5 * (band_hi - band_lo));
        const double x = b.rng.uniform(sp.x0 + 0.6 + hx, std::max(sp.x0 + 0.7 + hx, sp.x1 - 0.6 - hx));
        const double y = side * b.rng.uniform(band_lo + hy, std::max(band_lo + hy + 0.01, band_hi - hy));
        const double yaw = b.rng.uniform(-0.3, 0.3);
        indoor_table(b, x, y, hx, hy, yaw);
        if (b.rng.chance(0.7)) indoor_chair(b, x + b.rng.uniform(-hx, hx), y + side * (hy + 0.35), -side * 0.5 * detail::kPi);
      }
    }
  }

  void build_indoor(Builder& b) {
    std::vector<IndoorSpace> spaces;
    for (double x = b.x0; x < b.x1 - 1e-6;) {
      IndoorSpace sp{};
      sp.x0 = x;
      const double r = b.rng.uniform();
      double len;
      sp.height = storey_height_;
      if (r < 0.4) {
        sp.kind = 0;
        sp.hw = b.rng.uniform(0.9, 1.6);
        len = b.rng.uniform(6.0, 20.0);
      } else if (r < 0.7) {
        sp.kind = 1;
        sp.hw = b.rng.uniform(2.5, 5.0);
        len = b.rng.uniform(5.0, 11.0);
      } else if (r < 0.88) {
        sp.kind = 2;
        sp.hw = b.rng.uniform(6.0, 11.0);
        len = b.rng.uniform(12.0, 22.0);
        sp.height = b.rng.uniform(4.5, 7.0);
      } else {
        sp.kind = 3;
        sp.hw = b.rng.uniform(3.0, 4.5);
        len = b.rng.uniform(8.0, 12.0);
        sp.height = 2.0 * storey_height_ + 0.3;
      }
      if (x + len > b.x1 - 4.0) len = b.x1 - x;  // the last space fills the tile
      sp.x1 = x + len;
      spaces.push_back(sp);
      x = sp.x1;
    }
    for (const IndoorSpace& sp : spaces) build_indoor_space(b, sp);
  }

  void build_indoor_space(Builder& b, const IndoorSpace& sp) {
    const double len = sp.x1 - sp.x0;
    // Cross wall at x0 with a doorway on the walking line (the walker stays
    // within |y| < 0.35, so the doorway is at least 1.2 m wide).
    const double door_w = sp.kind == 2 && b.rng.chance(0.3) ? b.rng.uniform(2.5, 4.0) : b.rng.uniform(1.2, 2.0);
    const double door_c = b.rng.uniform(-0.1, 0.1);
    const double door_h = b.rng.uniform(2.05, 2.3);
    const double lo = door_c - 0.5 * door_w, hi = door_c + 0.5 * door_w;
    indoor_box(b, sp.x0, 0.5 * (hi + kIndoorOuter), kWallHalf, 0.5 * (kIndoorOuter - hi), -0.1, kIndoorTop, PointLabel::wall, wall_refl_);
    indoor_box(b, sp.x0, 0.5 * (lo - kIndoorOuter), kWallHalf, 0.5 * (kIndoorOuter + lo), -0.1, kIndoorTop, PointLabel::wall, wall_refl_);
    indoor_box(b, sp.x0, door_c, kWallHalf, 0.5 * door_w, door_h, kIndoorTop, PointLabel::wall, wall_refl_);
    if (door_w < 2.1 && b.rng.chance(0.5)) {
      // An open leaf hinged at one jamb, swung 95-165 degrees into the space
      // (away from the walking line).
      const int side = b.rng.chance(0.5) ? 1 : -1;
      const double w = std::min(door_w, 1.0);
      const double a = b.rng.uniform(95.0, 165.0) * detail::kPi / 180.0;
      const double hy = side > 0 ? hi : lo;
      const double dx = std::sin(a), dy = side * -std::cos(a);
      indoor_box(b, sp.x0 + kWallHalf + 0.5 * w * dx, hy + 0.5 * w * dy, 0.5 * w, 0.02, 0.01, door_h - 0.02, PointLabel::door,
                 static_cast<float>(b.rng.uniform(0.2, 0.7)), std::atan2(dy, dx));
    }
    // Ceiling over the whole width (side rooms included).
    indoor_box(b, 0.5 * (sp.x0 + sp.x1), 0.0, 0.5 * len, kIndoorOuter, sp.height, sp.height + 0.3, PointLabel::ceiling,
               static_cast<float>(b.rng.uniform(0.5, 0.8)));
    for (int side = -1; side <= 1; side += 2) {
      std::vector<std::pair<double, double>> doors;
      if ((sp.kind == 0 || sp.kind == 1) && len > 4.0 && b.rng.chance(sp.kind == 0 ? 0.8 : 0.4)) {
        // Side rooms behind the wall, each with a door, divided by partitions.
        const double depth = b.rng.uniform(3.0, 6.0);
        const double outer = sp.hw + depth;
        double x = sp.x0;
        while (x < sp.x1 - 1e-6) {
          double rl = b.rng.uniform(3.0, 6.0);
          if (x + rl > sp.x1 - 2.5) rl = sp.x1 - x;
          const double dw = b.rng.uniform(0.85, 1.0);
          const double d0 = b.rng.uniform(x + 0.3, std::max(x + 0.31, x + rl - dw - 0.3));
          if (rl > dw + 0.6) doors.push_back({d0, d0 + dw});
          const IndoorSpace room{x, x + rl, 0.5 * depth, sp.height, 1};
          // Furniture of the side room, in its own frame shifted to its centre line.
          const double yc = side * (sp.hw + 0.5 * depth);
          for (int k = 0; k < 2; ++k) {
            if (!b.rng.chance(0.7)) continue;
            const double fd = b.rng.uniform(0.3, 0.7), fw = b.rng.uniform(0.4, 0.9);
            const double fx = b.rng.uniform(room.x0 + 0.2 + fw, std::max(room.x0 + 0.21 + fw, room.x1 - 0.2 - fw));
            indoor_box(b, fx, yc + side * (0.5 * depth - 0.5 * fd - 0.01), fw, 0.5 * fd, 0.0,
                       b.rng.chance(0.5) ? 0.75 : b.rng.uniform(1.4, 2.1), PointLabel::furniture,
                       static_cast<float>(b.rng.uniform(0.15, 0.7)));
          }
          if (x + rl < sp.x1 - 1e-6) {
            indoor_box(b, x + rl, side * (sp.hw + 0.5 * depth), kWallHalf, 0.5 * depth, -0.1, kIndoorTop, PointLabel::wall, wall_refl_);
          }
          x += rl;
        }
        indoor_box(b, 0.5 * (sp.x0 + sp.x1), side * (outer + kWallHalf), 0.5 * len, kWallHalf, -0.1, kIndoorTop, PointLabel::wall,
                   wall_refl_);
      }
      indoor_wall_x(b, side, sp.hw + kWallHalf, sp.x0, sp.x1, kIndoorTop, doors, b.rng.uniform(2.0, 2.2));
    }
    if (sp.kind == 0) {
      // Corridor: the odd cabinet, bin or radiator against a wall.
      for (double x = sp.x0 + b.rng.uniform(1.0, 4.0); x < sp.x1 - 1.0; x += b.rng.uniform(2.5, 7.0)) {
        const int side = b.rng.chance(0.5) ? 1 : -1;
        const double depth = b.rng.uniform(0.15, 0.45);
        if (sp.hw - depth < 0.75) continue;
        indoor_box(b, x, side * (sp.hw - 0.5 * depth - 0.01), b.rng.uniform(0.2, 0.6), 0.5 * depth, 0.0,
                   b.rng.uniform(0.4, 1.2), PointLabel::furniture, static_cast<float>(b.rng.uniform(0.2, 0.7)));
      }
      return;
    }
    double clear = 0.9;
    if (sp.kind == 2) {
      // Hall: a grid of columns off the walking line.
      const double gx = b.rng.uniform(4.0, 7.0), gy = b.rng.uniform(4.0, 7.0);
      const bool round = b.rng.chance(0.5);
      const double r = b.rng.uniform(0.2, 0.35);
      const double ox = b.rng.uniform(0.0, gx);
      for (double x = sp.x0 + 1.0 + ox; x < sp.x1 - 1.0; x += gx) {
        for (double y = 0.5 * gy; y < sp.hw - 1.0; y += gy) {
          for (int side = -1; side <= 1; side += 2) {
            if (round) {
              b.cylinder(x, side * y, r, -0.1, sp.height + 0.1, PointLabel::pole, wall_refl_);
            } else {
              indoor_box(b, x, side * y, r, r, -0.1, sp.height + 0.1, PointLabel::pole, wall_refl_);
            }
          }
        }
      }
      clear = std::max(1.2, 0.5 * gy - r - 0.6);
      if (b.rng.chance(0.5)) {
        // A counter across part of the hall, beside the walking line.
        const int side = b.rng.chance(0.5) ? 1 : -1;
        const double cl = b.rng.uniform(2.0, 5.0);
        indoor_box(b, b.rng.uniform(sp.x0 + 1.0 + 0.5 * cl, std::max(sp.x0 + 1.01 + 0.5 * cl, sp.x1 - 1.0 - 0.5 * cl)),
                   side * (1.6 + 0.3), 0.5 * cl, 0.3, 0.0, 1.1, PointLabel::furniture, static_cast<float>(b.rng.uniform(0.3, 0.7)));
      }
    }
    if (sp.kind == 3) {
      // Stair hall: a straight flight along one side wall up to a landing at
      // the next storey, rising 0.15-0.18 m per 0.26-0.30 m tread.
      const int side = b.rng.chance(0.5) ? 1 : -1;
      const double rise_total = storey_height_ + 0.15;
      const int steps = static_cast<int>(std::ceil(rise_total / 0.17));
      const double rise = rise_total / steps, tread = b.rng.uniform(0.26, 0.30);
      const double width = b.rng.uniform(1.1, 1.4);
      const double y = side * (sp.hw - 0.5 * width);
      const double start = sp.x0 + 0.8;
      if (start + steps * tread + 1.2 < sp.x1) {
        for (int i = 0; i < steps; ++i) {
          indoor_box(b, start + (i + 0.5) * tread, y, 0.5 * tread, 0.5 * width, -0.1, (i + 1) * rise, PointLabel::stairs, 0.45f);
        }
        const double land0 = start + steps * tread;
        indoor_box(b, 0.5 * (land0 + sp.x1), y, 0.5 * (sp.x1 - land0), 0.5 * width, rise_total - 0.25, rise_total,
                   PointLabel::stairs, 0.45f);
      }
      return;  // the flight and its landing furnish the stair hall
    }
    if (sp.hw > 2.0) indoor_furnish(b, sp, clear);
  }

  std::uint64_t seed_;
  SceneStyle style_;
  RoadLayout layout_;
  double curve_amp_[2] = {0, 0}, curve_freq_[2] = {0, 0}, curve_phase_[2] = {0, 0};
  double grade_ = 0.0;
  double along_amp_[2] = {0, 0}, along_freq_[2] = {0, 0}, along_phase_[2] = {0, 0};
  double relief_amp_[2] = {0, 0}, relief_kx_[2] = {0, 0}, relief_ky_[2] = {0, 0}, relief_phase_[2] = {0, 0};
  double relief_start_ = 1.0, relief_ramp_ = 4.0;
  double ditch_depth_ = 0.0, ditch_center_ = 0.0, ditch_half_width_ = 1.0;
  double roughness_amp_ = 0.02;
  float asphalt_ = 0.12f;
  double storey_height_ = 3.0;  // indoor
  float floor_refl_ = 0.3f, wall_refl_ = 0.6f;
  std::vector<Stream> streams_;
  std::unordered_map<long, Tile> cache_;
};

}  // namespace sim
}  // namespace eadreg

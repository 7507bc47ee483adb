#pragma once
// Analytic scene primitives of the simulator (yaw-oriented boxes, vertical
// cylinders, ellipsoids), their ray intersection, the per-point labels, and
// the stateless hashing that makes every random choice a pure function of a
// seed (so tiles can be rebuilt in any order and give the same scene).
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

namespace eadreg {
namespace sim {

/// What a simulated point hit. Points of moving objects are flagged by
/// is_moving(); everything else is static scenery.
enum class PointLabel : std::uint8_t {
  road = 1,
  sidewalk = 2,  // raised surfaces behind kerbs, including the kerb face
  terrain = 3,   // grass, gravel, fields, the open lot
  building = 4,
  wall = 5,      // walls, fences, guard rails
  pole = 6,
  sign = 7,
  trunk = 8,
  vegetation = 9,
  parked_vehicle = 10,
  moving_vehicle = 11,
  pedestrian = 12,  // always moving
  floor = 13,       // indoor style: the floor (ground)
  ceiling = 14,
  furniture = 15,   // tables, chairs, shelves, cabinets, counters
  stairs = 16,
  door = 17,        // open door leaves
};

/// True for labels of objects that move between frames (outliers for registration).
inline bool is_moving(PointLabel label) {
  return label == PointLabel::moving_vehicle || label == PointLabel::pedestrian;
}

/// True for ground labels (road, sidewalk, terrain, an indoor floor).
inline bool is_ground(PointLabel label) {
  return label == PointLabel::road || label == PointLabel::sidewalk || label == PointLabel::terrain ||
         label == PointLabel::floor;
}

namespace detail {

inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
inline std::uint64_t hash_combine(std::uint64_t a, std::uint64_t b) { return splitmix64(a ^ splitmix64(b)); }
/// Uniform in [0, 1) from a hash.
inline double unit_from_hash(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

/// Seeded generator with distributions defined here (not by the standard
/// library's implementation-defined ones), so scenes are the same everywhere.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  bool chance(double p) { return uniform() < p; }
  int integer(int lo, int hi) {  // inclusive
    return lo + static_cast<int>(uniform() * (hi - lo + 1) * 0.999999999);
  }
  double normal() {
    const double u1 = 1.0 - uniform();
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  std::uint64_t bits() { return engine_(); }

 private:
  std::mt19937_64 engine_;
};

/// Smooth value noise in [-1, 1] on a square lattice of `cell` metres.
inline double value_noise(double x, double y, double cell, std::uint64_t seed) {
  const double fx = x / cell, fy = y / cell;
  const double ix = std::floor(fx), iy = std::floor(fy);
  double ux = fx - ix, uy = fy - iy;
  ux = ux * ux * (3.0 - 2.0 * ux);
  uy = uy * uy * (3.0 - 2.0 * uy);
  const auto corner = [&](double cx, double cy) {
    const std::uint64_t h = hash_combine(hash_combine(seed, static_cast<std::uint64_t>(static_cast<std::int64_t>(cx))),
                                         static_cast<std::uint64_t>(static_cast<std::int64_t>(cy)));
    return 2.0 * unit_from_hash(h) - 1.0;
  };
  const double a = corner(ix, iy), b = corner(ix + 1, iy), c = corner(ix, iy + 1), d = corner(ix + 1, iy + 1);
  return (a + (b - a) * ux) + ((c + (d - c) * ux) - (a + (b - a) * ux)) * uy;
}

}  // namespace detail

/// Shape of a primitive.
enum class Shape : std::uint8_t { box, cylinder, ellipsoid };

/// Window grid on a building's faces; a ray through a window either passes
/// the glass (no return) or hits the recessed pane behind the facade plane.
struct Facade {
  float column_pitch = 0.0f;  // metres between window columns; 0 = blank facade
  float window_width = 1.2f;
  float floor_height = 3.0f;
  float sill = 0.9f;           // window bottom above the floor
  float window_height = 1.4f;
  float recess = 0.2f;         // depth of the pane behind the facade plane
  float glass_pass = 0.4f;     // chance a ray through a window returns nothing
};

/// One primitive in world coordinates. A box is centred at (cx, cy), rotated
/// by yaw about z, with half extents hx, hy and vertical extent [z0, z1]; a
/// cylinder is vertical with radius hx; an ellipsoid has semi-axes hx, hy
/// (rotated by yaw) and (z1 - z0) / 2. Moving primitives are at (cx, cy) at
/// time t_ref and move with (vx, vy).
struct Primitive {
  Shape shape = Shape::box;
  PointLabel label = PointLabel::building;
  float reflectivity = 0.3f;
  float porosity = 0.0f;  // chance a ray passes through (foliage, fences)
  double cx = 0.0, cy = 0.0;
  double cos_yaw = 1.0, sin_yaw = 0.0;
  double hx = 1.0, hy = 1.0;
  double z0 = 0.0, z1 = 1.0;
  double vx = 0.0, vy = 0.0, t_ref = 0.0;
  std::uint32_t id = 0;
  Facade facade;

  void set_yaw(double yaw) {
    cos_yaw = std::cos(yaw);
    sin_yaw = std::sin(yaw);
  }
  /// Radius of a vertical cylinder around (cx, cy) that contains the primitive.
  double bound_radius() const {
    switch (shape) {
      case Shape::box: return std::sqrt(hx * hx + hy * hy);
      case Shape::cylinder: return hx;
      case Shape::ellipsoid: return hx > hy ? hx : hy;
    }
    return hx;
  }
  bool moving() const { return vx != 0.0 || vy != 0.0; }
};

/// Where a ray hit a primitive.
struct PrimitiveHit {
  double t = std::numeric_limits<double>::infinity();
  double t_exit = std::numeric_limits<double>::infinity();
  double nx = 0.0, ny = 0.0, nz = 1.0;  // unit outward normal, world frame
  double face_u = 0.0;  // box: coordinate along the hit face (for facades)
  bool side_face = false;  // box: hit a vertical face
};

/// Intersects a ray (origin relative to the primitive's centre at the time
/// of the ray, world-aligned axes; unit direction) with a primitive. Returns
/// false when it misses or the entry is beyond t_max. A ray starting inside
/// reports no hit (the sensor is never inside scenery).
inline bool intersect(const Primitive& p, double ox, double oy, double oz, double dx, double dy, double dz,
                      double t_max, PrimitiveHit& hit) {
  // Into the primitive's yaw frame.
  const double lx = p.cos_yaw * ox + p.sin_yaw * oy, ly = -p.sin_yaw * ox + p.cos_yaw * oy;
  const double ldx = p.cos_yaw * dx + p.sin_yaw * dy, ldy = -p.sin_yaw * dx + p.cos_yaw * dy;
  constexpr double inf = std::numeric_limits<double>::infinity();
  if (p.shape == Shape::box) {
    double t_near = -inf, t_far = inf;
    int axis = -1;
    double sign = 0.0;
    const double o3[3] = {lx, ly, oz - 0.5 * (p.z0 + p.z1)};
    const double d3[3] = {ldx, ldy, dz};
    const double h3[3] = {p.hx, p.hy, 0.5 * (p.z1 - p.z0)};
    for (int k = 0; k < 3; ++k) {
      if (std::abs(d3[k]) < 1e-12) {
        if (o3[k] < -h3[k] || o3[k] > h3[k]) return false;
        continue;
      }
      const double inv = 1.0 / d3[k];
      double ta = (-h3[k] - o3[k]) * inv, tb = (h3[k] - o3[k]) * inv;
      double s = -1.0;
      if (ta > tb) {
        const double tmp = ta;
        ta = tb;
        tb = tmp;
        s = 1.0;
      }
      if (ta > t_near) {
        t_near = ta;
        axis = k;
        sign = s;
      }
      if (tb < t_far) t_far = tb;
      if (t_near > t_far) return false;
    }
    if (t_near <= 0.0 || t_near >= t_max || axis < 0) return false;
    hit.t = t_near;
    hit.t_exit = t_far;
    double lnx = 0.0, lny = 0.0;
    if (axis == 0) lnx = sign;
    if (axis == 1) lny = sign;
    hit.nx = p.cos_yaw * lnx - p.sin_yaw * lny;
    hit.ny = p.sin_yaw * lnx + p.cos_yaw * lny;
    hit.nz = axis == 2 ? sign : 0.0;
    hit.side_face = axis != 2;
    hit.face_u = axis == 0 ? ly + t_near * ldy + p.hy : lx + t_near * ldx + p.hx;
    return true;
  }
  if (p.shape == Shape::cylinder) {
    const double a = ldx * ldx + ldy * ldy;
    if (a < 1e-14) return false;
    const double b = lx * ldx + ly * ldy;
    const double c = lx * lx + ly * ly - p.hx * p.hx;
    const double disc = b * b - a * c;
    if (disc < 0.0 || c < 0.0) return false;
    const double sq = std::sqrt(disc);
    const double t = (-b - sq) / a;
    if (t <= 0.0 || t >= t_max) return false;
    const double z = oz + t * dz;
    if (z < p.z0 || z > p.z1) return false;
    hit.t = t;
    hit.t_exit = (-b + sq) / a;
    const double hx_ = (lx + t * ldx) / p.hx, hy_ = (ly + t * ldy) / p.hx;
    hit.nx = p.cos_yaw * hx_ - p.sin_yaw * hy_;
    hit.ny = p.sin_yaw * hx_ + p.cos_yaw * hy_;
    hit.nz = 0.0;
    hit.side_face = true;
    return true;
  }
  // Ellipsoid: scale to the unit sphere.
  const double hz = 0.5 * (p.z1 - p.z0);
  const double sx = lx / p.hx, sy = ly / p.hy, sz = (oz - 0.5 * (p.z0 + p.z1)) / hz;
  const double sdx = ldx / p.hx, sdy = ldy / p.hy, sdz = dz / hz;
  const double a = sdx * sdx + sdy * sdy + sdz * sdz;
  const double b = sx * sdx + sy * sdy + sz * sdz;
  const double c = sx * sx + sy * sy + sz * sz - 1.0;
  const double disc = b * b - a * c;
  if (disc < 0.0 || c < 0.0) return false;
  const double sq = std::sqrt(disc);
  const double t = (-b - sq) / a;
  if (t <= 0.0 || t >= t_max) return false;
  hit.t = t;
  hit.t_exit = (-b + sq) / a;
  double gx = (sx + t * sdx) / p.hx, gy = (sy + t * sdy) / p.hy, gz = (sz + t * sdz) / hz;
  const double gn = std::sqrt(gx * gx + gy * gy + gz * gz);
  gx /= gn;
  gy /= gn;
  gz /= gn;
  hit.nx = p.cos_yaw * gx - p.sin_yaw * gy;
  hit.ny = p.sin_yaw * gx + p.cos_yaw * gy;
  hit.nz = gz;
  hit.side_face = false;
  return true;
}

}  // namespace sim
}  // namespace eadreg

#pragma once
// Point and cloud traits: how eadreg reads the user's own types.
//
// A point type P is supported when point_traits<P> is specialised with
//   static constexpr bool is_specialized = true;
//   static Eigen::Vector3d xyz(const P&);   // or Vector3f
// Specialisations are already provided for any struct with x, y, z members
// (pcl::PointXYZ and friends, without including PCL) and for Eigen fixed-size
// vectors of size 3 or 4 (the fourth coordinate is ignored).
//
// A cloud type C is supported when cloud_traits<C> is specialised with
//   static constexpr bool is_specialized = true;
//   static std::size_t size(const C&);
//   static Eigen::Vector3d point(const C&, std::size_t i);   // or Vector3f
// Return double to keep UTM-sized coordinates exact: the pipeline recentres
// in double before its float stages.
// Provided: std::vector<P> of any supported P, and Eigen matrices that are
// 3xN (one point per column) or Nx3 (one point per row). For a matrix whose
// shape is only known at run time, rows() == 3 means 3xN, otherwise cols()
// must be 3.
#include <cstddef>
#include <string>
#include <type_traits>
#include <vector>

#include "eadreg/core/error.hpp"
#include "eadreg/core/types.hpp"

namespace eadreg {

namespace detail {
template <typename T, typename = void>
struct has_xyz_members : std::false_type {};
template <typename T>
struct has_xyz_members<T, std::void_t<decltype(std::declval<const T&>().x),
                                      decltype(std::declval<const T&>().y),
                                      decltype(std::declval<const T&>().z)>>
    : std::bool_constant<std::is_arithmetic_v<std::decay_t<decltype(std::declval<const T&>().x)>>> {};

template <typename T>
struct is_eigen_dense : std::is_base_of<Eigen::DenseBase<T>, T> {};

template <typename T, typename = void>
struct is_eigen_point : std::false_type {};
template <typename T>
struct is_eigen_point<T, std::enable_if_t<is_eigen_dense<T>::value>>
    : std::bool_constant<(T::SizeAtCompileTime == 3 || T::SizeAtCompileTime == 4) &&
                         (T::RowsAtCompileTime == 1 || T::ColsAtCompileTime == 1)> {};

template <typename T, typename = void>
struct is_eigen_cloud : std::false_type {};
template <typename T>
struct is_eigen_cloud<T, std::enable_if_t<is_eigen_dense<T>::value>>
    : std::bool_constant<!is_eigen_point<T>::value> {};
}  // namespace detail

/// Primary template: not a point. Specialise it for your own type.
template <typename P, typename Enable = void>
struct point_traits {
  static constexpr bool is_specialized = false;
};

/// Structs with arithmetic x, y, z members.
template <typename P>
struct point_traits<P, std::enable_if_t<detail::has_xyz_members<P>::value &&
                                        !detail::is_eigen_dense<P>::value>> {
  static constexpr bool is_specialized = true;
  static Eigen::Vector3d xyz(const P& p) {
    return {static_cast<double>(p.x), static_cast<double>(p.y), static_cast<double>(p.z)};
  }
};

/// Eigen fixed-size vectors of size 3 or 4 (x, y, z are the first three).
template <typename P>
struct point_traits<P, std::enable_if_t<detail::is_eigen_point<P>::value>> {
  static constexpr bool is_specialized = true;
  static Eigen::Vector3d xyz(const P& p) {
    return Eigen::Vector3d(static_cast<double>(p(0)), static_cast<double>(p(1)), static_cast<double>(p(2)));
  }
};

/// Primary template: not a cloud. Specialise it for your own container.
template <typename C, typename Enable = void>
struct cloud_traits {
  static constexpr bool is_specialized = false;
};

/// std::vector of any supported point type (including aligned allocators).
template <typename P, typename A>
struct cloud_traits<std::vector<P, A>, std::enable_if_t<point_traits<P>::is_specialized>> {
  static constexpr bool is_specialized = true;
  static std::size_t size(const std::vector<P, A>& c) { return c.size(); }
  static auto point(const std::vector<P, A>& c, std::size_t i) { return point_traits<P>::xyz(c[i]); }
};

/// Eigen matrices, 3xN or Nx3.
template <typename M>
struct cloud_traits<M, std::enable_if_t<detail::is_eigen_cloud<M>::value>> {
  static constexpr bool is_specialized = true;
  static bool column_major_points(const M& m) {
    if constexpr (M::RowsAtCompileTime == 3) {
      return true;
    } else if constexpr (M::ColsAtCompileTime == 3) {
      return false;
    } else {
      if (m.rows() == 3) return true;
      if (m.cols() == 3) return false;
      throw invalid_argument("cloud_traits<Eigen matrix>: expected a 3xN or Nx3 matrix, found " +
                             std::to_string(m.rows()) + "x" + std::to_string(m.cols()));
    }
  }
  static std::size_t size(const M& m) {
    return static_cast<std::size_t>(column_major_points(m) ? m.cols() : m.rows());
  }
  static Eigen::Vector3d point(const M& m, std::size_t i) {
    const auto k = static_cast<Eigen::Index>(i);
    if (column_major_points(m)) {
      return Eigen::Vector3d(static_cast<double>(m(0, k)), static_cast<double>(m(1, k)), static_cast<double>(m(2, k)));
    }
    return Eigen::Vector3d(static_cast<double>(m(k, 0)), static_cast<double>(m(k, 1)), static_cast<double>(m(k, 2)));
  }
};

/// x, y, z of one point of any supported type, in the precision its traits
/// give (the built-in ones: double).
template <typename P>
auto point_xyz(const P& p) {
  static_assert(point_traits<P>::is_specialized,
                "eadreg: this point type is not supported. Give it x, y, z members or specialise "
                "eadreg::point_traits<YourPoint> with is_specialized = true and "
                "static Eigen::Vector3f xyz(const YourPoint&).");
  return point_traits<P>::xyz(p);
}

/// Number of points in a cloud of any supported type.
template <typename C>
std::size_t cloud_size(const C& cloud) {
  static_assert(cloud_traits<C>::is_specialized,
                "eadreg: this cloud type is not supported. Use std::vector of a supported point, a "
                "3xN/Nx3 Eigen matrix, or specialise eadreg::cloud_traits<YourCloud> with "
                "is_specialized = true, size() and point(cloud, i).");
  return cloud_traits<C>::size(cloud);
}

/// Copies a cloud of any supported type into eadreg's 3xN float layout.
template <typename C>
Points3f to_points3f(const C& cloud) {
  const std::size_t n = cloud_size(cloud);
  Points3f out(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    out.col(static_cast<Eigen::Index>(i)) = cloud_traits<C>::point(cloud, i).template cast<float>();
  }
  return out;
}

/// The same in double, exact for double input (UTM-sized coordinates).
template <typename C>
Points3d to_points3d(const C& cloud) {
  const std::size_t n = cloud_size(cloud);
  Points3d out(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    out.col(static_cast<Eigen::Index>(i)) = cloud_traits<C>::point(cloud, i).template cast<double>();
  }
  return out;
}

}  // namespace eadreg

// A downstream program: registers its own point type with eadreg's traits
// and checks a basic geometric result, so the consumer build proves the
// headers and their dependencies are found and usable.
#include <cstdio>
#include <vector>

#include <eadreg/core/point_traits.hpp>
#include <eadreg/search/kdtree.hpp>

namespace downstream {
struct Point {
  double x, y, z;
};
}  // namespace downstream

int main() {
  std::vector<downstream::Point> cloud{{0, 0, 0}, {1, 0, 0}, {0, 2, 0}, {0, 0, 3}};
  const eadreg::KdTree3f tree(eadreg::to_points3f(cloud));
  const auto [index, squared_distance] = tree.nearest(Eigen::Vector3f(0.9f, 0.1f, 0.0f));
  if (index != 1 || squared_distance > 0.03f) {
    std::printf("consumer: wrong nearest neighbour %u\n", index);
    return 1;
  }
  std::printf("consumer: ok\n");
  return 0;
}

// Writes the small seed corpora in fuzz/corpus/<target>/ with the library's
// own writers plus hand-written files in every encoding. Regenerate with
//   g++ -std=c++17 -Iinclude -I/usr/include/eigen3 fuzz/make_corpus.cpp -o /tmp/make_corpus && /tmp/make_corpus fuzz/corpus
// (scripts/fuzz.sh only uses the committed files).
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "eadreg/io/kitti_dataset.hpp"
#include "eadreg/io/point_cloud_file.hpp"
#include "eadreg/nn/weights_file.hpp"

namespace fs = std::filesystem;

static fs::path root;

static void seed(const std::string& target, const std::string& name, const std::string& bytes) {
  fs::create_directories(root / target);
  std::ofstream out(root / target / name, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

template <typename T>
static void put(std::string& out, T v) {
  eadreg::io::detail::store_le<T>(out, v);
}

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_corpus OUTPUT_DIR\n";
    return 2;
  }
  root = argv[1];
  using namespace eadreg::io;
  eadreg::Points3f xyz(3, 3);
  xyz << 1.5f, -2.0f, 0.0f, 10.0f, 0.25f, -7.0f, 3.0f, 4.0f, 1e3f;
  Eigen::VectorXf intensity(3);
  intensity << 0.0f, 0.5f, 1.0f;

  // KITTI .bin
  seed("kitti_bin", "three_points.bin", encode_kitti_bin(xyz, &intensity));
  {
    std::string nan_point = encode_kitti_bin(xyz.leftCols(1));
    put<std::uint32_t>(nan_point, 0x7fc00000u);  // x = NaN
    nan_point += std::string(12, '\0');
    seed("kitti_bin", "nan_point.bin", nan_point);
  }

  // PLY
  seed("ply", "binary_intensity.ply", encode_ply(xyz, &intensity));
  seed("ply", "ascii_extras.ply",
       "ply\nformat ascii 1.0\ncomment hand-written\nelement vertex 2\nproperty float nx\nproperty double x\n"
       "property double y\nproperty double z\nproperty uchar red\nproperty ushort intensity\n"
       "property list uchar int n\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
       "0 1.25 -2 3e2 255 17 2 1 2\n1 4 5 6 0 65535 0\n3 0 1 1\n");
  {
    std::string f =
        "ply\nformat binary_little_endian 1.0\nelement meta 1\nproperty list ushort short tags\n"
        "element vertex 2\nproperty uchar red\nproperty double x\nproperty double y\nproperty double z\n"
        "property char intensity\nend_header\n";
    put<std::uint16_t>(f, 2);
    put<std::int16_t>(f, 1);
    put<std::int16_t>(f, -1);
    for (int i = 0; i < 2; ++i) {
      put<std::uint8_t>(f, 7);
      for (int k = 0; k < 3; ++k) put<double>(f, 0.5 * (i + k));
      put<std::int8_t>(f, -3);
    }
    seed("ply", "binary_double_lists.ply", f);
  }

  // PCD
  seed("pcd", "binary_intensity.pcd", encode_pcd(xyz, &intensity));
  seed("pcd", "ascii_multicount.pcd",
       "# hand-written\nVERSION .7\nFIELDS rgb x y z normal intensity\nSIZE 4 4 4 8 4 2\nTYPE U F F F F U\n"
       "COUNT 1 1 1 1 3 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
       "4278190335 1.5 -2 3.25e1 0 0 1 1000\n0 -0.125 7 -8 nan nan nan 65535\n");
  {
    // x y z intensity, struct of arrays, LZF: literal runs and two back-references.
    std::string soa_x;
    for (float v : {1.0f, 2.0f, 3.0f}) put(soa_x, v);
    std::string lzf;
    lzf += static_cast<char>(11);
    lzf += soa_x;                     // x: 12 literal bytes
    lzf += static_cast<char>(3);
    put(lzf, 0.5f);                   // y[0]
    lzf += static_cast<char>(6 << 5);
    lzf += static_cast<char>(3);      // copy 8 bytes from 4 back: y[1], y[2]
    lzf += static_cast<char>(11);
    for (float v : {-1.0f, -2.0f, -3.0f}) put(lzf, v);  // z
    lzf += static_cast<char>(7 << 5);
    lzf += static_cast<char>(3);
    lzf += static_cast<char>(23);     // copy 12 bytes from 24 back: intensity = y
    std::string f =
        "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA binary_compressed\n";
    put<std::uint32_t>(f, static_cast<std::uint32_t>(lzf.size()));
    put<std::uint32_t>(f, 48);
    seed("pcd", "compressed_backrefs.pcd", f + lzf);
  }
  {
    // Written by Open3D 0.16 (write_point_cloud(..., compressed=True)).
    const char open3d[] =
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z normal_x normal_y normal_z rgb\n"
    "SIZE 4 4 4 4 4 4 4\n"
    "TYPE F F F F F F F\n"
    "COUNT 1 1 1 1 1 1 1\n"
    "WIDTH 6\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS 6\n"
    "DATA binary_compressed\n"
    "\x58\x00\x00\x00\xa8\x00\x00\x00\x0b\x00\x00\xc0\x3f\x00\x00\x00\x3e\x00\x00\x20\x41\x20\x07\x01"
    "\xbf\x00\x60\x0f\x40\x13\x08\x10\xc0\x00\x00\x80\x40\x00\x00\xa0\x20\x17\x00\x80\x20\x1f\x40\x0f"
    "\x40\x03\x00\x40\x20\x13\x04\x80\xbf\x00\x00\xf0\x20\x17\x00\xf8\x20\x0b\x40\x0f\x40\x03\xe0\x27"
    "\x00\x00\x80\x20\x77\xe0\x0b\x03\x00\xff\xc0\x02\x06\x00\x80\x80\x80\x00\xff\xff\x20\x0f\x20\x00";
    seed("pcd", "compressed_open3d.pcd", std::string(open3d, sizeof(open3d) - 1));
  }

  // KITTI text files
  seed("pair_list", "two_pairs.txt",
       "0 10 0.99500416527802582 -0.099833416646828155 0 -7.5 0.099833416646828155 0.99500416527802582 0 "
       "0.125 0 0 1 -0.0625\n"
       "1 11 1 0 0 0 0 1 0 0 0 0 1 1e-3\n");
  {
    std::vector<FramePair> pairs(1);
    pairs[0].source = 5;
    pairs[0].target = 15;
    pairs[0].T_target_source.topLeftCorner<3, 3>() =
        Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    pairs[0].T_target_source.topRightCorner<3, 1>() = Eigen::Vector3d(-7.25, 0.125, 1e-7);
    seed("pair_list", "written.txt", encode_pair_list(pairs));
  }
  seed("calib", "calib.txt",
       "P0: 7.0e+02 0.0 6.0e+02 0.0 0.0 7.0e+02 1.8e+02 0.0 0.0 0.0 1.0 0.0\n"
       "P1: 7.0e+02 0.0 6.0e+02 -3.8e+02 0.0 7.0e+02 1.8e+02 0.0 0.0 0.0 1.0 0.0\n"
       "Tr: 0 -1 0 -0.01 0 0 -1 -0.05 1 0 0 -0.3\n");
  seed("calib", "tr_only_crlf.txt", "Tr: 1 0 0 0.5 0 1 0 0 0 0 1 0\r\n");
  seed("poses", "poses.txt",
       "1 0 0 0 0 1 0 0 0 0 1 0\n"
       "0.98006658 -0.19866933 0 0.5 0.19866933 0.98006658 0 -0.025 0 0 1 0.75\n"
       "0 -1 0 4 1 0 0 5 0 0 1 6\n\n");

  // Weights: first byte selects raw (even) or size/CRC-repaired (odd) parsing.
  {
    eadreg::WeightsFile w("seed");
    w.set_int("format_test", 3);
    w.set_float("voxel_size", 0.3);
    w.set_string("note", "seed");
    w.set_int_list("levels", {1024, 512, 256});
    w.add_tensor("layer0.weight", {2, 3}, {1, 2, 3, 4, 5, 6});
    w.add_tensor("layer0.bias", {2}, {0.5f, -0.5f});
    const std::vector<unsigned char> bytes = w.serialize();
    const std::string file(bytes.begin(), bytes.end());
    seed("weights", "raw.eadw", std::string(1, '\0') + file);
    seed("weights", "repaired.eadw", std::string(1, '\1') + file);
  }
  std::cout << "seeds written under " << root << "\n";
  return 0;
}

#pragma once
// `eadreg view SRC TGT [--T F] [--gt F] --out file.png|svg`: a bird's-eye
// picture of a pair before (left: source in the target frame by identity)
// and after registration (right: source warped by T_target_source), with
// superpoint correspondences coloured by correctness as in the paper's
// Fig. 3 (green: the matched target point lies within --correct-within
// metres of the point's ground-truth position; the paper uses 5 m, we
// default to 1 m). PNG through libpng, SVG as text. Exit codes as main.cpp.
#include <png.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <eadreg/core/metrics.hpp>
#include <eadreg/core/transform.hpp>
#include <eadreg/eadreg.hpp>
#include <eadreg/io/parse_util.hpp>
#include <eadreg/io/point_cloud_file.hpp>
#include <eadreg/search/kdtree.hpp>

#include "args.hpp"
#include "common.hpp"
#include "output_file.hpp"

namespace eadreg::cli {

namespace view_detail {

/// A 4x4 rigid transform from a text file holding 12 (3x4) or 16 (4x4)
/// numbers, row-major, separated by white space. A near-rotation (as printed
/// with limited digits) is projected onto SO(3); anything further off is a
/// format_error.
inline Transform read_transform_file(const std::string& path) {
  const std::string text = io::detail::read_file_bytes(path);
  std::vector<double> numbers;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
    if (i >= text.size()) break;
    std::size_t end = i;
    while (end < text.size() && !std::isspace(static_cast<unsigned char>(text[end]))) ++end;
    double value = 0.0;
    const char* first = text.data() + i;
    const char* last = text.data() + end;
    const auto parsed = std::from_chars(first, last, value);
    if (parsed.ec != std::errc() || parsed.ptr != last || !std::isfinite(value)) {
      throw format_error(path + ": number " + std::to_string(numbers.size() + 1) + ": expected a finite number, found " +
                         io::detail::quote(first, end - i));
    }
    numbers.push_back(value);
    if (numbers.size() > 16) break;
    i = end;
  }
  if (numbers.size() != 12 && numbers.size() != 16) {
    throw format_error(path + ": expected 12 (3x4) or 16 (4x4) numbers of a row-major transform, found " +
                       (numbers.size() > 16 ? std::string("more than 16") : std::to_string(numbers.size())) +
                       " (a pair-list line starts with two frame numbers: drop them)");
  }
  Transform T = Transform::Identity();
  for (int r = 0; r < static_cast<int>(numbers.size()) / 4; ++r)
    for (int c = 0; c < 4; ++c) T(r, c) = numbers[static_cast<std::size_t>(r * 4 + c)];
  if (numbers.size() == 16 && (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    throw format_error(path + ": bottom row: expected 0 0 0 1");
  }
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if (!is_rotation(R, 1e-3)) {
    throw format_error(path + ": the top-left 3x3 block is not a rotation (R^T R = I, det R = 1 to within 1e-3)");
  }
  T.topLeftCorner<3, 3>() = project_to_rotation(R);
  return T;
}

struct Rgb {
  unsigned char r, g, b;
};

// 5x7 bitmap font for the PNG's text (no font library is a dependency):
// one byte per row, bit 4 = leftmost column, in a cell 9 rows tall; glyphs
// with a descender are drawn 2 rows lower. Characters without a glyph are
// drawn as '?'.
struct Glyph {
  char c;
  unsigned char rows[7];
  bool descends = false;
};
inline const Glyph* glyph(char c) {
  static const Glyph kGlyphs[] = {
      {' ', {0, 0, 0, 0, 0, 0, 0}},
      {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}}, {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
      {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}}, {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
      {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}}, {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
      {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}}, {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
      {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}}, {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
      {'A', {0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}}, {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
      {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}}, {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
      {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}}, {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
      {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}}, {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
      {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}}, {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
      {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}}, {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
      {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}}, {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
      {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
      {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}}, {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
      {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}}, {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
      {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
      {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}}, {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
      {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}}, {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
      {'a', {0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F}}, {'b', {0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E}},
      {'c', {0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E}}, {'d', {0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F}},
      {'e', {0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E}}, {'f', {0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08}},
      {'g', {0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E}, true}, {'h', {0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11}},
      {'i', {0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E}}, {'j', {0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0C}},
      {'k', {0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12}}, {'l', {0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}},
      {'m', {0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11}}, {'n', {0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11}},
      {'o', {0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E}}, {'p', {0x1E, 0x11, 0x11, 0x11, 0x1E, 0x10, 0x10}, true},
      {'q', {0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x01}, true}, {'r', {0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10}},
      {'s', {0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E}}, {'t', {0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06}},
      {'u', {0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D}}, {'v', {0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04}},
      {'w', {0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A}}, {'x', {0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11}},
      {'y', {0x11, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E}, true}, {'z', {0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F}},
      {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C}}, {',', {0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08}},
      {':', {0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00}}, {';', {0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x04, 0x08}},
      {'-', {0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00}}, {'+', {0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00}},
      {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}}, {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
      {'[', {0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E}}, {']', {0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E}},
      {'/', {0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10}}, {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}},
      {'=', {0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00}}, {'<', {0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02}},
      {'>', {0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08}}, {'_', {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F}},
      {'!', {0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x04}}, {'?', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04}},
      {'#', {0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A}}, {'*', {0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00}},
      {'\'', {0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00}}, {'"', {0x0A, 0x0A, 0x00, 0x00, 0x00, 0x00, 0x00}},
      {'&', {0x0C, 0x12, 0x14, 0x08, 0x15, 0x12, 0x0D}}, {'|', {0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
      {'~', {0x00, 0x00, 0x08, 0x15, 0x02, 0x00, 0x00}}, {'^', {0x04, 0x0A, 0x11, 0x00, 0x00, 0x00, 0x00}},
  };
  const Glyph* unknown = nullptr;
  for (const Glyph& g : kGlyphs) {
    if (g.c == c) return &g;
    if (g.c == '?') unknown = &g;
  }
  return unknown;
}

/// Width in pixels of `text` drawn at `scale` (glyph 5 wide, advance 6).
inline float text_width(const std::string& text, int scale) { return static_cast<float>(6 * scale * text.size()); }

/// What the layout draws, in pixels (origin top-left, y down). Text is
/// anchored at its top-left corner; capitals are 7·scale tall, descenders
/// reach 9·scale.
class Painter {
 public:
  virtual ~Painter() = default;
  virtual void dots(const std::vector<Eigen::Vector2f>& centres, Rgb colour, float size, float opacity) = 0;
  virtual void line(const Eigen::Vector2f& a, const Eigen::Vector2f& b, Rgb colour, float width) = 0;
  virtual void rect(float x, float y, float w, float h, Rgb fill) = 0;
  virtual void outline(float x, float y, float w, float h, Rgb stroke) = 0;
  virtual void text(float x, float y, const std::string& s, int scale, Rgb colour) = 0;
};

/// RGB raster written through libpng.
class RasterPainter : public Painter {
 public:
  RasterPainter(int width, int height) : width_(width), height_(height), rgb_(static_cast<std::size_t>(width * height * 3), 255) {}

  void dots(const std::vector<Eigen::Vector2f>& centres, Rgb colour, float size, float opacity) override {
    const int n = std::max(1, static_cast<int>(std::lround(size)));
    for (const Eigen::Vector2f& c : centres) {
      const int x0 = static_cast<int>(std::floor(c.x() - 0.5f * static_cast<float>(n) + 0.5f));
      const int y0 = static_cast<int>(std::floor(c.y() - 0.5f * static_cast<float>(n) + 0.5f));
      for (int y = y0; y < y0 + n; ++y)
        for (int x = x0; x < x0 + n; ++x) blend(x, y, colour, opacity);
    }
  }
  void line(const Eigen::Vector2f& a, const Eigen::Vector2f& b, Rgb colour, float width) override {
    const float length = (b - a).norm();
    const int steps = std::max(1, static_cast<int>(std::ceil(length * 2.0f)));
    const int n = std::max(1, static_cast<int>(std::lround(width)));
    for (int s = 0; s <= steps; ++s) {
      const Eigen::Vector2f p = a + (b - a) * (static_cast<float>(s) / static_cast<float>(steps));
      const int x0 = static_cast<int>(std::floor(p.x() - 0.5f * static_cast<float>(n) + 0.5f));
      const int y0 = static_cast<int>(std::floor(p.y() - 0.5f * static_cast<float>(n) + 0.5f));
      for (int y = y0; y < y0 + n; ++y)
        for (int x = x0; x < x0 + n; ++x) blend(x, y, colour, 1.0f);
    }
  }
  void rect(float x, float y, float w, float h, Rgb fill) override {
    for (int py = static_cast<int>(std::lround(y)); py < static_cast<int>(std::lround(y + h)); ++py)
      for (int px = static_cast<int>(std::lround(x)); px < static_cast<int>(std::lround(x + w)); ++px)
        blend(px, py, fill, 1.0f);
  }
  void outline(float x, float y, float w, float h, Rgb stroke) override {
    rect(x, y, w, 1, stroke);
    rect(x, y + h - 1, w, 1, stroke);
    rect(x, y, 1, h, stroke);
    rect(x + w - 1, y, 1, h, stroke);
  }
  void text(float x, float y, const std::string& s, int scale, Rgb colour) override {
    const int x0 = static_cast<int>(std::lround(x)), y0 = static_cast<int>(std::lround(y));
    for (std::size_t k = 0; k < s.size(); ++k) {
      const Glyph* g = glyph(s[k]);
      const int gx = x0 + static_cast<int>(k) * 6 * scale;
      const int gy = y0 + (g->descends ? 2 * scale : 0);
      for (int row = 0; row < 7; ++row)
        for (int col = 0; col < 5; ++col) {
          if (!(g->rows[row] & (0x10 >> col))) continue;
          for (int dy = 0; dy < scale; ++dy)
            for (int dx = 0; dx < scale; ++dx) blend(gx + col * scale + dx, gy + row * scale + dy, colour, 1.0f);
        }
    }
  }

  /// The picture as an 8-bit RGB PNG file's bytes.
  std::string png() const {
    std::vector<png_const_bytep> rows(static_cast<std::size_t>(height_));
    for (int y = 0; y < height_; ++y) rows[static_cast<std::size_t>(y)] = &rgb_[static_cast<std::size_t>(y * width_ * 3)];
    char message[256] = "unknown libpng error";
    std::string bytes;
    if (!encode(bytes, rows.data(), message)) throw io_error(std::string("encoding the PNG failed: ") + message);
    return bytes;
  }

 private:
  void blend(int x, int y, Rgb c, float alpha) {
    if (x < 0 || y < 0 || x >= width_ || y >= height_) return;
    unsigned char* p = &rgb_[static_cast<std::size_t>((y * width_ + x) * 3)];
    const unsigned char channels[3] = {c.r, c.g, c.b};
    for (int k = 0; k < 3; ++k) {
      p[k] = static_cast<unsigned char>(std::lround(alpha * channels[k] + (1.0f - alpha) * static_cast<float>(p[k])));
    }
  }

  // libpng reports errors by longjmp to the setjmp below; this function
  // holds no object with a destructor, so the jump skips nothing.
  static void on_png_error(png_structp png, png_const_charp text) {
    char* message = static_cast<char*>(png_get_error_ptr(png));
    std::snprintf(message, 256, "%s", text);
    png_longjmp(png, 1);
  }
  static void append_png_bytes(png_structp png, png_bytep data, png_size_t size) {
    static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), size);
  }
  bool encode(std::string& bytes, png_const_bytep* rows, char* message) const {
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, message, on_png_error, nullptr);
    if (!png) return false;
    png_infop info = png_create_info_struct(png);
    if (!info) {
      png_destroy_write_struct(&png, nullptr);
      return false;
    }
    if (setjmp(png_jmpbuf(png))) {
      png_destroy_write_struct(&png, &info);
      return false;
    }
    png_set_write_fn(png, &bytes, append_png_bytes, nullptr);
    png_set_IHDR(png, info, static_cast<png_uint_32>(width_), static_cast<png_uint_32>(height_), 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    png_write_image(png, const_cast<png_bytepp>(rows));  // libpng only reads the rows
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return true;
  }

  int width_, height_;
  std::vector<unsigned char> rgb_;
};

/// SVG as text. Dots become round-capped zero-length strokes in one path
/// per call, which keeps a 100k-point cloud to a few MB.
class SvgPainter : public Painter {
 public:
  SvgPainter(int width, int height) {
    out_ = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" +
           std::to_string(width) + "\" height=\"" + std::to_string(height) + "\" viewBox=\"0 0 " + std::to_string(width) +
           " " + std::to_string(height) + "\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  }
  void dots(const std::vector<Eigen::Vector2f>& centres, Rgb colour, float size, float opacity) override {
    if (centres.empty()) return;
    out_ += "<path fill=\"none\" stroke=\"" + hex(colour) + "\" stroke-opacity=\"" + number(opacity) +
            "\" stroke-width=\"" + number(size) + "\" stroke-linecap=\"round\" d=\"";
    for (const Eigen::Vector2f& c : centres) out_ += "M" + number(c.x()) + " " + number(c.y()) + "h0";
    out_ += "\"/>\n";
  }
  void line(const Eigen::Vector2f& a, const Eigen::Vector2f& b, Rgb colour, float width) override {
    out_ += "<line x1=\"" + number(a.x()) + "\" y1=\"" + number(a.y()) + "\" x2=\"" + number(b.x()) + "\" y2=\"" +
            number(b.y()) + "\" stroke=\"" + hex(colour) + "\" stroke-width=\"" + number(width) + "\"/>\n";
  }
  void rect(float x, float y, float w, float h, Rgb fill) override {
    out_ += "<rect x=\"" + number(x) + "\" y=\"" + number(y) + "\" width=\"" + number(w) + "\" height=\"" + number(h) +
            "\" fill=\"" + hex(fill) + "\"/>\n";
  }
  void outline(float x, float y, float w, float h, Rgb stroke) override {
    out_ += "<rect x=\"" + number(x + 0.5f) + "\" y=\"" + number(y + 0.5f) + "\" width=\"" + number(w - 1) +
            "\" height=\"" + number(h - 1) + "\" fill=\"none\" stroke=\"" + hex(stroke) + "\"/>\n";
  }
  void text(float x, float y, const std::string& s, int scale, Rgb colour) override {
    // Monospace at 10·scale px: 0.6 em advance matches the raster's 6·scale.
    out_ += "<text x=\"" + number(x) + "\" y=\"" + number(y + 7.0f * static_cast<float>(scale)) +
            "\" font-family=\"DejaVu Sans Mono, monospace\" font-size=\"" + std::to_string(10 * scale) + "\" fill=\"" +
            hex(colour) + "\">" + escape(s) + "</text>\n";
  }
  std::string document() const { return out_ + "</svg>\n"; }

 private:
  static std::string hex(Rgb c) {
    char buf[8];
    std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
    return buf;
  }
  static std::string number(float v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f", static_cast<double>(v));
    return buf;
  }
  static std::string escape(const std::string& s) {
    std::string e;
    for (char c : s) {
      if (c == '&') e += "&amp;";
      else if (c == '<') e += "&lt;";
      else if (c == '>') e += "&gt;";
      else if (c == '"') e += "&quot;";
      else if (static_cast<unsigned char>(c) < 0x20) e += ' ';
      else e += c;
    }
    return e;
  }
  std::string out_;
};

/// Everything the picture shows, in the target frame.
struct ViewScene {
  Points3f target;                 ///< raw target cloud
  Points3f source_identity;        ///< raw source, placed by identity
  Points3f source_warped;          ///< raw source, warped by the estimate
  std::vector<std::string> title;  ///< one entry per line
  // Correspondences: source superpoint (identity and warped) and its
  // nearest target point after the warp; `correct` is empty without GT.
  Points3f match_source_identity, match_source_warped, match_target;
  std::vector<bool> correct;
  std::string correspondence_note;  ///< legend text for the correspondences
};

inline const Rgb kTargetColour{31, 119, 180};   // blue
inline const Rgb kSourceColour{235, 140, 0};    // orange
inline const Rgb kCorrectColour{0, 160, 60};    // green
inline const Rgb kWrongColour{215, 25, 28};     // red
inline const Rgb kNeutralColour{110, 110, 110}; // grey: correctness unknown
inline const Rgb kInk{20, 20, 20};

inline float nice_length(float at_most) {
  float best = 1.0f;
  for (float v : {1.0f, 2.0f, 5.0f, 10.0f, 20.0f, 25.0f, 50.0f, 100.0f, 200.0f, 500.0f}) {
    if (v <= at_most) best = v;
  }
  return best;
}

/// Lays the scene out on a painter of size width x height: title band, two
/// bird's-eye panels (x forward = up, y left = left, target frame), legend.
inline void draw_view(Painter& painter, const ViewScene& scene, int width, int height) {
  const int title_scale = 2, text_scale = 2;
  const float line_height = 11.0f * static_cast<float>(text_scale);
  const float title_band = 12.0f + line_height * static_cast<float>(scene.title.size());
  const float legend_band = 2.0f * line_height + 16.0f;
  const float margin = 10.0f;
  const float panel_w = (static_cast<float>(width) - 3.0f * margin) / 2.0f;
  const float panel_h = static_cast<float>(height) - title_band - legend_band - margin;
  const float panel_y = title_band;
  const float panel_x[2] = {margin, 2.0f * margin + panel_w};

  for (std::size_t l = 0; l < scene.title.size(); ++l) {
    painter.text(margin, 6.0f + line_height * static_cast<float>(l), scene.title[l], title_scale, kInk);
  }

  // Extent: the 97th percentile of the target's horizontal range, so that a
  // few far returns do not shrink the scene; rounded up to 10 m.
  std::vector<float> range(static_cast<std::size_t>(scene.target.cols()));
  for (Eigen::Index i = 0; i < scene.target.cols(); ++i) range[static_cast<std::size_t>(i)] = scene.target.col(i).head<2>().norm();
  float half_extent = 40.0f;
  if (!range.empty()) {
    const auto at = range.begin() + static_cast<std::ptrdiff_t>(0.97 * static_cast<double>(range.size() - 1));
    std::nth_element(range.begin(), at, range.end());
    half_extent = std::clamp(std::ceil(*at / 10.0f) * 10.0f, 10.0f, 200.0f);
  }
  const float px_per_m = std::min(panel_w, panel_h) / (2.0f * half_extent);

  for (int panel = 0; panel < 2; ++panel) {
    const float x0 = panel_x[panel], y0 = panel_y;
    const Eigen::Vector2f centre(x0 + panel_w / 2.0f, y0 + panel_h / 2.0f);
    const auto to_pixel = [&](const auto& p) {
      return Eigen::Vector2f(centre.x() - static_cast<float>(p(1)) * px_per_m, centre.y() - static_cast<float>(p(0)) * px_per_m);
    };
    const auto inside = [&](const Eigen::Vector2f& q) {
      return q.x() >= x0 + 1 && q.x() < x0 + panel_w - 1 && q.y() >= y0 + 1 && q.y() < y0 + panel_h - 1;
    };
    // One dot per occupied pixel: equal weight for dense and sparse areas,
    // and an SVG of bounded size.
    const auto project = [&](const Points3f& cloud) {
      std::vector<Eigen::Vector2f> out;
      std::set<long long> seen;
      for (Eigen::Index i = 0; i < cloud.cols(); ++i) {
        const Eigen::Vector2f q = to_pixel(cloud.col(i));
        if (!inside(q)) continue;
        const long long key = static_cast<long long>(std::floor(q.y())) * 100000 + static_cast<long long>(std::floor(q.x()));
        if (seen.insert(key).second) out.push_back(q);
      }
      return out;
    };
    painter.dots(project(scene.target), kTargetColour, 2.0f, 0.6f);
    painter.dots(project(panel == 0 ? scene.source_identity : scene.source_warped), kSourceColour, 2.0f, 0.6f);

    const bool coloured = !scene.correct.empty();
    std::vector<Eigen::Vector2f> marks[3];  // correct, wrong, unknown
    for (Eigen::Index m = 0; m < scene.match_target.cols(); ++m) {
      const int kind = coloured ? (scene.correct[static_cast<std::size_t>(m)] ? 0 : 1) : 2;
      const Rgb colour = kind == 0 ? kCorrectColour : kind == 1 ? kWrongColour : kNeutralColour;
      const Eigen::Vector2f a = to_pixel(panel == 0 ? scene.match_source_identity.col(m) : scene.match_source_warped.col(m));
      const Eigen::Vector2f b = to_pixel(scene.match_target.col(m));
      if (!inside(a) || !inside(b)) continue;
      // Left: the segment from the source point to its match shows the motion
      // to recover; right: after the warp the segment is short, so the mark
      // sits on the warped point.
      if (panel == 0) painter.line(a, b, colour, 1.0f);
      else painter.line(a, b, colour, 2.0f);
      marks[kind].push_back(a);
    }
    for (int kind = 0; kind < 3; ++kind) {
      painter.dots(marks[kind], kind == 0 ? kCorrectColour : kind == 1 ? kWrongColour : kNeutralColour, panel == 0 ? 3.0f : 5.0f, 1.0f);
    }

    // Target sensor origin.
    const Eigen::Vector2f o = to_pixel(Eigen::Vector3f::Zero());
    painter.line(o - Eigen::Vector2f(6, 0), o + Eigen::Vector2f(6, 0), kInk, 2.0f);
    painter.line(o - Eigen::Vector2f(0, 6), o + Eigen::Vector2f(0, 6), kInk, 2.0f);

    // Caption on a white box so that points do not hide it.
    const std::string caption = panel == 0 ? "before: source in the target frame by identity"
                                           : "after: source warped by T_target_source";
    painter.rect(x0 + 6, y0 + 6, text_width(caption, text_scale) + 8, 9.0f * text_scale + 8, Rgb{255, 255, 255});
    painter.text(x0 + 10, y0 + 10, caption, text_scale, kInk);

    // Scale bar, bottom left.
    const float bar_m = nice_length(0.25f * panel_w / px_per_m);
    const float bar_px = bar_m * px_per_m;
    const float bx = x0 + 14, by = y0 + panel_h - 18;
    char label[32];
    std::snprintf(label, sizeof label, "%g m", static_cast<double>(bar_m));
    painter.rect(bx - 6, by - 7.0f * text_scale - 12, std::max(bar_px, text_width(label, text_scale)) + 12, 7.0f * text_scale + 22,
                 Rgb{255, 255, 255});
    painter.rect(bx, by, bar_px, 3, kInk);
    painter.rect(bx, by - 5, 2, 11, kInk);
    painter.rect(bx + bar_px - 2, by - 5, 2, 11, kInk);
    painter.text(bx, by - 7.0f * text_scale - 6, label, text_scale, kInk);
    painter.outline(x0, y0, panel_w, panel_h, Rgb{150, 150, 150});
  }

  // Legend: two lines under the panels.
  float lx = margin;
  const float ly = panel_y + panel_h + 10;
  const auto item = [&](Rgb colour, const std::string& label, float y) {
    painter.rect(lx, y + 1, 12, 12, colour);
    painter.text(lx + 18, y, label, text_scale, kInk);
    lx += 18 + text_width(label, text_scale) + 24;
  };
  item(kTargetColour, "target (" + std::to_string(scene.target.cols()) + " points)", ly);
  item(kSourceColour, "source (" + std::to_string(scene.source_identity.cols()) + " points)", ly);
  painter.text(lx, ly, "bird's-eye, target frame: x forward = up, y left = left, + = target sensor", text_scale, kInk);
  lx = margin;
  if (!scene.correct.empty()) {
    const auto good = static_cast<std::size_t>(std::count(scene.correct.begin(), scene.correct.end(), true));
    item(kCorrectColour, "correct " + std::to_string(good), ly + line_height);
    item(kWrongColour, "wrong " + std::to_string(scene.correct.size() - good), ly + line_height);
  } else if (scene.match_target.cols() > 0) {
    item(kNeutralColour, "correspondences", ly + line_height);
  }
  painter.text(lx, ly + line_height, scene.correspondence_note, text_scale, kInk);
}

}  // namespace view_detail

/// `eadreg view`: see the file comment. Returns 0 once the picture is written.
inline int cmd_view(const std::vector<std::string>& argv) {
  using namespace view_detail;
  std::set<std::string> valued = pipeline_valued_options();
  valued.insert({"T", "gt", "out", "correspondences", "correct-within"});
  const Args args(argv, valued, pipeline_flags());
  if (args.positional().size() != 2) {
    throw usage_error("view needs exactly two scans, SRC and TGT; " + args.describe_positional());
  }
  const std::string out = args.require("out");
  const std::string extension = io::detail::lower_extension(out);
  if (extension != ".png" && extension != ".svg") {
    throw usage_error("--out: expected a file name ending in .png or .svg, found '" + out + "'");
  }
  const auto correspondence_count = static_cast<Eigen::Index>(args.integer("correspondences", 300, 0, 100000));
  const double correct_within_m = args.real("correct-within", 1.0, 1e-3, 1000.0);
  const PipelineOptions options = pipeline_options(args);  // validated even with --T
  OutputFile out_file(out);  // before the work, so that a bad path fails at once
  std::optional<ModelPipeline> pipeline;
  if (!args.has("T")) {
    pipeline.emplace(load_model(resolve_model_path(args)), options);
    check_pipeline_options(*pipeline);
  }
  else if (args.has("weights")) std::fprintf(stderr, "eadreg view: --weights is not used with --T\n");

  const std::string source_path = args.positional()[0], target_path = args.positional()[1];
  const io::Scan source = read_scan(source_path, args);
  const io::Scan target = read_scan(target_path, args);
  if (source.xyz.cols() == 0 || target.xyz.cols() == 0) {
    throw invalid_argument("view: " + (source.xyz.cols() == 0 ? source_path : target_path) + " holds no points");
  }
  std::optional<Transform> T_ground_truth;
  if (args.has("gt")) T_ground_truth = read_transform_file(args.get("gt", ""));

  const auto file_name = [](const std::string& path) { return path.substr(path.find_last_of('/') + 1); };
  ViewScene scene;
  std::string estimate_line;
  Transform T_target_source = Transform::Identity();
  if (args.has("T")) {
    T_target_source = read_transform_file(args.get("T", ""));
    estimate_line = "T_target_source from " + file_name(args.get("T", ""));
  } else {
    const RegistrationResult r = pipeline->register_pair(source.xyz, target.xyz);
    T_target_source = r.T_target_source;
    char buf[160];
    std::snprintf(buf, sizeof buf, "registered: status %s, %.0f ms, confidence %.2f, inlier ratio %.2f", to_string(r.status),
                  r.total_ms, r.coarse_confidence, r.inlier_ratio);
    estimate_line = buf;
  }
  if (T_ground_truth) {
    const PairMetrics m = evaluate_pair(T_target_source, *T_ground_truth);
    char buf[128];
    std::snprintf(buf, sizeof buf, " | RTE %.3f m, RRE %.3f deg (%s)", m.rte_m, m.rre_deg, m.success ? "success" : "failure");
    estimate_line += buf;
  } else {
    estimate_line += " | no --gt: RTE/RRE unknown";
  }
  scene.title = {"eadreg view  source " + file_name(source_path) + "  ->  target " + file_name(target_path), estimate_line};
  scene.target = target.xyz;
  scene.source_identity = source.xyz;
  scene.source_warped = transform_points(T_target_source, source.xyz);

  // Correspondences from the finest superpoint level (the points the
  // pipeline's last stage matches); WFPS order spreads the first picks, so a
  // prefix is an even subsample.
  if (correspondence_count > 0) {
    // The registering pipeline's own sampler and detector (its levels come
    // from the model or --levels); with --T, the defaults.
    const Preprocessor sampler = pipeline ? pipeline->sampler() : Preprocessor{};
    SuperpointDetector<UniformWeights> detector = pipeline ? pipeline->detector() : SuperpointDetector<UniformWeights>{};
    detector.sizes = {*std::max_element(detector.sizes.begin(), detector.sizes.end())};
    const PreprocessResult dense = sampler(source.xyz, options.seed);  // the pipeline's subset seed
    if (dense.voxels < static_cast<Eigen::Index>(options.input.min_points) ||
        static_cast<Eigen::Index>(detector.sizes[0]) > dense.points.cols()) {
      scene.correspondence_note = "no correspondences: the source has only " + std::to_string(dense.voxels) +
                                  " distinct points after the voxel grid";
    } else {
      const Points3f superpoints = detector(spatially_ordered_tree(dense.points)->points())[0].points;
      const Eigen::Index n = std::min(correspondence_count, superpoints.cols());
      const Points3f chosen = superpoints.leftCols(n);
      scene.match_source_identity = chosen;
      scene.match_source_warped = transform_points(T_target_source, chosen);
      scene.match_target.resize(3, n);
      const KdTree3f target_tree(target.xyz);
      for (Eigen::Index i = 0; i < n; ++i) {
        scene.match_target.col(i) = target.xyz.col(target_tree.nearest(scene.match_source_warped.col(i)).first);
      }
      char buf[200];
      if (T_ground_truth) {
        const Points3f truth = transform_points(*T_ground_truth, chosen);
        for (Eigen::Index i = 0; i < n; ++i) {
          scene.correct.push_back((scene.match_target.col(i) - truth.col(i)).norm() < correct_within_m);
        }
        std::snprintf(buf, sizeof buf,
                      "of %lld superpoints; correct: the nearest target point after the warp is within %g m of the GT position",
                      static_cast<long long>(n), correct_within_m);
      } else {
        std::snprintf(buf, sizeof buf,
                      "%lld superpoints to their nearest target point after the warp; not coloured: no --gt given",
                      static_cast<long long>(n));
      }
      scene.correspondence_note = buf;
    }
  } else {
    scene.correspondence_note = "correspondences off (--correspondences 0)";
  }

  constexpr int kWidth = 1600, kHeight = 880;
  if (extension == ".png") {
    RasterPainter painter(kWidth, kHeight);
    draw_view(painter, scene, kWidth, kHeight);
    out_file.write_and_close(painter.png());
  } else {
    SvgPainter painter(kWidth, kHeight);
    draw_view(painter, scene, kWidth, kHeight);
    out_file.write_and_close(painter.document());
  }
  std::printf("view: wrote %s (%d x %d)\n", out.c_str(), kWidth, kHeight);
  finish_stdout();
  return 0;
}

}  // namespace eadreg::cli

// The `eadreg` Python module: the public one-call API (eadreg::align, Model,
// RegistrationResult, PipelineOptions), the frontend API (Frame,
// register_frames, Odometry), the point cloud readers and the metrics, for
// N x 3 numpy arrays and Open3D clouds. API, errors and threads: docs/python.md.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include <eadreg/core/metrics.hpp>
#include <eadreg/eadreg.hpp>
#include <eadreg/embedded_model.hpp>
#include <eadreg/io/kitti_correction.hpp>
#include <eadreg/io/kitti_dataset.hpp>
#include <eadreg/io/point_cloud_file.hpp>
#include <eadreg/odometry/odometry.hpp>

namespace py = pybind11;

namespace {

// ---------------------------------------------------------------- exceptions
// Python classes for eadreg's exceptions. They also derive from the builtin a
// Python user would catch (ValueError, OSError), so plain `except ValueError`
// works. Created once and never freed: they live as long as the interpreter.
struct ErrorTypes {
  PyObject* error = nullptr;             // eadreg::error
  PyObject* invalid_argument = nullptr;  // eadreg::invalid_argument: also ValueError
  PyObject* file_error = nullptr;        // eadreg::io_error: also OSError
  PyObject* format_error = nullptr;      // eadreg::format_error: also ValueError
};
ErrorTypes error_types;

PyObject* new_error_type(py::module_& m, const char* name, const char* doc, py::tuple bases) {
  const std::string qualified = std::string("eadreg.") + name;
  PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr);
  if (type == nullptr) throw py::error_already_set();
  m.add_object(name, py::handle(type));  // add_object takes its own reference; ours is kept forever
  return type;
}

void register_errors(py::module_& m) {
  error_types.error = new_error_type(m, "Error", "Base of every exception eadreg raises (eadreg::error).",
                                     py::make_tuple(py::handle(PyExc_Exception)));
  const py::handle base(error_types.error);
  error_types.invalid_argument =
      new_error_type(m, "InvalidArgument", "A violated precondition (eadreg::invalid_argument); a ValueError.",
                     py::make_tuple(base, py::handle(PyExc_ValueError)));
  error_types.file_error = new_error_type(m, "FileError", "A file could not be opened, read or written (eadreg::io_error); an OSError.",
                                          py::make_tuple(base, py::handle(PyExc_OSError)));
  error_types.format_error =
      new_error_type(m, "FormatError", "A file was read but is malformed (eadreg::format_error); a ValueError.",
                     py::make_tuple(base, py::handle(PyExc_ValueError)));
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const eadreg::format_error& e) {
      PyErr_SetString(error_types.format_error, e.what());
    } catch (const eadreg::io_error& e) {
      PyErr_SetString(error_types.file_error, e.what());
    } catch (const eadreg::invalid_argument& e) {
      PyErr_SetString(error_types.invalid_argument, e.what());
    } catch (const eadreg::error& e) {
      PyErr_SetString(error_types.error, e.what());
    }
  });
}

[[noreturn]] void value_error(const std::string& message) { throw eadreg::invalid_argument(message); }

std::string type_name(py::handle value) { return py::str(py::type::handle_of(value).attr("__name__")); }

// ---------------------------------------------------------------- clouds
// An N x 3 numpy array seen in place: (i, j) lies at i * strides[0] +
// j * strides[1] bytes, i.e. a column-major Eigen map with inner stride
// strides[0] and outer stride strides[1] (in elements).
template <class Scalar>
using CloudMap = Eigen::Map<const Eigen::Matrix<Scalar, Eigen::Dynamic, 3>, Eigen::Unaligned,
                            Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>>;

/// A validated cloud argument: the array (kept alive while the map is used)
/// and whether it holds float32 or float64.
struct CloudArg {
  py::array array;
  bool is_float32 = false;

  template <class Scalar>
  CloudMap<Scalar> map() const {
    const auto item = static_cast<py::ssize_t>(sizeof(Scalar));
    return CloudMap<Scalar>(static_cast<const Scalar*>(array.data()), array.shape(0), 3,
                            Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>(array.strides(1) / item, array.strides(0) / item));
  }
};

/// An open3d.geometry.PointCloud, told by its type's module, so that open3d
/// is never imported here: only a caller who has one has imported it.
bool is_open3d_cloud(py::handle value) {
  const py::handle type = py::type::handle_of(value);
  const std::string module = py::str(type.attr("__module__"));
  return module.rfind("open3d", 0) == 0 && std::string(py::str(type.attr("__name__"))) == "PointCloud" &&
         py::hasattr(value, "points");
}

CloudArg cloud_arg(py::handle value, const char* what) {
  py::object points = py::reinterpret_borrow<py::object>(value);
  // Its points (a Vector3dVector, float64) are seen through the buffer protocol, without a copy.
  if (is_open3d_cloud(value)) points = py::module_::import("numpy").attr("asarray")(value.attr("points"));
  if (!py::isinstance<py::array>(points)) {
    throw py::type_error(std::string(what) + ": expected an N x 3 numpy array or an open3d.geometry.PointCloud, found " +
                         type_name(value));
  }
  auto array = py::reinterpret_borrow<py::array>(points);
  // equal, not is: an unpickled array's float32 dtype is another object than numpy's own.
  const bool is_float32 = array.dtype().equal(py::dtype::of<float>());
  if (!is_float32 && !array.dtype().equal(py::dtype::of<double>())) {
    throw py::type_error(std::string(what) + ": expected float32 or float64 values, found " +
                         std::string(py::str(array.dtype())) + " (convert with .astype(numpy.float64))");
  }
  if (array.ndim() != 2 || array.shape(1) != 3) {
    std::string shape;
    for (py::ssize_t d = 0; d < array.ndim(); ++d) shape += (d ? " x " : "") + std::to_string(array.shape(d));
    value_error(std::string(what) + ": expected an N x 3 array (one point per row), found shape " +
                (array.ndim() == 0 ? std::string("()") : shape));
  }
  if (array.shape(0) == 0) value_error(std::string(what) + ": the cloud is empty (0 points)");
  // Views with negative or non-element strides cannot be mapped: copied once.
  const auto item = array.itemsize();
  const bool mappable = array.strides(0) > 0 && array.strides(1) > 0 && array.strides(0) % item == 0 &&
                        array.strides(1) % item == 0;
  if (!mappable) {
    array = is_float32 ? py::array(py::array_t<float, py::array::c_style>::ensure(array))
                       : py::array(py::array_t<double, py::array::c_style>::ensure(array));
    if (!array) throw py::error_already_set();
  }
  return {std::move(array), is_float32};
}

// ---------------------------------------------------------------- options
// numpy bools and arrays: refused where a number is expected, as a Python bool
// is, and an array whatever its size (no silent reading of its first value).
bool is_bool_or_array(py::handle value) {
  return PyBool_Check(value.ptr()) || py::isinstance<py::array>(value) ||
         py::isinstance(value, py::module_::import("numpy").attr("bool_"));
}

long long integer_option(const std::string& name, py::handle value, long long lo, long long hi) {
  if (is_bool_or_array(value) || !PyIndex_Check(value.ptr())) {
    throw py::type_error(name + ": expected an integer, found " + type_name(value));
  }
  const py::object index = py::reinterpret_steal<py::object>(PyNumber_Index(value.ptr()));
  if (!index) throw py::error_already_set();
  int overflow = 0;
  const long long v = PyLong_AsLongLongAndOverflow(index.ptr(), &overflow);
  if (overflow != 0 || v < lo || v > hi) {
    value_error(name + ": expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], found " +
                std::string(py::str(value)));
  }
  return v;
}

bool is_number(py::handle value) {
  return !is_bool_or_array(value) && (PyFloat_Check(value.ptr()) || PyIndex_Check(value.ptr()) ||
                                      py::isinstance(value, py::module_::import("numpy").attr("floating")));
}

double real_option(const std::string& name, py::handle value, double lo, double hi) {
  if (!is_number(value)) {
    throw py::type_error(name + ": expected a number, found " + type_name(value));
  }
  double v = PyFloat_AsDouble(value.ptr());
  if (v == -1.0 && PyErr_Occurred()) {  // an int beyond double range: OverflowError
    PyErr_Clear();
    v = std::numeric_limits<double>::quiet_NaN();
  }
  if (!(v >= lo && v <= hi)) {  // also rejects NaN
    value_error(name + ": expected a number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], found " +
                std::string(py::str(value)));
  }
  return v;
}

bool bool_option(const std::string& name, py::handle value) {
  if (PyBool_Check(value.ptr())) return value.ptr() == Py_True;
  if (py::isinstance(value, py::module_::import("numpy").attr("bool_"))) return py::cast<bool>(value);
  throw py::type_error(name + ": expected True or False, found " + type_name(value));
}

/// A string option that must be one of `choices`.
std::string choice_option(const std::string& name, py::handle value, const std::vector<std::string>& choices) {
  std::string expected;  // 'a', 'b' or 'c'
  for (std::size_t i = 0; i < choices.size(); ++i) {
    expected += (i == 0 ? "'" : i + 1 == choices.size() ? " or '" : ", '") + choices[i] + "'";
  }
  if (!PyUnicode_Check(value.ptr())) throw py::type_error(name + ": expected " + expected + ", found " + type_name(value));
  const std::string choice = py::str(value);
  for (const std::string& c : choices) {
    if (choice == c) return choice;
  }
  value_error(name + ": expected " + expected + ", found '" + choice + "'");
}

/// read_points' non_finite, named as the C++ enum.
eadreg::io::NonFinite non_finite_policy(py::handle value) {
  const std::string policy = choice_option("non_finite", value, {"reject", "drop", "drop_where_allowed"});
  if (policy == "drop") return eadreg::io::NonFinite::drop;
  return policy == "reject" ? eadreg::io::NonFinite::reject : eadreg::io::NonFinite::drop_where_allowed;
}

/// The items of a list-valued option, from any ordered iterable (list, tuple,
/// 1-D array, range, generator). Owned: an iterator's items (numpy scalars,
/// ints outside CPython's small-int cache) are new objects that die with the
/// iterator's next step.
std::vector<py::object> sequence_option(const std::string& name, py::handle value) {
  if (py::isinstance<py::array>(value) && py::reinterpret_borrow<py::array>(value).ndim() != 1) {
    value_error(name + ": expected a 1-D array, found " + std::to_string(py::reinterpret_borrow<py::array>(value).ndim()) +
                "-D");
  }
  PyObject* p = value.ptr();
  const bool text = PyUnicode_Check(p) || PyBytes_Check(p) || PyByteArray_Check(p);
  const bool unordered = PyAnySet_Check(p) || PyDict_Check(p);
  if (text || unordered || !py::isinstance<py::iterable>(value)) {
    throw py::type_error(name + ": expected a list of numbers (or a tuple, 1-D array, range, generator), found " +
                         type_name(value));
  }
  std::vector<py::object> items;
  for (py::handle item : py::iter(value)) items.push_back(py::reinterpret_borrow<py::object>(item));
  return items;
}

/// One keyword of align(): an option of the table (pipeline/option_table.hpp)
/// under its derived keyword (coarse.k: coarse_k) or a Python alias.
struct OptionKeyword {
  const eadreg::OptionSpec* spec = nullptr;
  bool inverted = false;  ///< a boolean alias meaning the negation (only_coarse)
};

const std::map<std::string, OptionKeyword>& option_keywords() {
  static const std::map<std::string, OptionKeyword> keywords = [] {
    std::map<std::string, OptionKeyword> k;
    for (const eadreg::OptionSpec& spec : eadreg::pipeline_option_table()) {
      k[spec.keyword()] = {&spec, false};
      for (const eadreg::OptionAlias& a : spec.python_aliases) k[a.name] = {&spec, a.inverted};
    }
    return k;
  }();
  return keywords;
}

/// A list option's items: a sequence (or, for real lists, one number).
eadreg::OptionValue list_value(const std::string& name, py::handle value, const eadreg::OptionSpec& s) {
  const bool integers = s.type == eadreg::OptionType::integer_list;
  std::vector<long long> ints;
  std::vector<double> reals;
  const auto add = [&](py::handle item) {
    if (integers) ints.push_back(integer_option(name, item, s.int_min, s.int_max));
    else reals.push_back(real_option(name, item, s.real_min, s.real_max));
  };
  if (!integers && is_number(value)) {
    add(value);
  } else {
    for (const py::object& item : sequence_option(name, value)) add(item);
  }
  const std::size_t n = integers ? ints.size() : reals.size();
  if (n < s.min_items) {
    value_error(name + ": expected at least " + std::to_string(s.min_items) + " values, found " + std::to_string(n));
  }
  return integers ? eadreg::OptionValue(std::move(ints)) : eadreg::OptionValue(std::move(reals));
}

/// `value` read as the option's type and checked against its range; errors name `name`, the keyword given.
eadreg::OptionValue keyword_value(const std::string& name, py::handle value, const OptionKeyword& k) {
  const eadreg::OptionSpec& s = *k.spec;
  switch (s.type) {
    case eadreg::OptionType::integer: return integer_option(name, value, s.int_min, s.int_max);
    case eadreg::OptionType::real: return real_option(name, value, s.real_min, s.real_max);
    case eadreg::OptionType::boolean: return bool_option(name, value) != k.inverted;
    case eadreg::OptionType::choice: return choice_option(name, value, s.choices);
    case eadreg::OptionType::integer_list:
    case eadreg::OptionType::real_list: return list_value(name, value, s);
    case eadreg::OptionType::optional_real:
      if (value.is_none()) return std::monostate{};
      return real_option(name, value, s.real_min, s.real_max);
    case eadreg::OptionType::auto_or_real:
      if (!py::isinstance<py::str>(value)) return real_option(name, value, s.real_min, s.real_max);
      if (py::cast<std::string>(value) != "auto") value_error(name + ": expected 'auto' or a number, found '" + py::cast<std::string>(value) + "'");
      return std::string("auto");
  }
  value_error(name + ": unknown option type");
}

/// An option's value as Python sees it; `inverted`: a boolean alias's negation.
py::object python_value(const eadreg::OptionValue& v, bool inverted) {
  if (const auto* b = std::get_if<bool>(&v)) return py::cast(*b != inverted);
  return std::visit([](const auto& x) -> py::object {
    if constexpr (std::is_same_v<std::decay_t<decltype(x)>, std::monostate>) {
      return py::none();
    } else {
      return py::cast(x);
    }
  }, v);
}

std::string option_names() {
  std::string names;
  for (const auto& [name, k] : option_keywords()) names += (names.empty() ? "" : ", ") + name;
  return names;
}

eadreg::PipelineOptions preset_options(const std::string& preset) {
  if (preset == "kitti") return eadreg::presets::kitti();
  if (preset == "paper") return eadreg::presets::paper();
  if (preset == "odometry") return eadreg::presets::odometry();
  value_error("preset: expected 'kitti' (the default), 'paper' or 'odometry', found '" + preset + "'");
}

/// The preset with `options` applied; `function` names the caller in errors.
eadreg::PipelineOptions pipeline_options(const char* function, const std::string& preset, py::handle threads,
                                         const py::kwargs& options) {
  eadreg::PipelineOptions o = preset_options(preset);
  const OptionKeyword& threads_keyword = option_keywords().at("threads");
  threads_keyword.spec->set(o, keyword_value("threads", threads, threads_keyword));
  std::map<const eadreg::OptionSpec*, std::string> given;  // option -> the keyword that set it
  for (const auto& [key, value] : options) {
    const std::string name = py::str(key);
    const auto found = option_keywords().find(name);
    if (found == option_keywords().end()) {
      throw py::type_error(std::string(function) + "() got an unexpected keyword argument '" + name +
                           "'; options are: " + option_names());
    }
    const auto [it, first] = given.emplace(found->second.spec, name);
    if (!first) value_error(it->second + " and " + name + " set the same option (" + found->second.spec->name + "); give one");
    found->second.spec->set(o, keyword_value(name, value, found->second));
  }
  return o;
}

/// Every keyword align() takes, aliases included, with its value in `o`.
py::dict options_dict(const eadreg::PipelineOptions& o) {
  py::dict d;
  for (const auto& [name, k] : option_keywords()) d[name.c_str()] = python_value(k.spec->get(o), k.inverted);
  return d;
}

/// The option table for Python: one dict per option.
py::list option_table() {
  py::list table;
  for (const eadreg::OptionSpec& s : eadreg::pipeline_option_table()) {
    py::list aliases;
    for (const eadreg::OptionAlias& a : s.python_aliases) aliases.append(py::make_tuple(a.name, a.inverted));
    py::dict entry;
    entry["name"] = s.name;
    entry["keyword"] = s.keyword();
    entry["aliases"] = aliases;
    entry["expected"] = eadreg::expected_text(s);
    const bool integers = s.type == eadreg::OptionType::integer || s.type == eadreg::OptionType::integer_list;
    const bool numeric = integers || (s.type != eadreg::OptionType::boolean && s.type != eadreg::OptionType::choice);
    entry["min"] = !numeric ? py::none() : integers ? py::cast(s.int_min) : py::cast(s.real_min);
    entry["max"] = !numeric ? py::none() : integers ? py::cast(s.int_max) : py::cast(s.real_max);
    entry["help"] = s.help;
    table.append(entry);
  }
  return table;
}

// ---------------------------------------------------------------- results
template <class Matrix>
py::array_t<double> matrix_array(const Matrix& A) {
  py::array_t<double> out({static_cast<py::ssize_t>(A.rows()), static_cast<py::ssize_t>(A.cols())});
  auto view = out.mutable_unchecked<2>();
  for (Eigen::Index r = 0; r < A.rows(); ++r)
    for (Eigen::Index c = 0; c < A.cols(); ++c) view(r, c) = A(r, c);
  return out;
}

py::array_t<double> transform_array(const eadreg::Transform& T) { return matrix_array(T); }

eadreg::Transform transform_arg(py::handle value, const char* what) {
  const auto array = py::array_t<double, py::array::forcecast>::ensure(value);
  if (!array) {
    PyErr_Clear();
    throw py::type_error(std::string(what) + ": expected a 4 x 4 array of numbers, found " + type_name(value));
  }
  if (array.ndim() != 2 || array.shape(0) != 4 || array.shape(1) != 4) {
    value_error(std::string(what) + ": expected a 4 x 4 transform");
  }
  eadreg::Transform T;
  const auto view = array.unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) T(r, c) = view(r, c);
  return T;
}

std::shared_ptr<eadreg::Model> mutable_model(std::shared_ptr<const eadreg::Model> model) {
  // Python's holder type cannot be const; no binding mutates a Model.
  return std::const_pointer_cast<eadreg::Model>(std::move(model));
}

// ---------------------------------------------------------------- frames
/// A pipeline with what it was built from: the Python Model, the preset, the
/// threads and the keywords as given, so that a Frame can be described again
/// from them after unpickling.
struct PipelineSpec {
  py::object model;
  std::string preset;
  py::object threads;
  py::dict options;   ///< the keywords as given
  py::dict resolved;  ///< options_dict() of the resulting PipelineOptions, less threads (no answer depends on them)
  std::unique_ptr<const eadreg::ModelPipeline> pipeline;

  bool same_settings(const PipelineSpec& other) const {
    return this == &other || (same_model(model, other.model) && preset == other.preset && resolved.equal(other.resolved));
  }

  /// One model, or two loaded from the same path (a frame unpickled here and one described here).
  static bool same_model(py::handle a, py::handle b) {
    if (a.is(b)) return true;
    const py::object path_a = a.attr("__dict__").attr("get")("_path"), path_b = b.attr("__dict__").attr("get")("_path");
    return !path_a.is_none() && path_a.equal(path_b);
  }
};

/// The spec for these arguments; the last one made is reused when the settings are the same, so that the
/// frames of a loop share one pipeline instead of building one each.
std::shared_ptr<PipelineSpec> make_spec(const char* function, const std::shared_ptr<eadreg::Model>& model,
                                        const std::string& preset, py::handle threads, const py::kwargs& options) {
  static std::weak_ptr<PipelineSpec> last;  // guarded by the GIL
  auto spec = std::make_shared<PipelineSpec>();
  spec->model = py::cast(model ? model : mutable_model(eadreg::embedded_model()));
  spec->preset = preset;
  spec->threads = py::reinterpret_borrow<py::object>(threads);
  spec->options = py::dict(options);
  const eadreg::PipelineOptions o = pipeline_options(function, preset, threads, options);
  spec->resolved = options_dict(o);
  spec->resolved.attr("pop")("threads");
  const std::shared_ptr<PipelineSpec> previous = last.lock();
  if (previous && previous->same_settings(*spec) && previous->threads.equal(spec->threads)) return previous;
  spec->pipeline = std::make_unique<const eadreg::ModelPipeline>(spec->model.cast<std::shared_ptr<eadreg::Model>>(), o);
  spec->pipeline->check_options();
  last = spec;
  return spec;
}

/// An eadreg::Frame with its pipeline and a copy of the cloud it was described from (to pickle it).
struct PyFrame {
  std::shared_ptr<PipelineSpec> spec;
  py::object frame_scale;  ///< None: described at the cloud's own scale (input.scale); else at this one
  py::array cloud;
  eadreg::Frame frame;
  std::mutex busy;  ///< held by a registration: it may complete the frame's lazy parts
};

template <class Scalar>
eadreg::Frame describe_map(const eadreg::ModelPipeline& pipeline, const CloudArg& cloud, const std::optional<double>& scale) {
  return scale ? pipeline.describe_frame(cloud.map<Scalar>(), *scale) : pipeline.describe_frame(cloud.map<Scalar>());
}

std::shared_ptr<PyFrame> describe_py_frame(py::handle cloud, std::shared_ptr<PipelineSpec> spec, py::handle frame_scale) {
  const CloudArg c = cloud_arg(cloud, "cloud");
  auto f = std::make_shared<PyFrame>();
  f->spec = std::move(spec);
  f->frame_scale = py::reinterpret_borrow<py::object>(frame_scale);
  std::optional<double> scale;
  if (!frame_scale.is_none()) scale = real_option("frame_scale", frame_scale, 1e-6, 1e6);
  f->cloud = py::module_::import("numpy").attr("array")(c.array, py::arg("copy") = true);
  f->cloud.attr("setflags")(py::arg("write") = false);  // what the frame pickles as: read-only
  const eadreg::ModelPipeline& pipeline = *f->spec->pipeline;
  py::gil_scoped_release release;
  f->frame = c.is_float32 ? describe_map<float>(pipeline, c, scale) : describe_map<double>(pipeline, c, scale);
  return f;
}

/// What a Frame pickles: its cloud and settings; unpickling describes the cloud again (the same frame:
/// describing is deterministic).
py::tuple frame_state(const PyFrame& f) {
  return py::make_tuple(f.cloud, f.spec->model, f.spec->preset, f.spec->threads, f.spec->options, f.frame_scale);
}

std::shared_ptr<PyFrame> frame_from_state(const py::tuple& state) {
  if (state.size() != 6) value_error("Frame: the pickled state has " + std::to_string(state.size()) + " items, expected 6");
  const auto options = py::reinterpret_borrow<py::kwargs>(state[4]);
  return describe_py_frame(state[0], make_spec("describe_frame", state[1].cast<std::shared_ptr<eadreg::Model>>(),
                                               state[2].cast<std::string>(), state[3], options),
                           state[5]);
}

eadreg::RegistrationResult register_py_frames(PyFrame& source, PyFrame& target, py::handle guess) {
  if (!source.spec->same_settings(*target.spec)) {
    value_error("register_frames: the frames were described with different models, presets or options");
  }
  std::optional<eadreg::Transform> T;
  if (!guess.is_none()) T = transform_arg(guess, "guess");
  const eadreg::ModelPipeline& pipeline = *source.spec->pipeline;
  py::gil_scoped_release release;
  std::unique_lock<std::mutex> source_lock(source.busy, std::defer_lock), target_lock(target.busy, std::defer_lock);
  if (&source == &target) {
    source_lock.lock();
  } else {
    std::lock(source_lock, target_lock);
  }
  return T ? pipeline.register_frames(source.frame, target.frame, *T) : pipeline.register_frames(source.frame, target.frame);
}

// ---------------------------------------------------------------- odometry
/// eadreg::Odometry over a ModelPipeline, with the pose of every added scan.
struct PyOdometry {
  std::shared_ptr<PipelineSpec> spec;  ///< owns the pipeline the odometry refers to
  std::unique_ptr<eadreg::Odometry<eadreg::ModelPipeline>> odometry;
  std::vector<std::size_t> ids;
  std::vector<eadreg::Transform> poses;  ///< NaN for a scan without a pose
  int segments = 1;                      ///< odometry->segments() after the last add(), read without the lock
  std::mutex busy;                       ///< one add() at a time
};

template <class Scalar>
eadreg::OdometryStep add_map(PyOdometry& o, std::size_t id, const CloudArg& cloud) {
  return o.odometry->add(id, cloud.map<Scalar>());
}

/// The id of the next scan: `id_arg`, or the last id + 1 (0 first); ids must increase.
std::size_t next_id(const PyOdometry& o, py::handle id_arg, const char* what) {
  const long long first_free = o.ids.empty() ? 0 : static_cast<long long>(o.ids.back()) + 1;
  const auto id = static_cast<std::size_t>(id_arg.is_none() ? first_free : integer_option("id", id_arg, 0, std::numeric_limits<long long>::max()));
  if (!o.ids.empty() && id <= o.ids.back()) {
    value_error(std::string(what) + ": ids must increase, found " + std::to_string(id) + " after " + std::to_string(o.ids.back()));
  }
  return id;
}

/// Adds a scan, or with `missing` a frame without one (Odometry::add_missing).
eadreg::OdometryStep add_scan(PyOdometry& o, py::handle cloud, py::handle id_arg, bool missing = false) {
  const CloudArg c = missing ? CloudArg{} : cloud_arg(cloud, "cloud");
  std::unique_lock<std::mutex> lock(o.busy, std::defer_lock);
  {
    py::gil_scoped_release release;
    lock.lock();
  }
  const std::size_t id = next_id(o, id_arg, missing ? "Odometry.add_missing" : "Odometry.add");
  eadreg::OdometryStep step;
  {
    py::gil_scoped_release release;
    step = missing ? o.odometry->add_missing(id) : c.is_float32 ? add_map<float>(o, id, c) : add_map<double>(o, id, c);
  }
  o.ids.push_back(id);
  o.segments = o.odometry->segments();
  o.poses.push_back(step.has_pose ? step.T_world_sensor
                                  : eadreg::Transform::Constant(std::numeric_limits<double>::quiet_NaN()));
  return step;
}

py::array_t<double> poses_array(const std::vector<eadreg::Transform>& poses) {
  py::array_t<double> out({static_cast<py::ssize_t>(poses.size()), py::ssize_t{4}, py::ssize_t{4}});
  auto view = out.mutable_unchecked<3>();
  for (std::size_t k = 0; k < poses.size(); ++k)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) view(static_cast<py::ssize_t>(k), r, c) = poses[k](r, c);
  return out;
}

/// An unpickled Model: embedded_model() for None, else Model.load(path) once per process, so that frames
/// pickled with one model unpickle with one model (eadreg._models_by_path).
py::object unpickled_model(py::handle path) {
  const py::module_ self = py::module_::import("eadreg");
  if (path.is_none()) return self.attr("embedded_model")();
  py::dict loaded = self.attr("_models_by_path");
  if (!loaded.contains(path)) loaded[path] = self.attr("Model").attr("load")(path);
  return loaded[path];
}

template <class SourceScalar, class TargetScalar>
eadreg::RegistrationResult align_maps(const CloudArg& source, const CloudArg& target, const eadreg::AlignOptions& options) {
  return eadreg::align(source.map<SourceScalar>(), target.map<TargetScalar>(), options);
}

}  // namespace

PYBIND11_MODULE(eadreg, m) {
  m.doc() = "eadreg: registration of outdoor LiDAR scan pairs (EADReg). See docs/python.md.";
  m.attr("__version__") = EADREG_VERSION;
  register_errors(m);

  py::enum_<eadreg::Status>(m, "Status", "Whether a registration can be trusted (docs/result.md).")
      .value("ok", eadreg::Status::ok)
      .value("too_few_points", eadreg::Status::too_few_points)
      .value("degenerate", eadreg::Status::degenerate)
      .value("low_confidence", eadreg::Status::low_confidence)
      .value("ambiguous", eadreg::Status::ambiguous);

  m.attr("_models_by_path") = py::dict();  // unpickled_model's
  // dynamic_attr: a loaded model keeps its path (`_path`), from which it is unpickled.
  py::class_<eadreg::Model, std::shared_ptr<eadreg::Model>>(m, "Model", py::dynamic_attr(),
                                                            "A loaded EADReg model; immutable, shared by any number of threads.")
      .def_static(
          "load",
          [](const std::string& path) {
            std::shared_ptr<const eadreg::Model> model;
            {
              py::gil_scoped_release release;
              model = eadreg::Model::load(path);
            }
            py::object loaded = py::cast(mutable_model(std::move(model)));
            loaded.attr("_path") = path;
            return loaded;
          },
          py::arg("path"), "Reads and validates a weights file (.eadw).")
      .def_property_readonly(
          "path", [](py::object self) -> py::object { return self.attr("__dict__").attr("get")("_path"); },
          "The file it was loaded from; None for embedded_model().")
      .def_static("_unpickle", &unpickled_model, py::arg("path"))
      .def("__reduce__",
           [](py::object self) -> py::object {
             const py::object path = self.attr("__dict__").attr("get")("_path");
             if (path.is_none() && self.cast<eadreg::Model*>() != eadreg::embedded_model().get()) {
               throw py::type_error("eadreg.Model: only a model from Model.load(path) or embedded_model() can be pickled");
             }
             // Model._unpickle(path) as methodcaller(...)(Model): pybind11's functions cannot be pickled, a class can.
             const py::object caller = py::module_::import("operator").attr("methodcaller")("_unpickle", path);
             return py::make_tuple(caller, py::make_tuple(py::type::of(self)));
           },
           "Pickled as its path, loaded once per unpickling process (frames unpickled together share it), or as\n"
           "embedded_model().")
      .def_property_readonly("name", [](const eadreg::Model& model) { return model.weights().name(); })
      .def_property_readonly("levels", [](const eadreg::Model& model) { return model.hyper().levels; })
      .def_property_readonly("coarse_k", [](const eadreg::Model& model) { return model.hyper().coarse_k; })
      .def_property_readonly("fine_k", [](const eadreg::Model& model) { return model.hyper().fine_k; })
      .def_property_readonly("sampling_steps", [](const eadreg::Model& model) { return model.hyper().sampling_steps; })
      .def_property_readonly("descriptor_type", [](const eadreg::Model& model) { return model.hyper().descriptor_type; })
      .def_property_readonly("descriptor_dim", [](const eadreg::Model& model) { return model.hyper().descriptor_dim; })
      .def("__repr__", [](const eadreg::Model& model) { return "<eadreg.Model " + model.weights().name() + ">"; });

  m.def(
      "embedded_model", [] { return mutable_model(eadreg::embedded_model()); },
      "The shipped model compiled into the module (no file needed); the same instance on every call.");

  py::class_<eadreg::RegistrationResult>(m, "RegistrationResult", "What a registration returns (docs/result.md).")
      .def_readonly("status", &eadreg::RegistrationResult::status)
      .def_property_readonly("ok", &eadreg::RegistrationResult::ok)
      .def_readonly("message", &eadreg::RegistrationResult::message)
      .def_property_readonly("T_target_source", [](const eadreg::RegistrationResult& r) { return transform_array(r.T_target_source); })
      .def_property_readonly("T_coarse", [](const eadreg::RegistrationResult& r) { return transform_array(r.T_coarse); })
      .def_property_readonly("T_fine_steps",
                             [](const eadreg::RegistrationResult& r) {
                               py::list steps;
                               for (const eadreg::Transform& T : r.T_fine_steps) steps.append(transform_array(T));
                               return steps;
                             })
      .def_property_readonly("path", [](const eadreg::RegistrationResult& r) { return eadreg::to_string(r.path); },
                             "'prior': the refinement from the guess answered; 'global': the global stages")
      .def_readonly("prior_message", &eadreg::RegistrationResult::prior_message)
      .def_property_readonly("information", [](const eadreg::RegistrationResult& r) { return matrix_array(r.information); },
                             "6 x 6 information matrix of T_target_source, order (omega, v) (docs/result.md)")
      .def_readonly("coarse_k", &eadreg::RegistrationResult::coarse_k)
      .def_readonly("coarse_hypothesis", &eadreg::RegistrationResult::coarse_hypothesis)
      .def_readonly("coarse_confidence", &eadreg::RegistrationResult::coarse_confidence)
      .def_readonly("fine_confidence", &eadreg::RegistrationResult::fine_confidence)
      .def_readonly("inlier_ratio", &eadreg::RegistrationResult::inlier_ratio)
      .def_readonly("weak_direction_support", &eadreg::RegistrationResult::weak_direction_support)
      .def_readonly("structure_ratio", &eadreg::RegistrationResult::structure_ratio)
      .def_readonly("target_structure_share", &eadreg::RegistrationResult::target_structure_share)
      .def_readonly("symmetry_margin", &eadreg::RegistrationResult::symmetry_margin)
      .def_readonly("collapse_ratio", &eadreg::RegistrationResult::collapse_ratio)
      .def_readonly("mirror_gain", &eadreg::RegistrationResult::mirror_gain)
      .def_readonly("dense_iterations", &eadreg::RegistrationResult::dense_iterations)
      .def_readonly("dense_converged", &eadreg::RegistrationResult::dense_converged)
      .def_readonly("scale", &eadreg::RegistrationResult::scale)
      .def_readonly("source_points", &eadreg::RegistrationResult::source_points)
      .def_readonly("target_points", &eadreg::RegistrationResult::target_points)
      .def_readonly("source_kept", &eadreg::RegistrationResult::source_kept)
      .def_readonly("target_kept", &eadreg::RegistrationResult::target_kept)
      .def_readonly("source_filtered", &eadreg::RegistrationResult::source_filtered)
      .def_readonly("target_filtered", &eadreg::RegistrationResult::target_filtered)
      .def_readonly("source_ground", &eadreg::RegistrationResult::source_ground)
      .def_readonly("target_ground", &eadreg::RegistrationResult::target_ground)
      .def_property_readonly("stage_times",
                             [](const eadreg::RegistrationResult& r) {
                               py::dict times;  // insertion order = pipeline order
                               for (const eadreg::StageTime& s : r.stage_times) times[py::str(s.stage)] = s.ms;
                               return times;
                             })
      .def_readonly("total_ms", &eadreg::RegistrationResult::total_ms)
      .def("__repr__", [](const eadreg::RegistrationResult& r) {
        return std::string("<eadreg.RegistrationResult status=") + eadreg::to_string(r.status) +
               " inlier_ratio=" + std::to_string(r.inlier_ratio) + " total_ms=" + std::to_string(r.total_ms) + ">";
      });

  m.def(
      "align",
      [](py::handle source, py::handle target, std::shared_ptr<eadreg::Model> model, const std::string& preset,
         py::handle threads, const py::kwargs& options) {
        const CloudArg src = cloud_arg(source, "source");
        const CloudArg tgt = cloud_arg(target, "target");
        eadreg::AlignOptions align_options{model ? std::shared_ptr<const eadreg::Model>(std::move(model)) : eadreg::embedded_model(),
                                           pipeline_options("align", preset, threads, options)};
        // The arrays stay referenced by src/tgt; only C++ reads them meanwhile.
        py::gil_scoped_release release;
        if (src.is_float32) {
          return tgt.is_float32 ? align_maps<float, float>(src, tgt, align_options)
                                : align_maps<float, double>(src, tgt, align_options);
        }
        return tgt.is_float32 ? align_maps<double, float>(src, tgt, align_options)
                              : align_maps<double, double>(src, tgt, align_options);
      },
      py::arg("source"), py::arg("target"), py::kw_only(), py::arg("model") = py::none(), py::arg("preset") = "kitti",
      py::arg("threads") = 1,
      "Registers source to target (N x 3 float32/float64 arrays) with eadreg::align; the GIL is released meanwhile.\n"
      "model: a Model (default: embedded_model()); preset: 'kitti' or 'paper'; threads: >= 1;\n"
      "further keywords set pipeline options (see eadreg.options()).");

  py::class_<PyFrame, std::shared_ptr<PyFrame>>(m, "Frame",
                                                "A scan described once for register_frames (pipeline/frame.hpp); made by describe_frame.")
      .def_property_readonly("scale", [](const PyFrame& f) { return f.frame.scale(); })
      .def_property_readonly("points", [](const PyFrame& f) { return f.frame.points(); })
      .def_property_readonly("origin", [](const PyFrame& f) {
        return py::make_tuple(f.frame.origin.x(), f.frame.origin.y(), f.frame.origin.z());
      })
      .def_property_readonly("cloud", [](const PyFrame& f) { return f.cloud; })
      .def_property_readonly("describe_ms", [](const PyFrame& f) { return f.frame.describe_ms; })
      .def(py::pickle([](const PyFrame& f) { return frame_state(f); }, &frame_from_state))
      .def("__repr__", [](const PyFrame& f) {
        return "<eadreg.Frame points=" + std::to_string(f.frame.points()) + " scale=" + std::to_string(f.frame.scale()) + ">";
      });

  m.def(
      "describe_frame",
      [](py::handle cloud, std::shared_ptr<eadreg::Model> model, const std::string& preset, py::handle threads,
         py::handle frame_scale, const py::kwargs& options) {
        return describe_py_frame(cloud, make_spec("describe_frame", model, preset, threads, options), frame_scale);
      },
      py::arg("cloud"), py::kw_only(), py::arg("model") = py::none(), py::arg("preset") = "kitti", py::arg("threads") = 1,
      py::arg("frame_scale") = py::none(),
      "Describes one cloud for register_frames (Pipeline::describe_frame); the GIL is released meanwhile.\n"
      "model, preset, threads and the options as for align(); frame_scale: describe at this scene scale\n"
      "(another frame's .scale: frames registered together need one) instead of the cloud's own.");

  m.def(
      "register_frames",
      [](PyFrame& source, PyFrame& target, py::handle guess) { return register_py_frames(source, target, guess); },
      py::arg("source"), py::arg("target"), py::arg("guess") = py::none(),
      "Registers two Frames made with the same model, preset and options (Pipeline::register_frames); with\n"
      "guess (4 x 4 T_target_source), the refinement from it first (result.path, result.prior_message).\n"
      "The GIL is released meanwhile; a frame in two registrations at once waits for the first.");

  py::class_<eadreg::OdometryStep>(m, "OdometryStep", "What happened to one scan added to an Odometry (odometry/odometry.hpp).")
      .def_readonly("id", &eadreg::OdometryStep::id)
      .def_readonly("has_pose", &eadreg::OdometryStep::has_pose)
      .def_property_readonly("T_world_sensor", [](const eadreg::OdometryStep& s) { return transform_array(s.T_world_sensor); })
      .def_readonly("segment_start", &eadreg::OdometryStep::segment_start)
      .def_readonly("segment", &eadreg::OdometryStep::segment)
      .def_readonly("registered", &eadreg::OdometryStep::registered)
      .def_readonly("reference", &eadreg::OdometryStep::reference)
      .def_readonly("guessed", &eadreg::OdometryStep::guessed)
      .def_readonly("deskewed", &eadreg::OdometryStep::deskewed)
      .def_readonly("result", &eadreg::OdometryStep::result)
      .def_readonly("ms", &eadreg::OdometryStep::ms)
      .def("__repr__", [](const eadreg::OdometryStep& s) {
        return "<eadreg.OdometryStep id=" + std::to_string(s.id) + " has_pose=" + (s.has_pose ? "True" : "False") +
               " status=" + (s.registered ? eadreg::to_string(s.result.status) : "first") + ">";
      });

  py::class_<PyOdometry, std::shared_ptr<PyOdometry>>(m, "Odometry",
                                                      "Frame-to-frame odometry (eadreg::Odometry, docs/odometry.md): add scans, read poses.")
      .def(py::init([](std::shared_ptr<eadreg::Model> model, const std::string& preset, py::handle threads,
                       py::handle prior, py::handle max_gap, py::handle deskew, const py::kwargs& options) {
             eadreg::OdometryOptions o;
             o.prior = eadreg::motion_prior_from_string(choice_option("prior", prior, {"none", "constant-velocity"}));
             o.max_gap = static_cast<int>(integer_option("max_gap", max_gap, 0, 1 << 20));
             o.deskew.enabled = bool_option("deskew", deskew);
             auto odometry = std::make_shared<PyOdometry>();
             odometry->spec = make_spec("Odometry", model, preset, threads, options);
             odometry->odometry = std::make_unique<eadreg::Odometry<eadreg::ModelPipeline>>(*odometry->spec->pipeline, o);
             return odometry;
           }),
           py::kw_only(), py::arg("model") = py::none(), py::arg("preset") = "odometry", py::arg("threads") = 1,
           py::arg("prior") = "constant-velocity", py::arg("max_gap") = 5, py::arg("deskew") = false,
           "model, preset ('odometry' by default, as `eadreg odometry`), threads and the options as for align();\n"
           "prior: 'constant-velocity' or 'none'; max_gap and deskew: OdometryOptions (docs/odometry.md).")
      .def(
          "add", [](PyOdometry& o, py::handle cloud, py::handle id) { return add_scan(o, cloud, id); }, py::arg("cloud"),
          py::arg("id") = py::none(),
           "Describes the scan and registers it to the last scan with a pose; returns its OdometryStep.\n"
           "id: the frame number (increasing; default: the last id + 1, from 0). The GIL is released meanwhile.")
      .def(
          "add_missing", [](PyOdometry& o, py::handle id) { return add_scan(o, py::none(), id, true); }, py::arg("id") = py::none(),
          "A frame without a scan (missing or unreadable): no pose (NaN in poses); the next scan is registered to the\n"
          "last one with a pose without a prior (Odometry::add_missing, docs/odometry.md).")
      .def_property_readonly("poses", [](const PyOdometry& o) { return poses_array(o.poses); },
                             "N x 4 x 4: T_world_sensor of every added scan, NaN where it has no pose")
      .def_property_readonly("ids", [](const PyOdometry& o) { return o.ids; })
      .def_property_readonly("segments", [](const PyOdometry& o) { return o.segments; })
      .def("__len__", [](const PyOdometry& o) { return o.ids.size(); });

  m.def(
      "read_pair_list",
      [](const std::string& path) {
        std::vector<eadreg::io::FramePair> pairs;
        {
          py::gil_scoped_release release;
          pairs = eadreg::io::read_pair_list(path);
        }
        py::list out;
        for (const eadreg::io::FramePair& p : pairs) out.append(py::make_tuple(p.source, p.target, transform_array(p.T_target_source)));
        return out;
      },
      py::arg("path"), "The pair list `eadreg eval --pairs` reads: [(source, target, T_target_source 4 x 4), ...].");

  m.def(
      "summarize",
      [](const std::vector<std::tuple<double, double, bool, double>>& metrics) {
        std::vector<eadreg::PairMetrics> per_pair;
        for (const auto& [rte, rre, success, ms] : metrics) per_pair.push_back({rre, rte, success, ms});
        const eadreg::MetricsSummary s = eadreg::summarize(per_pair);
        py::dict d;
        d["pairs"] = s.pairs;
        d["succeeded"] = s.successes;
        d["recall"] = s.recall;
        d["rte_mean_m"] = s.rte_mean_m;
        d["rte_std_m"] = s.rte_std_m;
        d["rre_mean_deg"] = s.rre_mean_deg;
        d["rre_std_deg"] = s.rre_std_deg;
        d["time_median_ms"] = s.time_median_ms;
        d["time_mean_ms"] = s.time_mean_ms;
        return d;
      },
      py::arg("metrics"),
      "eadreg::summarize (core/metrics.hpp), as `eadreg eval` sums up: metrics is [(rte_m, rre_deg, success,\n"
      "time_ms), ...] of the registered pairs; NaN in the dict where there is nothing to average.");

  m.def(
      "options",
      [](const std::string& preset, py::handle threads, const py::kwargs& options) {
        return options_dict(pipeline_options("options", preset, threads, options));
      },
      py::arg("preset") = "kitti", py::kw_only(), py::arg("threads") = 1,
      "The keyword options of align() with their values in a preset, after the given ones (checked as align()\n"
      "checks them) are applied: options('kitti', levels=[512, 512]) is what align(..., levels=[512, 512]) runs with.");
  m.def("option_table", &option_table,
        "Every pipeline option: its name (the C++ PipelineOptions member), keyword, aliases ((name, inverted)\n"
        "pairs; inverted: the alias means the boolean's negation), what it takes, min and max (numbers; else None)\n"
        "and a one-line help.");

  m.def(
      "read_points",
      [](const std::string& path, py::handle vertical_angle_correction, py::handle non_finite) -> py::object {
        const double degrees = real_option("vertical_angle_correction", vertical_angle_correction, -10.0, 10.0);
        const eadreg::io::NonFinite policy = non_finite_policy(non_finite);
        auto* xyz = new eadreg::Points3f;
        py::capsule owner(xyz, [](void* p) { delete static_cast<eadreg::Points3f*>(p); });
        std::size_t dropped = 0;
        {
          py::gil_scoped_release release;
          eadreg::io::Scan scan = eadreg::io::read_point_cloud(path, policy);
          *xyz = std::move(scan.xyz);
          dropped = scan.dropped_non_finite;
          if (degrees != 0.0) eadreg::io::correct_vertical_angle(*xyz, degrees);
        }
        // 3 x N column-major floats are N x 3 row-major: returned without a copy.
        const py::ssize_t n = xyz->cols();
        py::array_t<float> points({n, py::ssize_t{3}},
                                  {static_cast<py::ssize_t>(3 * sizeof(float)), static_cast<py::ssize_t>(sizeof(float))},
                                  xyz->data(), owner);
        if (policy == eadreg::io::NonFinite::reject) return std::move(points);
        return py::make_tuple(points, dropped);
      },
      py::arg("path"), py::arg("vertical_angle_correction") = 0.0, py::kw_only(), py::arg("non_finite") = "reject",
      "Reads a KITTI .bin, .ply or .pcd file into an N x 3 float32 array.\n"
      "vertical_angle_correction: degrees of elevation added to every point; 0.205 for KITTI's recorded\n"
      "HDL-64E scans only (their intrinsic calibration error, docs/odometry.md).\n"
      "non_finite (io::NonFinite): 'reject' (the default) raises FormatError for a NaN/Inf point; 'drop' drops\n"
      "them in any format; 'drop_where_allowed' (the CLI's) only in PCD (organized clouds' NaN padding).\n"
      "With 'drop' or 'drop_where_allowed' it returns (points, number of points dropped).");

  m.def("retain_freed_memory", &eadreg::retain_freed_memory,
        "Keeps freed memory in the process (glibc): registration after registration reuses the work buffers'\n"
        "pages instead of faulting them in again (~25% of a KITTI pair's time). Process-wide; returns False\n"
        "where it has no effect (core/memory.hpp).");

  m.def(
      "rte_rre",
      [](py::handle T, py::handle T_gt) {
        const eadreg::Transform estimate = transform_arg(T, "T");
        const eadreg::Transform truth = transform_arg(T_gt, "T_gt");
        return py::make_tuple(eadreg::relative_translation_error_m(estimate, truth),
                              eadreg::relative_rotation_error_deg(estimate, truth));
      },
      py::arg("T"), py::arg("T_gt"), "(RTE in metres, RRE in degrees) of an estimate against the ground truth.");
}

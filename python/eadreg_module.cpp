// The `eadreg` Python module: the public one-call API (eadreg::align, Model,
// RegistrationResult, PipelineOptions), the point cloud readers and the
// metrics, for N x 3 numpy arrays. API, errors and threads: docs/python.md.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <eadreg/core/metrics.hpp>
#include <eadreg/eadreg.hpp>
#include <eadreg/embedded_model.hpp>
#include <eadreg/io/kitti_correction.hpp>
#include <eadreg/io/point_cloud_file.hpp>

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

CloudArg cloud_arg(py::handle value, const char* what) {
  if (!py::isinstance<py::array>(value)) {
    throw py::type_error(std::string(what) + ": expected an N x 3 numpy array, found " + type_name(value));
  }
  auto array = py::reinterpret_borrow<py::array>(value);
  const bool is_float32 = array.dtype().is(py::dtype::of<float>());
  if (!is_float32 && !array.dtype().is(py::dtype::of<double>())) {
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

/// One keyword of align(): the PipelineOptions field it sets, with the
/// ranges of the matching CLI flag (tools/cli/common.hpp).
struct OptionSetter {
  const char* name;
  std::function<void(eadreg::PipelineOptions&, py::handle)> set;
  std::function<py::object(const eadreg::PipelineOptions&)> get;
};

const std::vector<OptionSetter>& option_setters() {
  using O = eadreg::PipelineOptions;
  static const std::vector<OptionSetter> setters{
      {"coarse_k", [](O& o, py::handle v) { o.coarse.k = static_cast<int>(integer_option("coarse_k", v, 0, 64)); },
       [](const O& o) { return py::cast(o.coarse.k); }},
      {"fine_k", [](O& o, py::handle v) { o.fine.k = static_cast<int>(integer_option("fine_k", v, 0, 64)); },
       [](const O& o) { return py::cast(o.fine.k); }},
      {"sampling_steps",
       [](O& o, py::handle v) { o.fine.sampling_steps = static_cast<int>(integer_option("sampling_steps", v, 0, 1000)); },
       [](const O& o) { return py::cast(o.fine.sampling_steps); }},
      {"gmm_components",
       [](O& o, py::handle v) { o.gmm.components = static_cast<int>(integer_option("gmm_components", v, 1, 256)); },
       [](const O& o) { return py::cast(o.gmm.components); }},
      {"seed",
       [](O& o, py::handle v) {
         o.seed = static_cast<std::uint64_t>(integer_option("seed", v, 0, std::numeric_limits<long long>::max()));
       },
       [](const O& o) { return py::cast(o.seed); }},
      {"levels",
       [](O& o, py::handle v) {
         std::vector<std::size_t> levels;
         for (const py::object& item : sequence_option("levels", v)) {
           levels.push_back(static_cast<std::size_t>(integer_option("levels", item, 1, 1000000)));
         }
         if (levels.size() < 2) value_error("levels: need a coarse and at least one fine level, found " + std::to_string(levels.size()));
         o.levels = std::move(levels);
       },
       [](const O& o) { return py::cast(o.levels); }},
      {"descriptor_radii",
       [](O& o, py::handle v) {
         std::vector<float> radii;
         if (is_number(v)) {
           radii.push_back(static_cast<float>(real_option("descriptor_radii", v, 0.05, 100.0)));
         } else {
           for (const py::object& item : sequence_option("descriptor_radii", v)) {
             radii.push_back(static_cast<float>(real_option("descriptor_radii", item, 0.05, 100.0)));
           }
         }
         if (radii.empty()) value_error("descriptor_radii: expected at least one radius");
         o.descriptor_radii = std::move(radii);
       },
       [](const O& o) { return py::cast(o.descriptor_radii); }},
      {"detector_sigma_power",  // None: the model's
       [](O& o, py::handle v) {
         if (v.is_none()) {
           o.detector_sigma_power.reset();
         } else {
           o.detector_sigma_power = static_cast<float>(real_option("detector_sigma_power", v, 0.01, 16.0));
         }
       },
       [](const O& o) { return o.detector_sigma_power ? py::cast(*o.detector_sigma_power) : py::none(); }},
      {"only_coarse", [](O& o, py::handle v) { o.fine.enabled = !bool_option("only_coarse", v); },
       [](const O& o) { return py::cast(!o.fine.enabled); }},
      {"use_gmm", [](O& o, py::handle v) { o.gmm.enabled = bool_option("use_gmm", v); },
       [](const O& o) { return py::cast(o.gmm.enabled); }},
      {"mask_ground", [](O& o, py::handle v) { o.gmm.mask_ground = bool_option("mask_ground", v); },
       [](const O& o) { return py::cast(o.gmm.mask_ground); }},
      {"ground_band_m",
       [](O& o, py::handle v) { o.gmm.ground.band_m = static_cast<float>(real_option("ground_band_m", v, 0.0, 100.0)); },
       [](const O& o) { return py::cast(o.gmm.ground.band_m); }},
      {"use_consistency", [](O& o, py::handle v) { o.coarse.use_consistency = bool_option("use_consistency", v); },
       [](const O& o) { return py::cast(o.coarse.use_consistency); }},
      {"dense_refinement", [](O& o, py::handle v) { o.dense.enabled = bool_option("dense_refinement", v); },
       [](const O& o) { return py::cast(o.dense.enabled); }},
      {"coarse_cliques",
       [](O& o, py::handle v) { o.coarse.cliques = static_cast<int>(integer_option("coarse_cliques", v, 1, 64)); },
       [](const O& o) { return py::cast(o.coarse.cliques); }},
      {"coarse_hypotheses",
       [](O& o, py::handle v) { o.coarse.hypotheses = static_cast<int>(integer_option("coarse_hypotheses", v, 1, 64)); },
       [](const O& o) { return py::cast(o.coarse.hypotheses); }},
      {"coarse_support_gate_m",
       [](O& o, py::handle v) { o.coarse.support_gate_m = real_option("coarse_support_gate_m", v, 0.01, 100.0); },
       [](const O& o) { return py::cast(o.coarse.support_gate_m); }},
      {"retry_coarse_k",
       [](O& o, py::handle v) { o.coarse.retry_k = static_cast<int>(integer_option("retry_coarse_k", v, 0, 64)); },
       [](const O& o) { return py::cast(o.coarse.retry_k); }},
      {"min_consistent",
       [](O& o, py::handle v) { o.coarse.min_consistent = static_cast<int>(integer_option("min_consistent", v, 1, 10000)); },
       [](const O& o) { return py::cast(o.coarse.min_consistent); }},
      {"icp_normal_radius",
       [](O& o, py::handle v) {
         o.dense.normals.neighbourhood.radius = static_cast<float>(real_option("icp_normal_radius", v, 0.05, 100.0));
         o.dense.voxel_normals.radius = o.dense.normals.neighbourhood.radius;
       },
       [](const O& o) { return py::cast(o.dense.normals.neighbourhood.radius); }},
      {"icp_normal_neighbours",
       [](O& o, py::handle v) {
         o.dense.normals.neighbourhood.max_neighbours =
             static_cast<std::size_t>(integer_option("icp_normal_neighbours", v, 3, 4096));
       },
       [](const O& o) { return py::cast(o.dense.normals.neighbourhood.max_neighbours); }},
      {"icp_normals",
       [](O& o, py::handle v) {
         const std::string method = choice_option("icp_normals", v, {"points", "voxels"});
         o.dense.normal_method =
             method == "voxels" ? eadreg::RefinementNormals::voxel_moments : eadreg::RefinementNormals::nearest_points;
       },
       [](const O& o) {
         return py::cast(o.dense.normal_method == eadreg::RefinementNormals::voxel_moments ? "voxels" : "points");
       }},
      {"icp_normal_voxel",
       [](O& o, py::handle v) { o.dense.voxel_normals.voxel = static_cast<float>(real_option("icp_normal_voxel", v, 0.05, 100.0)); },
       [](const O& o) { return py::cast(o.dense.voxel_normals.voxel); }},
      {"icp_normal_voxels",
       [](O& o, py::handle v) {
         o.dense.voxel_normals.neighbour_voxels = static_cast<std::size_t>(integer_option("icp_normal_voxels", v, 1, 4096));
       },
       [](const O& o) { return py::cast(o.dense.voxel_normals.neighbour_voxels); }},
      {"icp_normal_min_spread",
       [](O& o, py::handle v) {
         o.dense.voxel_normals.min_spread_ratio = static_cast<float>(real_option("icp_normal_min_spread", v, 0.0, 1.0));
       },
       [](const O& o) { return py::cast(o.dense.voxel_normals.min_spread_ratio); }},
      {"scale",  // "auto" or a fixed scene scale (PipelineOptions::input.scale)
       [](O& o, py::handle v) {
         if (py::isinstance<py::str>(v)) {
           if (py::cast<std::string>(v) != "auto") value_error("scale: expected 'auto' or a number, found '" + py::cast<std::string>(v) + "'");
           o.input.scale.automatic = true;
         } else {
           o.input.scale.automatic = false;
           o.input.scale.fixed = real_option("scale", v, 1e-3, 1e3);
         }
       },
       [](const O& o) { return o.input.scale.automatic ? py::cast("auto") : py::cast(o.input.scale.fixed); }},
      {"min_scene_std_m",
       [](O& o, py::handle v) { o.input.min_scene_std_m = real_option("min_scene_std_m", v, 0.0, 1000.0); },
       [](const O& o) { return py::cast(o.input.min_scene_std_m); }},
      {"max_tilt_deg",
       [](O& o, py::handle v) { o.coarse.upright.max_tilt_deg = real_option("max_tilt_deg", v, 0.0, 180.0); },
       [](const O& o) { return py::cast(o.coarse.upright.max_tilt_deg); }},
      {"icp_target_points",
       [](O& o, py::handle v) {
         o.dense.max_target_points = static_cast<std::size_t>(integer_option("icp_target_points", v, 0, 1LL << 30));
       },
       [](const O& o) { return py::cast(o.dense.max_target_points); }},
  };
  return setters;
}

std::string option_names() {
  std::string names;
  for (const OptionSetter& s : option_setters()) names += (names.empty() ? "" : ", ") + std::string(s.name);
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
  o.threads = static_cast<int>(integer_option("threads", threads, 1, 256));
  for (const auto& [key, value] : options) {
    const std::string name = py::str(key);
    bool known = false;
    for (const OptionSetter& s : option_setters()) {
      if (name == s.name) {
        s.set(o, value);
        known = true;
        break;
      }
    }
    if (!known) {
      throw py::type_error(std::string(function) + "() got an unexpected keyword argument '" + name +
                           "'; options are: " + option_names());
    }
  }
  return o;
}

py::dict options_dict(const eadreg::PipelineOptions& o) {
  py::dict d;
  d["threads"] = o.threads;
  for (const OptionSetter& s : option_setters()) d[s.name] = s.get(o);
  return d;
}

// ---------------------------------------------------------------- results
py::array_t<double> transform_array(const eadreg::Transform& T) {
  py::array_t<double> out({4, 4});
  auto view = out.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) view(r, c) = T(r, c);
  return out;
}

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

  py::class_<eadreg::Model, std::shared_ptr<eadreg::Model>>(m, "Model",
                                                            "A loaded EADReg model; immutable, shared by any number of threads.")
      .def_static(
          "load",
          [](const std::string& path) {
            std::shared_ptr<const eadreg::Model> model;
            {
              py::gil_scoped_release release;
              model = eadreg::Model::load(path);
            }
            return mutable_model(std::move(model));
          },
          py::arg("path"), "Reads and validates a weights file (.eadw).")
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
      .def_readonly("coarse_k", &eadreg::RegistrationResult::coarse_k)
      .def_readonly("coarse_hypothesis", &eadreg::RegistrationResult::coarse_hypothesis)
      .def_readonly("coarse_confidence", &eadreg::RegistrationResult::coarse_confidence)
      .def_readonly("fine_confidence", &eadreg::RegistrationResult::fine_confidence)
      .def_readonly("inlier_ratio", &eadreg::RegistrationResult::inlier_ratio)
      .def_readonly("weak_direction_support", &eadreg::RegistrationResult::weak_direction_support)
      .def_readonly("structure_ratio", &eadreg::RegistrationResult::structure_ratio)
      .def_readonly("target_structure_share", &eadreg::RegistrationResult::target_structure_share)
      .def_readonly("symmetry_margin", &eadreg::RegistrationResult::symmetry_margin)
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

  m.def(
      "options",
      [](const std::string& preset, py::handle threads, const py::kwargs& options) {
        return options_dict(pipeline_options("options", preset, threads, options));
      },
      py::arg("preset") = "kitti", py::kw_only(), py::arg("threads") = 1,
      "The keyword options of align() with their values in a preset, after the given ones (checked as align()\n"
      "checks them) are applied: options('kitti', levels=[512, 512]) is what align(..., levels=[512, 512]) runs with.");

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

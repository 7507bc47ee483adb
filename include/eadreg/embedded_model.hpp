#pragma once
// Opt-in: the shipped model compiled into the program, so that align() works
// with no file on disk (it adds ~130 KB to the binary and to compile time of
// the including file only).
//
//   #include <eadreg/eadreg.hpp>
//   #include <eadreg/embedded_model.hpp>
//   auto r = eadreg::align(source, target, {eadreg::embedded_model()});
#include <memory>

#include "eadreg/models/embedded_model_data.hpp"
#include "eadreg/pipeline/model.hpp"

namespace eadreg {

/// The shipped model (models/eadreg.eadw at build time), parsed and validated
/// once; shared by every caller.
inline std::shared_ptr<const Model> embedded_model() {
  static const std::shared_ptr<const Model> model = Model::from_weights(
      WeightsFile::parse(detail::embedded_model_bytes, detail::embedded_model_size, "<embedded eadreg model>"));
  return model;
}

}  // namespace eadreg

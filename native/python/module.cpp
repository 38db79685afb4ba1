// gdpnet._native: the module. Every area registers its part (convert.h lists them);
// build_info says what this module was compiled for.
#include "convert.h"

#include <omp.h>

namespace py = pybind11;

namespace {

/// What this module was compiled for: the instruction set level its code assumes (read from
/// the compiler's target macros), the compiler, and the glibc headers it was built against
/// (the oldest glibc it can load on is at most this; see docs/portable.md).
py::dict build_info() {
  py::dict d;
#if defined(__AVX512F__) && defined(__AVX512BW__) && defined(__AVX512VL__) && defined(__AVX512DQ__)
  d["isa"] = "x86-64-v4";
#elif defined(__AVX2__) && defined(__FMA__) && defined(__BMI2__)
  d["isa"] = "x86-64-v3";
#elif defined(__SSE4_2__) && defined(__POPCNT__)
  d["isa"] = "x86-64-v2";
#else
  d["isa"] = "x86-64";
#endif
#if defined(GDPNET_TARGET)
  d["target"] = GDPNET_TARGET;
#else
  d["target"] = "native";
#endif
#if defined(__clang__)
  d["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  d["compiler"] = std::string("gcc ") + __VERSION__;
#endif
#if defined(__GLIBC__)
  d["glibc_headers"] = std::to_string(__GLIBC__) + "." + std::to_string(__GLIBC_MINOR__);
#endif
  d["openmp"] = int(_OPENMP);
  return d;
}

}  // namespace

PYBIND11_MODULE(_native, m) {
  using namespace gdpnet::python;
  m.doc() = "GDPnet native core (C++): network, training, inference, model files.";
  m.attr("__version__") = GDPNET_VERSION;
  m.attr("build_info") = build_info();
  bind_errors(m);
  bind_model(m);
  bind_train(m);
  bind_io(m);
  bind_synth(m);
  m.def("max_threads", [] { return omp_get_max_threads(); }, "OpenMP threads used by default.");
  bind_mgcn(m);
  bind_retarget(m);
}

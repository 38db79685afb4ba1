// What the bindings of gdpnet._native share: NumPy array conversion and shape checks,
// copies of C++ results into new arrays, Python callables as progress and cancel
// callbacks, and the translation of C++ errors into Python exceptions.
//
// NumPy arrays cross without copies where their dtype and layout already match
// (float32 / int32 / uint8, C-contiguous); long calls release the GIL; C++ errors arrive
// as ValueError (InvalidArgument: bad arguments), gdpnet.FormatError (a ValueError: bad
// files), gdpnet.Cancelled (a RuntimeError) or RuntimeError, with their message.
//
// One file per area registers its part of the module (module.cpp calls them in order):
//   bind_model.cpp  Constraint, ModelConfig, TrainConfig, Model (predict, style)
//   bind_train.cpp  apply_variant, Trainer, pca
//   bind_io.cpp     meshes, audio decoding and noise, feature windows
//   bind_synth.cpp  speech synthesis, articulation, mouth rig, demo head
//   bind_mgcn.cpp   MeshHierarchy, MGCNConfig, MGCN
//   bind_retarget.cpp  mouth landmarks and measures, shape-key weight solver
#pragma once

#include "gdpnet/common.h"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <vector>

namespace gdpnet::python {

namespace py = pybind11;

/// A file or folder argument: str, bytes or os.PathLike. File names that are not UTF-8 (which
/// os.listdir gives as surrogate escapes) reach the core as their original bytes; path.string()
/// is that byte string.
using Path = std::filesystem::path;

/// A native path as a Python str the way os.fsdecode makes it (surrogate escapes for bytes
/// that are not UTF-8), so it round-trips through open() and Path arguments.
inline py::str path_str(const std::string& native) {
  return py::reinterpret_steal<py::str>(PyUnicode_DecodeFSDefaultAndSize(native.data(), py::ssize_t(native.size())));
}

/// A C-contiguous array of T; ensure() converts other dtypes and layouts (a copy).
template <typename T>
using CArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

/// "(a, b, c)", or "(a,)" for one dimension.
std::string shape_of(const py::array& a);

/// Throws InvalidArgument "<name> has shape (..), expected (..)" unless `a` has the
/// dimensions `dims` (-1: any size).
void expect_shape(const py::array& a, const char* name, std::initializer_list<py::ssize_t> dims);

/// `obj` as a C-contiguous T array (converted when needed); InvalidArgument(`not_numeric`)
/// when it cannot be converted.
template <typename T>
CArray<T> array_arg(const py::object& obj, const std::string& not_numeric) {
  CArray<T> a = CArray<T>::ensure(obj);
  if (!a) throw InvalidArgument(not_numeric);
  return a;
}

/// A 2-D array (rows, cols) as a read-only row-major matrix over its data.
template <typename T>
CMapR<T> matrix_of(const CArray<T>& a) {
  return CMapR<T>(a.data(), a.shape(0), a.shape(1));
}

/// A triangle mesh given as arrays: vertices (N, 3) float32, faces (M, 3) int32.
struct MeshArrays {
  CArray<float> vertices;
  CArray<int32_t> faces;
};
/// Both converted, then their shapes checked: InvalidArgument "vertices and faces must be
/// numeric arrays" or naming the array whose shape is wrong.
MeshArrays mesh_arrays(const py::object& vertices, const py::object& faces);

/// A new array holding a copy of `data`, shaped `shape` (prod(shape) values).
template <typename T>
py::array_t<T> copy_array(const T* data, std::vector<py::ssize_t> shape) {
  py::array_t<T> a(shape);
  std::copy(data, data + a.size(), a.mutable_data());
  return a;
}

/// A new array (rows, cols) holding a copy of `m`.
template <typename T>
py::array_t<T> copy_matrix(const MatR<T>& m) {
  return copy_array(m.data(), {py::ssize_t(m.rows()), py::ssize_t(m.cols())});
}

/// A new 1-D float32 array holding a copy of `v`.
py::array_t<float> copy_vector(const std::vector<float>& v);

/// A copy of a 1-D float array; InvalidArgument "<name> must be a 1-D float array".
std::vector<float> float_vector(const py::object& obj, const char* name);

/// A Python callable f() -> bool (or None: never cancels) as a CancelFn that takes the
/// GIL to call it.
CancelFn wrap_cancel(const py::object& f);

/// A Python callable f(done, total) (or None: silent) as a ProgressFn that takes the GIL
/// to call it.
ProgressFn wrap_progress(const py::object& f);

/// gdpnet.FormatError and gdpnet.Cancelled, and the translation of the core's errors.
void bind_errors(py::module_& m);

// The areas of the module, one file each (see above).
void bind_model(py::module_& m);
void bind_train(py::module_& m);
void bind_io(py::module_& m);
void bind_synth(py::module_& m);
void bind_mgcn(py::module_& m);
void bind_retarget(py::module_& m);

}  // namespace gdpnet::python

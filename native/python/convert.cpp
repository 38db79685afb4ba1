#include "convert.h"

#include <cstring>

namespace gdpnet::python {

std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

void expect_shape(const py::array& a, const char* name, std::initializer_list<py::ssize_t> dims) {
  bool ok = a.ndim() == py::ssize_t(dims.size());
  size_t i = 0;
  std::string want = "(";
  for (auto d : dims) {
    want += (i ? ", " : "") + (d < 0 ? std::string("*") : std::to_string(d));
    if (ok && d >= 0 && a.shape(py::ssize_t(i)) != d) ok = false;
    ++i;
  }
  want += dims.size() == 1 ? ",)" : ")";
  if (!ok) throw InvalidArgument(std::string(name) + " has shape " + shape_of(a) + ", expected " + want);
}

MeshArrays mesh_arrays(const py::object& vertices, const py::object& faces) {
  MeshArrays a{CArray<float>::ensure(vertices), CArray<int32_t>::ensure(faces)};
  if (!a.vertices || !a.faces) throw InvalidArgument("vertices and faces must be numeric arrays");
  expect_shape(a.vertices, "vertices", {-1, 3});
  expect_shape(a.faces, "faces", {-1, 3});
  return a;
}

py::array_t<float> copy_vector(const std::vector<float>& v) {
  return copy_array(v.data(), {py::ssize_t(v.size())});
}

std::vector<float> float_vector(const py::object& obj, const char* name) {
  CArray<float> a = CArray<float>::ensure(obj);
  if (!a || a.ndim() != 1) throw InvalidArgument(std::string(name) + " must be a 1-D float array");
  return std::vector<float>(a.data(), a.data() + a.size());
}

CancelFn wrap_cancel(const py::object& f) {
  if (f.is_none()) return nullptr;
  return [f]() {
    py::gil_scoped_acquire gil;
    return bool(py::bool_(f()));
  };
}

ProgressFn wrap_progress(const py::object& f) {
  if (f.is_none()) return nullptr;
  return [f](int64_t done, int64_t total) {
    py::gil_scoped_acquire gil;
    f(done, total);
  };
}

namespace {

// Messages may quote bytes from a hostile file that are not UTF-8: decoded with
// backslash escapes rather than losing the whole message.
void raise_error(PyObject* type, const char* what) {
  PyObject* msg = PyUnicode_DecodeUTF8(what, Py_ssize_t(std::strlen(what)), "backslashreplace");
  PyErr_SetObject(type, msg);
  Py_XDECREF(msg);
}

}  // namespace

void bind_errors(py::module_& m) {
  static py::exception<FormatError> format_error(m, "FormatError", PyExc_ValueError);
  static py::exception<Cancelled> cancelled(m, "Cancelled", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const FormatError& e) {
      raise_error(format_error.ptr(), e.what());
    } catch (const Cancelled& e) {
      raise_error(cancelled.ptr(), e.what());
    } catch (const InvalidArgument& e) {
      raise_error(PyExc_ValueError, e.what());
    }
  });
}

}  // namespace gdpnet::python

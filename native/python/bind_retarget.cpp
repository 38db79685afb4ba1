// gdpnet._native: retargeting onto a character's own shape keys: mouth landmarks and the
// scale-free mouth measures (retarget/mouth_measures.h), and the bounded least-squares
// solver for per-frame key weights (retarget/solver.h).
#include "convert.h"

#include "gdpnet/retarget/mouth_measures.h"
#include "gdpnet/retarget/solver.h"

#include <pybind11/stl.h>

#include <string>
#include <vector>

namespace gdpnet::python {

namespace {

py::array_t<int32_t> int_array(const std::vector<int32_t>& v) { return copy_array(v.data(), {py::ssize_t(v.size())}); }

py::array_t<double> double_array(const std::vector<double>& v) {
  return copy_array(v.data(), {py::ssize_t(v.size())});
}

/// Lip vertex indices from Python integers; InvalidArgument for negative or huge ones.
std::vector<int32_t> lip_indices(const std::vector<int64_t>& lips) {
  std::vector<int32_t> out;
  out.reserve(lips.size());
  for (int64_t i : lips) {
    if (i < 0 || i > INT32_MAX) throw InvalidArgument("lips: vertex index " + std::to_string(i) + " is out of range");
    out.push_back(int32_t(i));
  }
  return out;
}

retarget::MouthLandmarks landmarks(const py::object& rest, const std::vector<int64_t>& lips) {
  const CArray<float> v = array_arg<float>(rest, "rest must be a float array (N, 3)");
  expect_shape(v, "rest", {-1, 3});
  const std::vector<int32_t> idx = lip_indices(lips);
  const MatR<float> V = matrix_of(v);
  py::gil_scoped_release nogil;
  return retarget::mouth_landmarks(V, idx);
}

/// (F, M) measures of displacements (F, N, 3), or (1, M) of one field (N, 3).
py::array_t<float> measure_displacements(const retarget::MouthLandmarks& lm, const py::object& displacement) {
  const CArray<float> d = array_arg<float>(displacement, "displacement must be a float array (F, N, 3) or (N, 3)");
  if (d.ndim() == 2) expect_shape(d, "displacement", {-1, 3});
  else expect_shape(d, "displacement", {-1, -1, 3});
  const int64_t frames = d.ndim() == 2 ? 1 : int64_t(d.shape(0));
  const int64_t n = d.ndim() == 2 ? int64_t(d.shape(0)) : int64_t(d.shape(1));
  MatR<float> out;
  {
    py::gil_scoped_release nogil;
    out = retarget::measure(lm, d.data(), frames, n);
  }
  return copy_matrix(out);
}

py::dict solve_weights(const py::object& effects, const py::object& targets, double smoothness, double ridge,
                       const py::object& measure_weights, int max_sweeps, double tolerance,
                       const py::object& progress, const py::object& cancel, const py::object& frame_weights) {
  const CArray<double> e = array_arg<double>(effects, "effects must be a float array (M, K)");
  expect_shape(e, "effects", {-1, -1});
  const CArray<float> t = array_arg<float>(targets, "targets must be a float array (T, M)");
  expect_shape(t, "targets", {-1, -1});
  retarget::SolveConfig cfg;
  cfg.smoothness = smoothness;
  cfg.ridge = ridge;
  cfg.max_sweeps = max_sweeps;
  cfg.tolerance = tolerance;
  if (!measure_weights.is_none()) {
    const std::vector<float> w = float_vector(measure_weights, "measure_weights");
    cfg.measure_weights.assign(w.begin(), w.end());
  }
  if (!frame_weights.is_none()) {
    const std::vector<float> w = float_vector(frame_weights, "frame_weights");
    cfg.frame_weights.assign(w.begin(), w.end());
  }
  const MatR<double> E = matrix_of(e);
  const MatR<float> B = matrix_of(t);
  const ProgressFn on_progress = wrap_progress(progress);
  const CancelFn on_cancel = wrap_cancel(cancel);
  retarget::SolveResult r;
  {
    py::gil_scoped_release nogil;
    r = retarget::solve_weights(E, B, cfg, on_progress, on_cancel);
  }
  py::dict d;
  d["weights"] = copy_matrix(r.weights);
  d["sweeps"] = r.sweeps;
  d["coarse_sweeps"] = r.coarse_sweeps;
  d["objective"] = r.objective;
  d["converged"] = r.converged;
  return d;
}

}  // namespace

void bind_retarget(py::module_& m) {
  py::list names;
  for (int i = 0; i < retarget::kMeasures; ++i) names.append(retarget::measure_name(i));
  m.attr("MEASURE_NAMES") = names;

  using Landmarks = retarget::MouthLandmarks;
  py::class_<Landmarks> cls(
      m, "MouthLandmarks",
      "Mouth landmarks of a rest mesh in the canonical head frame (y up, face towards +z, x to the "
      "character's left), from mouth_landmarks(). Vertex sets are int32 index arrays, each with weights "
      "summing to 1 (fixed by the rest shape).");
  cls.def_property_readonly(
         "centre", [](const Landmarks& l) { return copy_array(l.centre.data(), {3}); },
         "Mouth centre (3,), in the mesh's unit: x, y half way between the corners, z the lips' mean.")
      .def_property_readonly(
          "width", [](const Landmarks& l) { return l.width; },
          "Rest corner-to-corner mouth width W, in the mesh's unit; every measure is divided by it.");
  struct VertexSet {
    const char* name;
    std::vector<int32_t> Landmarks::*indices;
    const char* weights_name;
    std::vector<double> Landmarks::*weights;
    const char* doc;
  };
  const VertexSet sets[] = {
      {"upper", &Landmarks::upper, "upper_weights", &Landmarks::upper_weights,
       "Central upper-lip vertices (above the line through the corners)."},
      {"lower", &Landmarks::lower, "lower_weights", &Landmarks::lower_weights,
       "Central lower-lip vertices (below the line through the corners)."},
      {"left_corner", &Landmarks::left_corner, "left_weights", &Landmarks::left_weights,
       "Left mouth corner vertices (largest x: the character's left)."},
      {"right_corner", &Landmarks::right_corner, "right_weights", &Landmarks::right_weights,
       "Right mouth corner vertices (smallest x)."},
      {"chin", &Landmarks::chin, "chin_weights", &Landmarks::chin_weights,
       "Chin vertices: the front of the face 0.3 to 1.2 widths below the mouth."},
  };
  for (const VertexSet& v : sets) {
    cls.def_property_readonly(v.name, [f = v.indices](const Landmarks& l) { return int_array(l.*f); }, v.doc);
    cls.def_property_readonly(v.weights_name, [f = v.weights](const Landmarks& l) { return double_array(l.*f); },
                              "Weights (float64, summing to 1) of the vertices of the same name.");
  }
  cls.def("__repr__", [](const Landmarks& l) {
    return "<MouthLandmarks width=" + std::to_string(l.width) + " upper=" + std::to_string(l.upper.size()) +
           " lower=" + std::to_string(l.lower.size()) + " corners=" + std::to_string(l.left_corner.size()) + "+" +
           std::to_string(l.right_corner.size()) + " chin=" + std::to_string(l.chin.size()) + ">";
  });

  m.def("mouth_landmarks", &landmarks, py::arg("rest"), py::arg("lips"),
        "Mouth landmarks of a rest mesh (N, 3) float32 in the canonical head frame (y up, face towards +z, x to "
        "the character's left; any unit) from its lip vertices (any order): the mouth's open boundary loop "
        "(find_mouth_loop) or a group painted over both lips of a closed mouth. ValueError for fewer than 6 lip "
        "vertices, indices out of range, non-finite vertices, lips without width, no lip vertex above or below "
        "the line through the corners, or no chin below the mouth.");
  m.def("measure_displacements", &measure_displacements, py::arg("landmarks"), py::arg("displacement"),
        "Scale-free mouth measures (F, M) float32, in MEASURE_NAMES order, of displacement fields (F, N, 3) "
        "(or (1, M) of one field (N, 3)), each divided by the rest mouth width: lip_gap (upper minus lower lip "
        "d_y: > 0 opens), mouth_width (left minus right corner d_x: > 0 widens), protrusion (lips' mean d_z: > 0 "
        "forward), jaw_drop (-chin d_y), upper_lip_raise (upper lip d_y), lower_lip_drop (-lower lip d_y), "
        "corner_height (corners' mean d_y: > 0 a smile), corner_asymmetry (left minus right corner d_y), "
        "mouth_shift (corners' mean d_x: > 0 to the left). Linear in the displacement.");
  m.def("solve_weights", &solve_weights, py::arg("effects"), py::arg("targets"), py::arg("smoothness") = 0.01,
        py::arg("ridge") = 1e-4, py::arg("measure_weights") = py::none(), py::arg("max_sweeps") = 200,
        py::arg("tolerance") = 1e-4, py::arg("progress") = py::none(), py::arg("cancel") = py::none(),
        py::arg("frame_weights") = py::none(),
        "Per-frame shape-key weights in [0, 1] fitting target measures: minimises sum_t rho_t (sum_m "
        "omega_m (A w_t - b_t)_m^2 + ridge ||w_t||^2) + smoothness sum_t ||w_t - w_{t-1}||^2 with A = "
        "effects (M, K: measure m of key k at weight 1) and b = targets (T, M). measure_weights: omega (M,), "
        "default all 1; frame_weights: rho (T,), each > 0, default all 1. Keys with a (near) zero effect "
        "column keep weight 0. Stops when no weight changes by "
        "tolerance in a sweep (converged) or after max_sweeps. progress(sweep, max_sweeps); cancel() -> True "
        "raises gdpnet.Cancelled. Returns {'weights': (T, K) float32, 'sweeps', 'coarse_sweeps', 'objective', "
        "'converged'}.");
}

}  // namespace gdpnet::python

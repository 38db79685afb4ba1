// gdpnet._native: the MGCN geometry autoencoder (gdpnet/mgcn/mgcn.h) and its mesh
// hierarchy (gdpnet/mgcn/mesh_hierarchy.h).
//
// Frames cross as (F, N, 3) float32. A float32 C-contiguous array (np.memmap
// included) is read in place, chunk by chunk, with the GIL released: a 4.9 GB
// memory-mapped corpus is never copied. Other dtypes/layouts are converted, which
// is refused above 1 GiB (the copy would double the memory).
#include "convert.h"

#include "gdpnet/mgcn/mgcn.h"

#include <pybind11/stl.h>

namespace gdpnet::python {

namespace {

using HierarchyPtr = std::shared_ptr<mesh::MeshHierarchy>;

/// A float32 C-contiguous view of `obj` of `ndim` dimensions, the last of size `last` and
/// (when `second` >= 0) the one before it of size `second`; copies only arrays of another
/// dtype or layout up to 1 GiB.
CArray<float> float_array(const py::object& obj, const char* name, int ndim, py::ssize_t last,
                          py::ssize_t second = -1) {
  const auto in = py::array::ensure(obj);
  if (!in) throw InvalidArgument(std::string(name) + " must be a numeric array");
  if (!py::isinstance<CArray<float>>(in) && in.nbytes() > (py::ssize_t(1) << 30))
    throw InvalidArgument(std::string(name) + " is " + std::to_string(in.nbytes() >> 20) +
                          " MiB and not float32 C-contiguous: converting it would copy it whole; pass "
                          "np.ascontiguousarray(x, dtype=np.float32) or a float32 memmap");
  CArray<float> a = CArray<float>::ensure(in);
  const bool ok = a && a.ndim() == ndim && a.shape(ndim - 1) == last && (second < 0 || a.shape(ndim - 2) == second);
  if (!ok)
    throw InvalidArgument(std::string(name) + " has shape " + shape_of(in) + ", expected " +
                          (ndim == 3 ? "(F, " : "(") + (second < 0 ? std::string("*") : std::to_string(second)) +
                          ", " + std::to_string(last) + ")");
  return a;
}

/// Keeps the arrays of a FrameSource alive.
struct PyFrames {
  CArray<float> data, templates;
  CArray<int32_t> index;
  FrameSource src;
};

/// Frames (F, N, 3), with optional templates ((N, 3) or (T, N, 3)) and template_index (F).
PyFrames frames_of(const MGCN& m, const py::object& frames, const py::object& templates,
                   const py::object& template_index) {
  const py::ssize_t n = m.hierarchy().size(0);
  PyFrames p;
  p.data = float_array(frames, "frames", 3, 3, n);
  p.src.frames = p.data.shape(0);
  p.src.data = p.data.data();
  if (!templates.is_none()) {
    const auto t = py::array::ensure(templates);
    p.templates = float_array(templates, "templates", t && t.ndim() == 2 ? 2 : 3, 3, n);
    p.src.templates = p.templates.data();
    p.src.num_templates = p.templates.ndim() == 2 ? 1 : int(p.templates.shape(0));
  }
  if (!template_index.is_none()) {
    p.index = CArray<int32_t>::ensure(template_index);
    if (!p.index || p.index.ndim() != 1 || p.index.shape(0) != p.src.frames)
      throw InvalidArgument("template_index must be an integer array of shape (" + std::to_string(p.src.frames) + ",)");
    p.src.template_index = p.index.data();
  }
  return p;
}

/// x (N_from, ...) -> S x (N_to, ...) for a level operator of the hierarchy.
py::array_t<float> apply_operator(const mesh::SparseR& S, const py::object& x, const char* what) {
  CArray<float> a = CArray<float>::ensure(x);
  if (!a || a.ndim() < 1 || a.shape(0) != S.cols())
    throw InvalidArgument(std::string(what) + ": x must have " + std::to_string(S.cols()) + " rows (level size)");
  const py::ssize_t cols = a.ndim() == 1 ? 1 : a.size() / a.shape(0);
  std::vector<py::ssize_t> shape(a.shape(), a.shape() + a.ndim());
  shape[0] = S.rows();
  py::array_t<float> out(shape);
  const Eigen::MatrixXd X = CMapR<float>(a.data(), S.cols(), cols).cast<double>();
  MapR<float>(out.mutable_data(), S.rows(), cols) = (S * X).cast<float>();
  return out;
}

const mesh::SparseR& level_operator(const mesh::MeshHierarchy& h, int level, bool up) {
  if (level < 0 || level + 1 >= h.num_levels())
    throw InvalidArgument("level must be in [0, " + std::to_string(h.num_levels() - 1) + ")");
  return up ? h.up[size_t(level)] : h.down[size_t(level)];
}

const mesh::MeshLevel& level_of(const mesh::MeshHierarchy& h, int level) {
  if (level < 0 || level >= h.num_levels())
    throw InvalidArgument("level must be in [0, " + std::to_string(h.num_levels()) + ")");
  return h.levels[size_t(level)];
}

HierarchyPtr make_hierarchy(const py::object& vertices, const py::object& faces, std::vector<double> factors) {
  CArray<float> v = float_array(vertices, "vertices", 2, 3);
  CArray<int32_t> f = CArray<int32_t>::ensure(faces);
  if (!f || f.ndim() != 2 || f.shape(1) != 3) throw InvalidArgument("faces must be an integer array (M, 3)");
  const MatR<double> V = matrix_of(v).cast<double>();
  const MatR<int32_t> F = matrix_of(f);
  mesh::HierarchyConfig hc;
  hc.factors = std::move(factors);
  py::gil_scoped_release nogil;
  return std::make_shared<mesh::MeshHierarchy>(mesh::build_hierarchy(V, F, hc));
}

void bind_hierarchy(py::module_& m) {
  py::class_<mesh::MeshHierarchy, HierarchyPtr>(
      m, "MeshHierarchy",
      "Quadric-decimation hierarchy of a triangle mesh: per-level faces and Laplacians, down-sampling "
      "(vertex selection) and up-sampling (barycentric) operators.")
      .def(py::init(&make_hierarchy), py::arg("vertices"), py::arg("faces"),
           py::arg("factors") = std::vector<double>{4, 4, 4, 4},
           "vertices (N, 3), faces (M, 3); level l+1 targets ceil(N_l / factors[l]) vertices.")
      .def_property_readonly("sizes", &mesh::MeshHierarchy::sizes, "Vertex count of every level.")
      .def_property_readonly("num_levels", &mesh::MeshHierarchy::num_levels)
      .def("vertices", [](const mesh::MeshHierarchy& h, int level) {
             return copy_matrix(MatR<float>(level_of(h, level).V.cast<float>()));
           }, py::arg("level"), "Positions (N_l, 3) of a level.")
      .def("faces", [](const mesh::MeshHierarchy& h, int level) { return copy_matrix(level_of(h, level).F); },
           py::arg("level"), "Triangles (M_l, 3) of a level.")
      .def("kept", [](const mesh::MeshHierarchy& h, int level) {
             level_operator(h, level, false);
             return h.kept[size_t(level)];
           }, py::arg("level"), "Level-l index of every vertex of level l+1.")
      .def("down", [](const mesh::MeshHierarchy& h, const py::object& x, int level) {
             return apply_operator(level_operator(h, level, false), x, "down");
           }, py::arg("x"), py::arg("level"), "x (N_l, ...) -> D_l x (N_{l+1}, ...).")
      .def("up", [](const mesh::MeshHierarchy& h, const py::object& x, int level) {
             return apply_operator(level_operator(h, level, true), x, "up");
           }, py::arg("x"), py::arg("level"), "x (N_{l+1}, ...) -> U_l x (N_l, ...).")
      .def("laplacian", [](const mesh::MeshHierarchy& h, const py::object& x, int level) {
             return apply_operator(level_of(h, level).laplacian, x, "laplacian");
           }, py::arg("x"), py::arg("level"), "x (N_l, ...) -> L~_l x, the rescaled normalised Laplacian.");
}

void bind_mgcn_config(py::module_& m) {
  py::class_<MGCNConfig>(m, "MGCNConfig", "Architecture of the MGCN geometry autoencoder (docs/mgcn.md).")
      .def(py::init<>())
      .def_readwrite("orders", &MGCNConfig::orders)
      .def_readwrite("filters", &MGCNConfig::filters)
      .def_readwrite("latent", &MGCNConfig::latent)
      .def_readwrite("decoder_order", &MGCNConfig::decoder_order)
      .def_readwrite("softmax_fusion", &MGCNConfig::softmax_fusion)
      .def_readwrite("tanh_latent", &MGCNConfig::tanh_latent)
      .def("validate", &MGCNConfig::validate)
      .def("to_json", &MGCNConfig::to_json)
      .def_static("from_json", [](const std::string& s) { return MGCNConfig::from_json(s, "MGCNConfig JSON"); })
      .def("__repr__", [](const MGCNConfig& c) { return "MGCNConfig(" + c.to_json() + ")"; });
}

/// A Python callable taking a dict (epoch, epochs, step, steps_per_epoch, loss,
/// epoch_end, seconds), or None, as a training progress callback.
MGCNProgressFn train_progress(const py::object& progress) {
  if (progress.is_none()) return nullptr;
  return [progress](const MGCNProgress& g) {
    py::gil_scoped_acquire gil;
    progress(py::dict(py::arg("epoch") = g.epoch, py::arg("epochs") = g.epochs, py::arg("step") = g.step,
                      py::arg("steps_per_epoch") = g.steps_per_epoch, py::arg("loss") = g.loss,
                      py::arg("epoch_end") = g.epoch_end, py::arg("seconds") = g.seconds));
  };
}

std::vector<double> train(MGCN& s, const py::object& frames, int epochs, int batch, double lr, uint64_t seed,
                          const py::object& progress, const py::object& cancel, int64_t max_frames, double lr_decay,
                          int threads, const py::object& templates, const py::object& template_index) {
  PyFrames p = frames_of(s, frames, templates, template_index);
  MGCNTrainOptions o;
  o.epochs = epochs;
  o.batch = batch;
  o.learning_rate = lr;
  o.seed = seed;
  o.max_frames = max_frames;
  o.lr_decay = lr_decay;
  o.threads = threads;
  const MGCNProgressFn pf = train_progress(progress);
  const CancelFn cf = wrap_cancel(cancel);
  py::gil_scoped_release nogil;
  return s.train(p.src, o, pf, cf);
}

py::array_t<float> encode(const MGCN& s, const py::object& frames, const py::object& templates,
                          const py::object& template_index, int threads, int chunk, const py::object& progress,
                          const py::object& cancel) {
  PyFrames p = frames_of(s, frames, templates, template_index);
  py::array_t<float> out({py::ssize_t(p.src.frames), py::ssize_t(s.config().latent)});
  const ProgressFn pf = wrap_progress(progress);
  const CancelFn cf = wrap_cancel(cancel);
  float* o = out.mutable_data();
  py::gil_scoped_release nogil;
  s.encode(p.src, o, threads, chunk, pf, cf);
  return out;
}

py::array_t<float> decode(const MGCN& s, const py::object& latents, int threads) {
  CArray<float> r = float_array(latents, "latents", 2, s.config().latent);
  const py::ssize_t F = r.shape(0), N = s.hierarchy().size(0);
  py::array_t<float> out({F, N, py::ssize_t(3)});
  float* o = out.mutable_data();
  py::gil_scoped_release nogil;
  s.decode(F, r.data(), o, threads);
  return out;
}

void bind_mgcn_class(py::module_& m) {
  const MGCNTrainOptions defaults;
  py::class_<MGCN, std::shared_ptr<MGCN>>(m, "MGCN", "MGCN mesh autoencoder: r_hat = encode(displacements).")
      .def(py::init([](const MGCNConfig& c, const HierarchyPtr& h, uint64_t seed) {
             return std::make_shared<MGCN>(c, *h, seed);
           }), py::arg("config"), py::arg("hierarchy"), py::arg("seed") = 0)
      .def(py::init([](const MGCNConfig& c, const py::object& v, const py::object& f, std::vector<double> factors,
                       uint64_t seed) { return std::make_shared<MGCN>(c, *make_hierarchy(v, f, factors), seed); }),
           py::arg("config"), py::arg("template"), py::arg("faces"),
           py::arg("factors") = std::vector<double>{4, 4, 4, 4}, py::arg("seed") = 0,
           "Builds the hierarchy of the template mesh (N, 3) with faces (M, 3).")
      .def_static("load", [](const Path& path) {
            py::gil_scoped_release nogil;
            return std::make_shared<MGCN>(MGCN::load(path.string()));
          }, py::arg("path"), "Strict loader; FormatError naming the file and the problem.")
      .def("save", [](const MGCN& s, const Path& path) {
            py::gil_scoped_release nogil;
            s.save(path.string());
          }, py::arg("path"))
      .def("train", &train,
           py::arg("frames"), py::arg("epochs") = defaults.epochs, py::arg("batch") = defaults.batch,
           py::arg("lr") = defaults.learning_rate, py::arg("seed") = 0, py::arg("progress") = py::none(),
           py::arg("cancel") = py::none(), py::arg("max_frames") = defaults.max_frames,
           py::arg("lr_decay") = defaults.lr_decay, py::arg("threads") = 0,
           py::arg("templates") = py::none(), py::arg("template_index") = py::none(),
           "Adam on (F, N, 3) displacements (or vertices with templates); returns the mean loss of every epoch.")
      .def("encode", &encode,
           py::arg("frames"), py::arg("templates") = py::none(), py::arg("template_index") = py::none(),
           py::arg("threads") = 0, py::arg("chunk") = 8, py::arg("progress") = py::none(),
           py::arg("cancel") = py::none(), "r_hat (F, latent) float32 of (F, N, 3) frames, in chunks.")
      .def("decode", &decode, py::arg("latents"), py::arg("threads") = 0,
           "Displacements (F, N, 3) from latents (F, latent).")
      .def_property_readonly("config", &MGCN::config)
      .def_property_readonly("hierarchy",
                             [](const MGCN& s) { return std::make_shared<mesh::MeshHierarchy>(s.hierarchy()); })
      .def_property_readonly("num_vertices", [](const MGCN& s) { return s.hierarchy().size(0); })
      .def_property_readonly("latent", [](const MGCN& s) { return s.config().latent; })
      .def_property_readonly("parameter_count", [](const MGCN& s) {
        int64_t n = 0;
        for (const auto& t : MGCNLayout(s.config(), s.hierarchy().sizes()).tensors()) n += t.size;
        return n;
      })
      .def_property_readonly("fusion_weights", &MGCN::fusion_weights)
      .def_property_readonly("norm_scale", &MGCN::norm_scale)
      .def_property_readonly("normalised", &MGCN::normalised)
      .def_property_readonly("steps", &MGCN::steps);
}

}  // namespace

void bind_mgcn(py::module_& m) {
  bind_hierarchy(m);
  bind_mgcn_config(m);
  bind_mgcn_class(m);
}

}  // namespace gdpnet::python

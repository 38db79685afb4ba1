// gdpnet._native: Constraint, ModelConfig, TrainConfig and Model (files, parameters,
// styles, predict).
#include "convert.h"

#include "gdpnet/model/model.h"

#include <pybind11/stl.h>

namespace gdpnet::python {

namespace {

/// The style argument: None (the mean style: equal weights over the identities), an
/// identity index, an identity name, or weights over the identities.
std::vector<float> resolve_style(const Model& m, const py::object& style) {
  if (style.is_none()) return m.mean_style();
  if (py::isinstance<py::bool_>(style)) throw InvalidArgument("style must be an index, a name or weights, not a bool");
  if (py::isinstance<py::int_>(style)) return m.style_from_index(style.cast<int>());
  if (py::isinstance<py::str>(style)) return m.style_from_name(style.cast<std::string>());
  CArray<float> w = array_arg<float>(style, "style must be an identity index, an identity name or a weight array");
  expect_shape(w, "style weights", {m.config().num_identities});
  return m.normalize_style(std::vector<float>(w.data(), w.data() + w.size()));
}

/// Feature windows (F, W, D) of the model's window and feature size.
CArray<float> checked_features(const Model& m, const py::object& f) {
  CArray<float> a = array_arg<float>(f, "features must be a float array of shape (F, W, D)");
  expect_shape(a, "features", {-1, m.config().window, m.config().feature_dim});
  return a;
}

/// A template (N, 3) of the model's vertex count.
CArray<float> checked_template(const Model& m, const py::object& template_vertices) {
  CArray<float> t = array_arg<float>(template_vertices, "template must be a float array of shape (N, 3)");
  const int n = m.config().num_vertices;
  if (t.ndim() == 2 && t.shape(0) != n)
    throw InvalidArgument("template has " + std::to_string(t.shape(0)) + " vertices but the model was trained for " +
                          std::to_string(n));
  expect_shape(t, "template", {n, 3});
  return t;
}

PredictOptions predict_options(int threads, int64_t chunk_frames, const py::object& progress,
                               const py::object& cancel) {
  PredictOptions opt;
  opt.threads = threads;
  opt.chunk_frames = chunk_frames;
  opt.progress = wrap_progress(progress);
  opt.cancel = wrap_cancel(cancel);
  return opt;
}

/// features (F, W, D) -> coefficients (F, K).
py::array_t<float> predict_coefficients(const Model& s, const py::object& features, const py::object& style,
                                        int threads, int64_t chunk_frames, const py::object& progress,
                                        const py::object& cancel) {
  CArray<float> f = checked_features(s, features);
  const auto w = resolve_style(s, style);
  const int64_t F = f.shape(0);
  py::array_t<float> out({py::ssize_t(F), py::ssize_t(s.config().num_coeffs)});
  const PredictOptions opt = predict_options(threads, chunk_frames, progress, cancel);
  float* o = out.mutable_data();
  py::gil_scoped_release nogil;
  s.predict_coefficients(F, f.data(), w.data(), o, opt);
  return out;
}

/// features (F, W, D), template (N, 3) -> vertices (F, N, 3).
py::array_t<float> predict_vertices(const Model& s, const py::object& features, const py::object& template_vertices,
                                    const py::object& style, int threads, int64_t chunk_frames,
                                    const py::object& progress, const py::object& cancel) {
  CArray<float> f = checked_features(s, features);
  CArray<float> t = checked_template(s, template_vertices);
  const auto w = resolve_style(s, style);
  const int64_t F = f.shape(0);
  py::array_t<float> out({py::ssize_t(F), py::ssize_t(s.config().num_vertices), py::ssize_t(3)});
  const PredictOptions opt = predict_options(threads, chunk_frames, progress, cancel);
  float* o = out.mutable_data();
  py::gil_scoped_release nogil;
  s.predict_vertices(F, f.data(), w.data(), t.data(), o, opt);
  return out;
}

/// Copies of every parameter tensor, by name.
py::dict parameters(const Model& s) {
  py::dict d;
  for (int i : s.layout().present()) {
    const ParamInfo& p = s.layout()[i];
    const std::vector<py::ssize_t> shape(p.shape.begin(), p.shape.end());
    d[py::str(p.name)] = copy_array(s.params().data() + p.offset, shape);
  }
  return d;
}

void bind_configs(py::module_& m) {
  py::enum_<Constraint>(m, "Constraint")
      .value("NONE", Constraint::None)
      .value("HUBER", Constraint::Huber)
      .value("HSIC", Constraint::HSIC)
      .value("NORMALIZED_HSIC", Constraint::NormalizedHSIC);
  m.def("parse_constraint", &parse_constraint, "'none', 'huber', 'hsic' or 'nhsic' -> Constraint");

  py::class_<ModelConfig>(m, "ModelConfig", "Network architecture (docs/spec.md §2); paper defaults.")
      .def(py::init<>())
      .def_readwrite("num_vertices", &ModelConfig::num_vertices)
      .def_readwrite("window", &ModelConfig::window)
      .def_readwrite("feature_dim", &ModelConfig::feature_dim)
      .def_readwrite("num_identities", &ModelConfig::num_identities)
      .def_readwrite("filters", &ModelConfig::filters)
      .def_readwrite("latent", &ModelConfig::latent)
      .def_readwrite("decoder_hidden", &ModelConfig::decoder_hidden)
      .def_readwrite("num_coeffs", &ModelConfig::num_coeffs)
      .def_readwrite("dense", &ModelConfig::dense)
      .def_readwrite("attention", &ModelConfig::attention)
      .def_readwrite("feature_type", &ModelConfig::feature_type)
      .def_readwrite("fps", &ModelConfig::fps)
      .def("validate", &ModelConfig::validate)
      .def("to_json", [](const ModelConfig& c) { return model_config_to_json(c); })
      .def_static("from_json", [](const std::string& s) { return model_config_from_json(s, "ModelConfig JSON"); })
      .def("__repr__", [](const ModelConfig& c) { return "ModelConfig(" + model_config_to_json(c) + ")"; });

  py::class_<TrainConfig>(m, "TrainConfig", "Training hyper-parameters (docs/spec.md §4); paper defaults.")
      .def(py::init<>())
      .def_readwrite("constraint", &TrainConfig::constraint)
      .def_readwrite("lambda1", &TrainConfig::lambda1)
      .def_readwrite("lambda2", &TrainConfig::lambda2)
      .def_readwrite("huber_xi", &TrainConfig::huber_xi)
      .def_readwrite("learning_rate", &TrainConfig::learning_rate)
      .def_readwrite("beta1", &TrainConfig::beta1)
      .def_readwrite("beta2", &TrainConfig::beta2)
      .def_readwrite("adam_eps", &TrainConfig::adam_eps)
      .def_readwrite("adam_eps_relative", &TrainConfig::adam_eps_relative)
      .def_readwrite("pairs_per_batch", &TrainConfig::pairs_per_batch)
      .def_readwrite("epochs", &TrainConfig::epochs)
      .def_readwrite("seed", &TrainConfig::seed)
      .def_readwrite("threads", &TrainConfig::threads)
      .def_readwrite("progress_every", &TrainConfig::progress_every)
      .def_property("checkpoint_path", [](const TrainConfig& c) { return path_str(c.checkpoint_path); },
                    [](TrainConfig& c, const Path& p) { c.checkpoint_path = p.string(); })
      .def_readwrite("checkpoint_every_steps", &TrainConfig::checkpoint_every_steps)
      .def_readwrite("augment_probability", &TrainConfig::augment_probability)
      .def_readwrite("augment_copies", &TrainConfig::augment_copies)
      .def_readwrite("lip_weight", &TrainConfig::lip_weight)
      .def_readwrite("lip_vertices", &TrainConfig::lip_vertices)
      .def("validate", &TrainConfig::validate)
      .def("to_json", [](const TrainConfig& c) { return train_config_to_json(c); })
      .def("__repr__", [](const TrainConfig& c) { return "TrainConfig(" + train_config_to_json(c) + ")"; });
}

void bind_model_class(py::module_& m) {
  py::class_<Model, std::shared_ptr<Model>>(m, "Model", "A trained GDPnet (immutable; thread-safe predict).")
      .def_static("load", [](const Path& path) {
            py::gil_scoped_release nogil;
            return std::make_shared<Model>(Model::load(path.string()));
          }, py::arg("path"), "Loads and validates a model file; raises FormatError naming the problem.")
      .def("save", [](const Model& self, const Path& path) {
            py::gil_scoped_release nogil;
            self.save(path.string());
          }, py::arg("path"), "Writes the model atomically.")
      .def_property_readonly("config", &Model::config)
      .def_property_readonly("identity_names", &Model::identity_names)
      .def_property_readonly("feature_type", [](const Model& s) { return s.config().feature_type; })
      .def_property_readonly("fps", [](const Model& s) { return s.config().fps; })
      .def_property_readonly("num_vertices", [](const Model& s) { return s.config().num_vertices; })
      .def_property_readonly("metadata", &Model::extra_metadata)
      .def_property_readonly("feature_mean", [](const Model& s) {
            return copy_array(s.feature_norm().mean.data(), {py::ssize_t(s.config().feature_dim)}); })
      .def_property_readonly("feature_std", [](const Model& s) {
            return copy_array(s.feature_norm().std.data(), {py::ssize_t(s.config().feature_dim)}); })
      .def_property_readonly("basis", [](const Model& s) {
            return copy_array(s.basis(), {3 * py::ssize_t(s.config().num_vertices), s.config().num_coeffs}); },
          "(3N, K) final-layer weight: vertices = template + bias + basis @ c")
      .def_property_readonly("bias", [](const Model& s) {
            return copy_array(s.bias(), {3 * py::ssize_t(s.config().num_vertices)}); }, "(3N,) final-layer bias")
      .def("parameters", &parameters, "Copies of every parameter tensor by name.")
      .def("style", [](const Model& s, const py::object& style) { return copy_vector(resolve_style(s, style)); },
          py::arg("style"),
          "Style weights (S,) for an index, a name or a weight array; None: the mean style (equal weights).")
      .def("predict_coefficients", &predict_coefficients,
          py::arg("features"), py::arg("style") = py::none(), py::arg("threads") = 0,
          py::arg("chunk_frames") = 512, py::arg("progress") = py::none(), py::arg("cancel") = py::none(),
          "features (F, W, D) -> coefficients (F, K); needs no per-frame vertex buffer. "
          "style None: the mean style.")
      .def("predict", &predict_vertices,
          py::arg("features"), py::arg("template"), py::arg("style") = py::none(), py::arg("threads") = 0,
          py::arg("chunk_frames") = 512, py::arg("progress") = py::none(), py::arg("cancel") = py::none(),
          "features (F, W, D), template (N, 3) -> vertices (F, N, 3). style None: the mean style.");
}

}  // namespace

void bind_model(py::module_& m) {
  m.attr("MODEL_FORMAT_VERSION") = kModelFormatVersion;
  bind_configs(m);
  bind_model_class(m);
}

}  // namespace gdpnet::python

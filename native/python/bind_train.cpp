// gdpnet._native: apply_variant, Trainer (NumPy data dicts, progress dicts, history) and
// the bounded-memory PCA.
#include "convert.h"

#include "gdpnet/model/pca.h"
#include "gdpnet/model/trainer.h"

#include <pybind11/stl.h>

#include <memory>
#include <set>

namespace gdpnet::python {

namespace {

/// NumPy arrays of one data split, kept alive while C++ uses the TrainData view.
struct PyData {
  CArray<float> features, vertices, templates, rhat, augmented;
  CArray<int32_t> template_index, identity;
  CArray<uint8_t> sequence_start;
  bool has_rhat = false, has_starts = false, has_augmented = false;  // a default array_t is an empty array, not null
  int copies = 1;  // degraded copies in `augmented` ((K, F, W, D); 1 for (F, W, D))
  TrainData view;
};

/// Throws InvalidArgument naming a key of `d` that make_data does not know.
void check_keys(const py::dict& d, const std::string& what) {
  static const std::set<std::string> known{"features", "vertices", "templates", "template_index",
                                           "identity", "sequence_start", "rhat", "features_augmented"};
  for (auto item : d) {
    const std::string k = py::str(item.first);
    if (!known.count(k)) throw InvalidArgument(what + ": unknown key '" + k + "'");
  }
}

/// features_augmented: (K, F, W, D) K degraded copies, or (F, W, D) one.
void take_augmented(PyData& p, const ModelConfig& c, const py::object& fa, py::ssize_t F, const std::string& w) {
  p.augmented = CArray<float>::ensure(fa);
  p.has_augmented = bool(p.augmented);
  if (!p.has_augmented) throw InvalidArgument(w + ": features_augmented must be a float array");
  if (p.augmented.ndim() != 4) {
    expect_shape(p.augmented, (w + " features_augmented").c_str(), {F, c.window, c.feature_dim});
    return;
  }
  expect_shape(p.augmented, (w + " features_augmented").c_str(), {-1, F, c.window, c.feature_dim});
  p.copies = int(p.augmented.shape(0));
  if (p.copies < 1 || p.copies > 255)
    throw InvalidArgument(w + ": features_augmented must hold 1 to 255 copies, got " + std::to_string(p.copies));
}

void fill_view(PyData& p, py::ssize_t F) {
  p.view.frames = F;
  p.view.features = p.features.data();
  p.view.vertices = p.vertices.data();
  p.view.num_templates = int(p.templates.shape(0));
  p.view.templates = p.templates.data();
  p.view.template_index = p.template_index.data();
  p.view.identity = p.identity.data();
  p.view.sequence_start = p.has_starts ? p.sequence_start.data() : nullptr;
  p.view.rhat = p.has_rhat ? p.rhat.data() : nullptr;
  p.view.features_augmented = p.has_augmented ? p.augmented.data() : nullptr;
  p.view.augmented_copies = p.copies;
}

/// A data dict (features, vertices, templates, template_index, identity; optional
/// sequence_start, rhat, features_augmented) checked against the model's sizes.
PyData make_data(const ModelConfig& c, const py::dict& d, const char* what) {
  const std::string w = what;
  auto get = [&](const char* key, bool required) -> py::object {
    if (d.contains(key) && !d[key].is_none()) return d[key];
    if (required) throw InvalidArgument(w + ": '" + key + "' is missing");
    return py::none();
  };
  check_keys(d, w);
  PyData p;
  p.features = CArray<float>::ensure(get("features", true));
  p.vertices = CArray<float>::ensure(get("vertices", true));
  p.templates = CArray<float>::ensure(get("templates", true));
  p.template_index = CArray<int32_t>::ensure(get("template_index", true));
  p.identity = CArray<int32_t>::ensure(get("identity", true));
  if (!p.features || !p.vertices || !p.templates || !p.template_index || !p.identity)
    throw InvalidArgument(w + ": arrays must be numeric");
  const py::ssize_t F = p.features.ndim() > 0 ? p.features.shape(0) : 0;
  expect_shape(p.features, (w + " features").c_str(), {F, c.window, c.feature_dim});
  expect_shape(p.vertices, (w + " vertices").c_str(), {F, c.num_vertices, 3});
  expect_shape(p.templates, (w + " templates").c_str(), {-1, c.num_vertices, 3});
  expect_shape(p.template_index, (w + " template_index").c_str(), {F});
  expect_shape(p.identity, (w + " identity").c_str(), {F});
  const py::object ss = get("sequence_start", false);
  if (!ss.is_none()) {
    p.sequence_start = CArray<uint8_t>::ensure(ss);
    p.has_starts = bool(p.sequence_start);
    expect_shape(p.sequence_start, (w + " sequence_start").c_str(), {F});
  }
  const py::object rh = get("rhat", false);
  if (!rh.is_none()) {
    p.rhat = CArray<float>::ensure(rh);
    p.has_rhat = bool(p.rhat);
    expect_shape(p.rhat, (w + " rhat").c_str(), {F, c.latent});
  }
  const py::object fa = get("features_augmented", false);
  if (!fa.is_none()) take_augmented(p, c, fa, F, w);
  fill_view(p, F);
  return p;
}

/// A loss that is < 0 when not computed: None then.
py::object optional_loss(double v) {
  return v < 0 ? py::object(py::none()) : py::object(py::float_(v));
}

/// d["loss"], d["position"], d["velocity"], d["constraint"], in that order.
void add_loss_terms(py::dict& d, double loss, double position, double velocity, double constraint) {
  d["loss"] = loss;
  d["position"] = position;
  d["velocity"] = velocity;
  d["constraint"] = constraint;
}

py::dict stats_dict(const EpochStats& s) {
  py::dict d;
  d["epoch"] = s.epoch;
  add_loss_terms(d, s.loss, s.position, s.velocity, s.constraint);
  d["val_loss"] = optional_loss(s.val_loss);
  d["val_position"] = optional_loss(s.val_position);
  d["val_velocity"] = optional_loss(s.val_velocity);
  d["seconds"] = s.seconds;
  return d;
}

py::dict progress_dict(const TrainProgress& p) {
  py::dict d;
  d["epoch"] = p.epoch;
  d["epochs"] = p.epochs;
  d["step"] = p.step;
  d["steps_per_epoch"] = p.steps_per_epoch;
  d["global_step"] = p.global_step;
  add_loss_terms(d, p.loss, p.position, p.velocity, p.constraint);
  d["val_loss"] = optional_loss(p.val_loss);
  d["epoch_end"] = p.epoch_end;
  d["seconds"] = p.seconds;
  return d;
}

void initialize(Trainer& t, const py::dict& data, int pca_power_iterations, const py::object& cancel) {
  PyData d = make_data(t.model_config(), data, "training data");
  PcaConfig pc;
  pc.power_iterations = pca_power_iterations;
  auto c = wrap_cancel(cancel);
  py::gil_scoped_release nogil;
  t.initialize(d.view, pc, c);
}

bool run(Trainer& t, const py::dict& data, const py::object& validation, const py::object& progress,
         const py::object& cancel) {
  PyData d = make_data(t.model_config(), data, "training data");
  std::unique_ptr<PyData> v;
  if (!validation.is_none())
    v = std::make_unique<PyData>(make_data(t.model_config(), validation.cast<py::dict>(), "validation data"));
  TrainProgressFn pf;
  if (!progress.is_none())
    pf = [progress](const TrainProgress& p) {
      py::gil_scoped_acquire gil;
      progress(progress_dict(p));
    };
  auto c = wrap_cancel(cancel);
  py::gil_scoped_release nogil;
  return t.run(d.view, v ? &v->view : nullptr, pf, c);
}

py::dict step(Trainer& t, const py::dict& data, const py::object& frames) {
  PyData d = make_data(t.model_config(), data, "training data");
  CArray<int64_t> idx = CArray<int64_t>::ensure(frames);
  if (!idx || idx.ndim() != 1 || idx.shape(0) < 1)
    throw InvalidArgument("frames must be a 1-D array of current-frame indices");
  LossTerms l;
  {
    py::gil_scoped_release nogil;
    l = t.step(d.view, idx.data(), int(idx.shape(0)));
  }
  py::dict out;
  add_loss_terms(out, l.total, l.position, l.velocity, l.constraint);
  return out;
}

py::dict evaluate(const Trainer& t, const py::dict& data) {
  PyData d = make_data(t.model_config(), data, "evaluation data");
  EpochStats s;
  {
    py::gil_scoped_release nogil;
    s = t.evaluate(d.view);
  }
  return stats_dict(s);
}

void bind_trainer(py::module_& m) {
  py::class_<Trainer>(m, "Trainer", "Trains GDPnet on NumPy arrays (see gdpnet.train for a one-call form).")
      .def(py::init<ModelConfig, TrainConfig, std::vector<std::string>>(), py::arg("model_config"),
           py::arg("train_config"), py::arg("identity_names"))
      .def_static("resume", [](const Path& path, int epochs) {
            py::gil_scoped_release nogil;
            return Trainer::resume(path.string(), epochs);
          }, py::arg("checkpoint"), py::arg("epochs") = 0,
          "Reopens a checkpoint; epochs > 0 changes the total number of epochs.")
      .def("initialize", &initialize,
          py::arg("data"), py::arg("pca_power_iterations") = 2, py::arg("cancel") = py::none(),
          "Feature statistics, PCA-initialised output layer and seeded weights from the training data.")
      .def("run", &run,
          py::arg("data"), py::arg("validation") = py::none(), py::arg("progress") = py::none(),
          py::arg("cancel") = py::none(),
          "Trains to the configured epochs; returns False when cancelled (a checkpoint is written "
          "when checkpoint_path is set).")
      .def("step", &step, py::arg("data"), py::arg("frames"), "One Adam step on the pairs ending at `frames`.")
      .def("evaluate", &evaluate, py::arg("data"), "Validation loss (position + lambda2 velocity) over all frames.")
      .def("model", [](const Trainer& t) { return std::make_shared<Model>(t.model()); })
      .def("save_checkpoint", [](const Trainer& t, const Path& p) {
            py::gil_scoped_release nogil;
            t.save_checkpoint(p.string());
          }, py::arg("path"))
      .def_property_readonly("history", [](const Trainer& t) {
            py::list l;
            for (const auto& h : t.history()) l.append(stats_dict(h));
            return l;
          })
      .def_property_readonly("epoch", &Trainer::epoch)
      .def_property_readonly("global_step", &Trainer::global_step)
      .def_property_readonly("model_config", &Trainer::model_config)
      .def_property_readonly("train_config", &Trainer::train_config)
      .def("steps_per_epoch", &Trainer::steps_per_epoch, py::arg("frames"))
      .def_property_readonly("data_scale", &Trainer::data_scale,
                             "mean squared displacement of the training frames from their templates")
      .def_property_readonly("effective_adam_eps", &Trainer::effective_adam_eps,
                             "the eps Adam adds (adam_eps * data_scale when adam_eps_relative)")
      .def("parameters_flat", [](const Trainer& t) {
            return copy_array(t.params().data(), {py::ssize_t(t.params().size())}); },
          "The flat parameter buffer (for exact comparisons).");
}

/// Top principal components of the rows of a 2-D array -> {components, mean,
/// singular_values, randomized}.
py::dict pca(const py::object& data, int components, int power_iterations, bool force_randomized, uint64_t seed) {
  CArray<float> x = CArray<float>::ensure(data);
  if (!x || x.ndim() != 2) throw InvalidArgument("data must be a 2-D float array");
  const int64_t rows = x.shape(0), dim = x.shape(1);
  const float* p = x.data();
  PcaConfig cfg;
  cfg.components = components;
  cfg.power_iterations = power_iterations;
  cfg.force_randomized = force_randomized;
  cfg.seed = seed;
  PcaResult r;
  {
    py::gil_scoped_release nogil;
    r = pca_top_components(rows, dim, [&](int64_t b, int64_t n, float* out) {
          std::copy(p + b * dim, p + (b + n) * dim, out);
        }, cfg);
  }
  py::dict d;
  d["components"] = copy_array(r.components.data(), {py::ssize_t(r.components.rows()), py::ssize_t(dim)});
  d["mean"] = copy_array(r.mean.data(), {py::ssize_t(dim)});
  std::vector<float> sv(r.singular_values.data(), r.singular_values.data() + r.singular_values.size());
  d["singular_values"] = copy_vector(sv);
  d["randomized"] = r.randomized;
  return d;
}

}  // namespace

void bind_train(py::module_& m) {
  m.def("apply_variant", [](const std::string& v, ModelConfig& mc, TrainConfig& tc) {
        if (v.size() != 1) throw InvalidArgument("variant must be one letter a-f, got '" + v + "'");
        apply_variant(v[0], mc, tc);
      }, py::arg("variant"), py::arg("model_config"), py::arg("train_config"),
      "Sets dense/attention/constraint for the paper's ablation variant a-f (in place).");
  bind_trainer(m);
  m.def("pca", &pca, py::arg("data"), py::arg("components") = 50, py::arg("power_iterations") = 2,
        py::arg("force_randomized") = false, py::arg("seed") = 0,
        "Top principal components of the rows of a 2-D array (bounded-memory algorithm).");
}

}  // namespace gdpnet::python

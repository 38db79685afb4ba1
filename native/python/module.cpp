// pybind11 bindings: gdpnet._native. NumPy arrays cross without copies where their
// dtype and layout already match (float32 / int32 / uint8, C-contiguous); long calls
// release the GIL; Python callables serve as progress and cancel callbacks; C++ errors
// arrive as ValueError (bad arguments), gdpnet.FormatError (a ValueError: bad files),
// gdpnet.Cancelled (a RuntimeError) or RuntimeError with their message.
#include "gdpnet/synth/articulation.h"
#include "gdpnet/io/audio.h"
#include "gdpnet/synth/mouth_rig.h"
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/io/features.h"
#include "gdpnet/io/mesh.h"
#include "gdpnet/synth/speech.h"
#include "gdpnet/model/model.h"
#include "gdpnet/model/pca.h"
#include "gdpnet/model/trainer.h"

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstring>
#include <pybind11/stl.h>

#include <omp.h>

namespace py = pybind11;
using namespace gdpnet;

namespace {

template <typename T>
using CArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

/// Checks `a` has `dims` dimensions and the given sizes (-1: any); throws ValueError.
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

/// Wraps a Python callable (or None) as a C++ callback that takes the GIL to run it.
CancelFn wrap_cancel(const py::object& f) {
  if (f.is_none()) return nullptr;
  return [f]() {
    py::gil_scoped_acquire gil;
    return bool(py::bool_(f()));
  };
}

// Messages may quote bytes from a hostile file that are not UTF-8: decode them with
// backslash escapes rather than losing the whole message.
void raise_error(PyObject* type, const char* what) {
  PyObject* msg = PyUnicode_DecodeUTF8(what, Py_ssize_t(std::strlen(what)), "backslashreplace");
  PyErr_SetObject(type, msg);
  Py_XDECREF(msg);
}

ProgressFn wrap_progress(const py::object& f) {
  if (f.is_none()) return nullptr;
  return [f](int64_t done, int64_t total) {
    py::gil_scoped_acquire gil;
    f(done, total);
  };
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

/// The style argument: an identity index, an identity name, or weights over identities.
std::vector<float> resolve_style(const Model& m, const py::object& style) {
  if (style.is_none()) return m.style_from_index(0);
  if (py::isinstance<py::bool_>(style)) throw InvalidArgument("style must be an index, a name or weights, not a bool");
  if (py::isinstance<py::int_>(style)) return m.style_from_index(style.cast<int>());
  if (py::isinstance<py::str>(style)) return m.style_from_name(style.cast<std::string>());
  CArray<float> w = CArray<float>::ensure(style);
  if (!w) throw InvalidArgument("style must be an identity index, an identity name or a weight array");
  expect_shape(w, "style weights", {m.config().num_identities});
  return m.normalize_style(std::vector<float>(w.data(), w.data() + w.size()));
}

CArray<float> checked_features(const Model& m, const py::object& f) {
  CArray<float> a = CArray<float>::ensure(f);
  if (!a) throw InvalidArgument("features must be a float array of shape (F, W, D)");
  expect_shape(a, "features", {-1, m.config().window, m.config().feature_dim});
  return a;
}

/// Numpy arrays of one data split, kept alive while C++ uses the TrainData view.
struct PyData {
  CArray<float> features, vertices, templates, rhat, augmented;
  CArray<int32_t> template_index, identity;
  CArray<uint8_t> sequence_start;
  bool has_rhat = false, has_starts = false, has_augmented = false;  // a default array_t is an empty array, not null
  int copies = 1;  // degraded copies in `augmented` ((K, F, W, D); 1 for (F, W, D))
  TrainData view;
};

PyData make_data(const ModelConfig& c, const py::dict& d, const char* what) {
  auto get = [&](const char* key, bool required) -> py::object {
    if (d.contains(key) && !d[key].is_none()) return d[key];
    if (required) throw InvalidArgument(std::string(what) + ": '" + key + "' is missing");
    return py::none();
  };
  for (auto item : d) {
    const std::string k = py::str(item.first);
    static const std::set<std::string> known{"features", "vertices", "templates", "template_index",
                                             "identity", "sequence_start", "rhat",
                                             "features_augmented"};
    if (!known.count(k)) throw InvalidArgument(std::string(what) + ": unknown key '" + k + "'");
  }
  PyData p;
  p.features = CArray<float>::ensure(get("features", true));
  p.vertices = CArray<float>::ensure(get("vertices", true));
  p.templates = CArray<float>::ensure(get("templates", true));
  p.template_index = CArray<int32_t>::ensure(get("template_index", true));
  p.identity = CArray<int32_t>::ensure(get("identity", true));
  if (!p.features || !p.vertices || !p.templates || !p.template_index || !p.identity)
    throw InvalidArgument(std::string(what) + ": arrays must be numeric");
  const py::ssize_t F = p.features.ndim() > 0 ? p.features.shape(0) : 0;
  const std::string w = what;
  expect_shape(p.features, (w + " features").c_str(), {F, c.window, c.feature_dim});
  expect_shape(p.vertices, (w + " vertices").c_str(), {F, c.num_vertices, 3});
  expect_shape(p.templates, (w + " templates").c_str(), {-1, c.num_vertices, 3});
  expect_shape(p.template_index, (w + " template_index").c_str(), {F});
  expect_shape(p.identity, (w + " identity").c_str(), {F});
  py::object ss = get("sequence_start", false);
  if (!ss.is_none()) {
    p.sequence_start = CArray<uint8_t>::ensure(ss);
    p.has_starts = bool(p.sequence_start);
    expect_shape(p.sequence_start, (w + " sequence_start").c_str(), {F});
  }
  py::object rh = get("rhat", false);
  if (!rh.is_none()) {
    p.rhat = CArray<float>::ensure(rh);
    p.has_rhat = bool(p.rhat);
    expect_shape(p.rhat, (w + " rhat").c_str(), {F, c.latent});
  }
  py::object fa = get("features_augmented", false);
  if (!fa.is_none()) {
    p.augmented = CArray<float>::ensure(fa);
    p.has_augmented = bool(p.augmented);
    if (!p.has_augmented) throw InvalidArgument(w + ": features_augmented must be a float array");
    if (p.augmented.ndim() == 4) {  // (K, F, W, D): K degraded copies
      expect_shape(p.augmented, (w + " features_augmented").c_str(), {-1, F, c.window, c.feature_dim});
      p.copies = int(p.augmented.shape(0));
      if (p.copies < 1 || p.copies > 255)
        throw InvalidArgument(w + ": features_augmented must hold 1 to 255 copies, got " + std::to_string(p.copies));
    } else {
      expect_shape(p.augmented, (w + " features_augmented").c_str(), {F, c.window, c.feature_dim});
    }
  }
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
  return p;
}

py::dict stats_dict(const EpochStats& s) {
  py::dict d;
  d["epoch"] = s.epoch;
  d["loss"] = s.loss;
  d["position"] = s.position;
  d["velocity"] = s.velocity;
  d["constraint"] = s.constraint;
  d["val_loss"] = s.val_loss < 0 ? py::object(py::none()) : py::object(py::float_(s.val_loss));
  d["val_position"] = s.val_position < 0 ? py::object(py::none()) : py::object(py::float_(s.val_position));
  d["val_velocity"] = s.val_velocity < 0 ? py::object(py::none()) : py::object(py::float_(s.val_velocity));
  d["seconds"] = s.seconds;
  return d;
}

/// A float32 array that owns a copy of `n` values, shaped `shape`.
py::array_t<float> copy_array(const float* data, std::vector<py::ssize_t> shape) {
  py::array_t<float> a(shape);
  std::copy(data, data + a.size(), a.mutable_data());
  return a;
}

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

void register_mgcn(py::module_& m);  // native/python/mgcn_bindings.cpp

PYBIND11_MODULE(_native, m) {
  m.doc() = "GDPnet native core (C++): network, training, inference, model files.";
  m.attr("__version__") = GDPNET_VERSION;
  m.attr("build_info") = build_info();
  m.attr("MODEL_FORMAT_VERSION") = kModelFormatVersion;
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

  py::enum_<Constraint>(m, "Constraint")
      .value("NONE", Constraint::None)
      .value("HUBER", Constraint::Huber)
      .value("HSIC", Constraint::HSIC)
      .value("NORMALIZED_HSIC", Constraint::NormalizedHSIC);
  m.def("parse_constraint", &parse_constraint, "'none', 'huber', 'hsic' or 'nhsic' -> Constraint");

  py::class_<ModelConfig>(m, "ModelConfig", "Network architecture (SPEC section 2); paper defaults.")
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

  py::class_<TrainConfig>(m, "TrainConfig", "Training hyper-parameters (SPEC section 4); paper defaults.")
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
      .def_readwrite("checkpoint_path", &TrainConfig::checkpoint_path)
      .def_readwrite("checkpoint_every_steps", &TrainConfig::checkpoint_every_steps)
      .def_readwrite("augment_probability", &TrainConfig::augment_probability)
      .def_readwrite("augment_copies", &TrainConfig::augment_copies)
      .def("validate", &TrainConfig::validate)
      .def("to_json", [](const TrainConfig& c) { return train_config_to_json(c); })
      .def("__repr__", [](const TrainConfig& c) { return "TrainConfig(" + train_config_to_json(c) + ")"; });

  m.def("apply_variant", [](const std::string& v, ModelConfig& mc, TrainConfig& tc) {
        if (v.size() != 1) throw InvalidArgument("variant must be one letter a-f, got '" + v + "'");
        apply_variant(v[0], mc, tc);
      }, py::arg("variant"), py::arg("model_config"), py::arg("train_config"),
      "Sets dense/attention/constraint for the paper's ablation variant a-f (in place).");

  py::class_<Model, std::shared_ptr<Model>>(m, "Model", "A trained GDPnet (immutable; thread-safe predict).")
      .def_static("load", [](const std::string& path) {
            py::gil_scoped_release nogil;
            return std::make_shared<Model>(Model::load(path));
          }, py::arg("path"), "Loads and validates a model file; raises FormatError naming the problem.")
      .def("save", [](const Model& self, const std::string& path) {
            py::gil_scoped_release nogil;
            self.save(path);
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
      .def("parameters", [](const Model& s) {
            py::dict d;
            for (int i : s.layout().present()) {
              const ParamInfo& p = s.layout()[i];
              std::vector<py::ssize_t> shape(p.shape.begin(), p.shape.end());
              d[py::str(p.name)] = copy_array(s.params().data() + p.offset, shape);
            }
            return d;
          }, "Copies of every parameter tensor by name.")
      .def("style", [](const Model& s, const py::object& style) {
            const auto w = resolve_style(s, style);
            return copy_array(w.data(), {py::ssize_t(w.size())});
          }, py::arg("style"), "Style weights (S,) for an index, a name or a weight array.")
      .def("predict_coefficients",
          [](const Model& s, const py::object& features, const py::object& style, int threads,
             int64_t chunk_frames, const py::object& progress, const py::object& cancel) {
            CArray<float> f = checked_features(s, features);
            const auto w = resolve_style(s, style);
            const int64_t F = f.shape(0);
            py::array_t<float> out({py::ssize_t(F), py::ssize_t(s.config().num_coeffs)});
            const PredictOptions opt = predict_options(threads, chunk_frames, progress, cancel);
            float* o = out.mutable_data();
            {
              py::gil_scoped_release nogil;
              s.predict_coefficients(F, f.data(), w.data(), o, opt);
            }
            return out;
          },
          py::arg("features"), py::arg("style") = py::none(), py::arg("threads") = 0,
          py::arg("chunk_frames") = 512, py::arg("progress") = py::none(), py::arg("cancel") = py::none(),
          "features (F, W, D) -> coefficients (F, K); needs no per-frame vertex buffer.")
      .def("predict",
          [](const Model& s, const py::object& features, const py::object& template_vertices,
             const py::object& style, int threads, int64_t chunk_frames, const py::object& progress,
             const py::object& cancel) {
            CArray<float> f = checked_features(s, features);
            CArray<float> t = CArray<float>::ensure(template_vertices);
            if (!t) throw InvalidArgument("template must be a float array of shape (N, 3)");
            if (t.ndim() == 2 && t.shape(0) != s.config().num_vertices)
              throw InvalidArgument("template has " + std::to_string(t.shape(0)) +
                                    " vertices but the model was trained for " +
                                    std::to_string(s.config().num_vertices));
            expect_shape(t, "template", {s.config().num_vertices, 3});
            const auto w = resolve_style(s, style);
            const int64_t F = f.shape(0);
            py::array_t<float> out({py::ssize_t(F), py::ssize_t(s.config().num_vertices), py::ssize_t(3)});
            const PredictOptions opt = predict_options(threads, chunk_frames, progress, cancel);
            float* o = out.mutable_data();
            {
              py::gil_scoped_release nogil;
              s.predict_vertices(F, f.data(), w.data(), t.data(), o, opt);
            }
            return out;
          },
          py::arg("features"), py::arg("template"), py::arg("style") = py::none(), py::arg("threads") = 0,
          py::arg("chunk_frames") = 512, py::arg("progress") = py::none(), py::arg("cancel") = py::none(),
          "features (F, W, D), template (N, 3) -> vertices (F, N, 3).");

  py::class_<Trainer>(m, "Trainer", "Trains GDPnet on NumPy arrays (see gdpnet.train for a one-call form).")
      .def(py::init<ModelConfig, TrainConfig, std::vector<std::string>>(), py::arg("model_config"),
           py::arg("train_config"), py::arg("identity_names"))
      .def_static("resume", [](const std::string& path, int epochs) {
            py::gil_scoped_release nogil;
            return Trainer::resume(path, epochs);
          }, py::arg("checkpoint"), py::arg("epochs") = 0,
          "Reopens a checkpoint; epochs > 0 changes the total number of epochs.")
      .def("initialize",
          [](Trainer& t, const py::dict& data, int pca_power_iterations, const py::object& cancel) {
            PyData d = make_data(t.model_config(), data, "training data");
            PcaConfig pc;
            pc.power_iterations = pca_power_iterations;
            auto c = wrap_cancel(cancel);
            py::gil_scoped_release nogil;
            t.initialize(d.view, pc, c);
          },
          py::arg("data"), py::arg("pca_power_iterations") = 2, py::arg("cancel") = py::none(),
          "Feature statistics, PCA-initialised output layer and seeded weights from the training data.")
      .def("run",
          [](Trainer& t, const py::dict& data, const py::object& validation, const py::object& progress,
             const py::object& cancel) {
            PyData d = make_data(t.model_config(), data, "training data");
            std::unique_ptr<PyData> v;
            if (!validation.is_none())
              v = std::make_unique<PyData>(make_data(t.model_config(), validation.cast<py::dict>(), "validation data"));
            TrainProgressFn pf;
            if (!progress.is_none())
              pf = [progress](const TrainProgress& p) {
                py::gil_scoped_acquire gil;
                py::dict d;
                d["epoch"] = p.epoch;
                d["epochs"] = p.epochs;
                d["step"] = p.step;
                d["steps_per_epoch"] = p.steps_per_epoch;
                d["global_step"] = p.global_step;
                d["loss"] = p.loss;
                d["position"] = p.position;
                d["velocity"] = p.velocity;
                d["constraint"] = p.constraint;
                d["val_loss"] = p.val_loss < 0 ? py::object(py::none()) : py::object(py::float_(p.val_loss));
                d["epoch_end"] = p.epoch_end;
                d["seconds"] = p.seconds;
                progress(d);
              };
            auto c = wrap_cancel(cancel);
            py::gil_scoped_release nogil;
            return t.run(d.view, v ? &v->view : nullptr, pf, c);
          },
          py::arg("data"), py::arg("validation") = py::none(), py::arg("progress") = py::none(),
          py::arg("cancel") = py::none(),
          "Trains to the configured epochs; returns False when cancelled (a checkpoint is written "
          "when checkpoint_path is set).")
      .def("step",
          [](Trainer& t, const py::dict& data, const py::object& frames) {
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
            out["loss"] = l.total;
            out["position"] = l.position;
            out["velocity"] = l.velocity;
            out["constraint"] = l.constraint;
            return out;
          },
          py::arg("data"), py::arg("frames"), "One Adam step on the pairs ending at `frames`.")
      .def("evaluate",
          [](const Trainer& t, const py::dict& data) {
            PyData d = make_data(t.model_config(), data, "evaluation data");
            EpochStats s;
            {
              py::gil_scoped_release nogil;
              s = t.evaluate(d.view);
            }
            return stats_dict(s);
          }, py::arg("data"), "Validation loss (position + lambda2 velocity) over all frames.")
      .def("model", [](const Trainer& t) { return std::make_shared<Model>(t.model()); })
      .def("save_checkpoint", [](const Trainer& t, const std::string& p) {
            py::gil_scoped_release nogil;
            t.save_checkpoint(p);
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

  m.def("pca",
      [](const py::object& data, int components, int power_iterations, bool force_randomized, uint64_t seed) {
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
        d["singular_values"] = copy_array(sv.data(), {py::ssize_t(sv.size())});
        d["randomized"] = r.randomized;
        return d;
      },
      py::arg("data"), py::arg("components") = 50, py::arg("power_iterations") = 2,
      py::arg("force_randomized") = false, py::arg("seed") = 0,
      "Top principal components of the rows of a 2-D array (bounded-memory algorithm).");
  m.def("read_mesh",
      [](const std::string& path) {
        mesh::Mesh mh;
        {
          py::gil_scoped_release nogil;
          mh = mesh::read_mesh(path);
        }
        py::array_t<float> v({py::ssize_t(mh.V.rows()), py::ssize_t(3)});
        std::copy(mh.V.data(), mh.V.data() + mh.V.size(), v.mutable_data());
        py::array_t<int32_t> f({py::ssize_t(mh.F.rows()), py::ssize_t(3)});
        std::copy(mh.F.data(), mh.F.data() + mh.F.size(), f.mutable_data());
        return py::make_tuple(v, f);
      },
      py::arg("path"), "Reads a PLY or OBJ mesh keeping the file's vertex order -> (V (N,3) float32, F (M,3) int32).");
  m.def("write_mesh",
      [](const std::string& path, const py::object& vertices, const py::object& faces) {
        CArray<float> v = CArray<float>::ensure(vertices);
        CArray<int32_t> f = CArray<int32_t>::ensure(faces);
        if (!v || !f) throw InvalidArgument("vertices and faces must be numeric arrays");
        expect_shape(v, "vertices", {-1, 3});
        expect_shape(f, "faces", {-1, 3});
        mesh::Mesh mh;
        mh.V = CMapR<float>(v.data(), v.shape(0), 3);
        mh.F = Eigen::Map<const MatR<int32_t>>(f.data(), f.shape(0), 3);
        py::gil_scoped_release nogil;
        mesh::write_mesh(path, mh);
      },
      py::arg("path"), py::arg("vertices"), py::arg("faces"), "Writes .ply (binary) or .obj by extension.");
  m.def("write_obj_sequence",
      [](const std::string& dir, const std::string& prefix, const py::object& frames, const py::object& faces) {
        CArray<float> a = CArray<float>::ensure(frames);
        CArray<int32_t> f = CArray<int32_t>::ensure(faces);
        if (!a || !f) throw InvalidArgument("frames and faces must be numeric arrays");
        expect_shape(a, "frames", {-1, -1, 3});
        expect_shape(f, "faces", {-1, 3});
        mesh::Mesh topo;
        topo.V = MatR<float>::Zero(a.shape(1), 3);
        topo.F = Eigen::Map<const MatR<int32_t>>(f.data(), f.shape(0), 3);
        py::gil_scoped_release nogil;
        return mesh::write_obj_sequence(dir, prefix, a.data(), a.shape(0), topo);
      },
      py::arg("dir"), py::arg("prefix"), py::arg("frames"), py::arg("faces"),
      "Writes frames (F,N,3) as prefix_000000.obj ... in dir; returns the paths.");
  // --- audio, features, speech -------------------------------------------------------
  auto to_numpy = [](const std::vector<float>& v) { return copy_array(v.data(), {py::ssize_t(v.size())}); };
  auto from_numpy = [](const py::object& x, const char* name) {
    CArray<float> a = CArray<float>::ensure(x);
    if (!a || a.ndim() != 1) throw InvalidArgument(std::string(name) + " must be a 1-D float array");
    return std::vector<float>(a.data(), a.data() + a.size());
  };
  auto windows_to_numpy = [](const features::Windows& w) {
    return copy_array(w.data.data(), {py::ssize_t(w.frames), py::ssize_t(w.window), py::ssize_t(w.dim)});
  };
  m.attr("NATIVE_FEATURE_TYPE") = features::kLogMelType;
  m.def("decode_audio",
      [to_numpy](const std::string& path, int sample_rate) {
        audio::Decoded d;
        {
          py::gil_scoped_release nogil;
          d = sample_rate > 0 ? audio::load_mono(path, sample_rate) : audio::decode(path);
        }
        return py::make_tuple(to_numpy(d.samples), d.sample_rate);
      },
      py::arg("path"), py::arg("sample_rate") = 16000,
      "Decodes WAV/FLAC/OGG to mono float32 and resamples to sample_rate (0 keeps the file's "
      "rate) -> (samples, rate). FormatError names the file and the problem.");
  m.def("resample", [to_numpy, from_numpy](const py::object& x, double in_rate, double out_rate) {
        return to_numpy(audio::resample(from_numpy(x, "samples"), in_rate, out_rate));
      }, py::arg("samples"), py::arg("in_rate"), py::arg("out_rate"), "libsoxr HQ resampling of mono audio.");
  m.def("audio_features",
      [windows_to_numpy](const std::string& path, double fps) {
        features::Windows w;
        {
          py::gil_scoped_release nogil;
          w = features::logmel_windows_from_file(path, fps);
        }
        return windows_to_numpy(w);
      },
      py::arg("path"), py::arg("fps") = 60.0,
      "Native log-mel windows (F, 16, 40) of an audio file, F = round(duration * fps).");
  m.def("samples_features",
      [windows_to_numpy, from_numpy](const py::object& x, int sample_rate, double fps) {
        const auto v = from_numpy(x, "samples");
        return windows_to_numpy(features::logmel_windows(v, sample_rate, fps));
      },
      py::arg("samples"), py::arg("sample_rate"), py::arg("fps") = 60.0,
      "Native log-mel windows (F, 16, 40) of mono samples.");
  m.def("add_white_noise", [to_numpy, from_numpy](const py::object& x, double snr_db, uint64_t seed) {
        return to_numpy(audio::add_white_noise(from_numpy(x, "samples"), snr_db, seed));
      }, py::arg("samples"), py::arg("snr_db"), py::arg("seed") = 0);
  m.def("mix_noise", [to_numpy, from_numpy](const py::object& x, const py::object& noise, double snr_db) {
        return to_numpy(audio::mix_noise(from_numpy(x, "samples"), from_numpy(noise, "noise"), snr_db));
      }, py::arg("samples"), py::arg("noise"), py::arg("snr_db"));
  m.def("coloured_noise", [to_numpy](std::size_t n, double exponent, uint64_t seed) {
        return to_numpy(audio::coloured_noise(n, exponent, seed));
      }, py::arg("n"), py::arg("exponent"), py::arg("seed") = 0, "0 white, 1 pink, 2 brown; unit power.");
  m.def("add_impulses",
      [to_numpy, from_numpy](const py::object& x, int rate, double per_second, double amplitude, uint64_t seed) {
        return to_numpy(audio::add_impulses(from_numpy(x, "samples"), rate, per_second, amplitude, seed));
      }, py::arg("samples"), py::arg("sample_rate"), py::arg("per_second"), py::arg("amplitude"),
      py::arg("seed") = 0);
  m.def("synthesize",
      [to_numpy](const std::string& text, const std::string& language, const std::string& variant,
                 int rate_wpm, int pitch, int pitch_range) {
        speech::Voice v;
        v.language = language;
        v.variant = variant;
        v.rate_wpm = rate_wpm;
        v.pitch = pitch;
        v.pitch_range = pitch_range;
        speech::Utterance u;
        {
          py::gil_scoped_release nogil;
          u = speech::synthesize(text, v);
        }
        py::list ph;
        for (const auto& p : u.phonemes) ph.append(py::make_tuple(p.ipa, p.start_s, p.stressed));
        py::dict d;
        d["samples"] = to_numpy(u.samples);
        d["sample_rate"] = u.sample_rate;
        d["phonemes"] = ph;
        return d;
      },
      py::arg("text"), py::arg("language") = "en", py::arg("variant") = "", py::arg("rate_wpm") = 160,
      py::arg("pitch") = 50, py::arg("pitch_range") = 50,
      "espeak-ng speech: {'samples', 'sample_rate', 'phonemes': [(ipa, start_s, stressed)]}.");
  m.def("demo_head", [] {
        const mesh::DemoHead h = mesh::make_demo_head();
        py::array_t<float> v({py::ssize_t(h.mesh.V.rows()), py::ssize_t(3)});
        std::copy(h.mesh.V.data(), h.mesh.V.data() + h.mesh.V.size(), v.mutable_data());
        py::array_t<int32_t> f({py::ssize_t(h.mesh.F.rows()), py::ssize_t(3)});
        std::copy(h.mesh.F.data(), h.mesh.F.data() + h.mesh.F.size(), f.mutable_data());
        py::dict d;
        d["vertices"] = v;
        d["faces"] = f;
        d["mouth_loop"] = h.mouth_loop;
        d["lip_vertices"] = h.lip_vertices;
        d["neck_loop"] = h.neck_loop;
        return d;
      }, "The built-in demo head (about 5,000 vertices, open mouth loop), generated in code.");
  m.def("articulation_track",
      [](const py::list& phonemes, double duration_s, double fps, const py::object& gains, double timing_offset_s) {
        std::vector<speech::PhonemeEvent> ev;
        for (const auto& item : phonemes) {
          const auto t = item.cast<py::tuple>();
          if (t.size() < 2) throw InvalidArgument("phonemes must be (ipa, start_s[, stressed]) tuples");
          speech::PhonemeEvent e;
          e.ipa = t[0].cast<std::string>();
          e.start_s = t[1].cast<double>();
          ev.push_back(e);
        }
        articulation::Style style;
        style.timing_offset_s = timing_offset_s;
        if (!gains.is_none()) {
          const auto g = gains.cast<std::vector<float>>();
          if (g.size() != articulation::kChannels) throw InvalidArgument("gains must have 6 values");
          std::copy(g.begin(), g.end(), style.gain.begin());
        }
        const MatR<float> tr = articulation::track(ev, duration_s, fps, style);
        return copy_array(tr.data(), {py::ssize_t(tr.rows()), py::ssize_t(tr.cols())});
      },
      py::arg("phonemes"), py::arg("duration_s"), py::arg("fps"), py::arg("gains") = py::none(),
      py::arg("timing_offset_s") = 0.0,
      "Coarticulated articulation (F, 6): jaw, round, protrude, spread, close, tuck.");
  py::class_<rig::MouthRig>(m, "MouthRig", "Procedural mouth rig built from a template's mouth loop.")
      .def(py::init([](const py::object& vertices, const std::vector<int32_t>& loop) {
             CArray<float> v = CArray<float>::ensure(vertices);
             if (!v) throw InvalidArgument("vertices must be a float array (N, 3)");
             expect_shape(v, "vertices", {-1, 3});
             return new rig::MouthRig(MatR<float>(CMapR<float>(v.data(), v.shape(0), 3)), loop);
           }), py::arg("vertices"), py::arg("mouth_loop"))
      .def("animate", [](const rig::MouthRig& r, const py::object& track, py::ssize_t n) {
             CArray<float> t = CArray<float>::ensure(track);
             if (!t) throw InvalidArgument("track must be a float array (F, 6)");
             expect_shape(t, "track", {-1, articulation::kChannels});
             const MatR<float> tr = CMapR<float>(t.data(), t.shape(0), t.shape(1));
             py::array_t<float> out({t.shape(0), n, py::ssize_t(3)});
             float* o = out.mutable_data();
             {
               py::gil_scoped_release nogil;
               r.animate(tr, o);
             }
             return out;
           }, py::arg("track"), py::arg("num_vertices"), "Vertices (F, N, 3) for a track (F, 6).")
      .def("lip_gap", [](const rig::MouthRig& r, const py::object& verts) {
             CArray<float> v = CArray<float>::ensure(verts);
             expect_shape(v, "vertices", {-1, 3});
             return r.lip_gap(v.data());
           }, py::arg("vertices"), "Vertical lip opening (m) of one frame's vertices (N, 3).")
      .def_property_readonly("lip_region", &rig::MouthRig::lip_region);
  m.def("boundary_loops", [](const py::object& faces) {
        CArray<int32_t> f = CArray<int32_t>::ensure(faces);
        if (!f) throw InvalidArgument("faces must be an integer array (M, 3)");
        expect_shape(f, "faces", {-1, 3});
        return rig::boundary_loops(Eigen::Map<const MatR<int32_t>>(f.data(), f.shape(0), 3));
      }, py::arg("faces"), "Boundary loops (lists of vertex indices in walking order), largest first.");
  m.def("find_mouth_loop", [](const py::object& vertices, const py::object& faces) {
        CArray<float> v = CArray<float>::ensure(vertices);
        CArray<int32_t> f = CArray<int32_t>::ensure(faces);
        if (!v || !f) throw InvalidArgument("vertices and faces must be numeric arrays");
        expect_shape(v, "vertices", {-1, 3});
        expect_shape(f, "faces", {-1, 3});
        return rig::find_mouth_loop(MatR<float>(CMapR<float>(v.data(), v.shape(0), 3)),
                                    Eigen::Map<const MatR<int32_t>>(f.data(), f.shape(0), 3));
      }, py::arg("vertices"), py::arg("faces"),
      "The mouth's boundary loop of a y-up, +z-facing head (vertex indices); ValueError when there is none.");
  m.def("max_threads", [] { return omp_get_max_threads(); }, "OpenMP threads used by default.");
  register_mgcn(m);
}

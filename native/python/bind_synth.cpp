// gdpnet._native: the synthetic corpus' pieces: espeak-ng speech with phoneme events,
// the coarticulated articulation track, the procedural mouth rig and its mouth-loop
// search, and the built-in demo head.
#include "convert.h"

#include "gdpnet/synth/articulation.h"
#include "gdpnet/synth/demo_head.h"
#include "gdpnet/synth/mouth_rig.h"
#include "gdpnet/synth/speech.h"

#include <pybind11/stl.h>

namespace gdpnet::python {

namespace {

/// {'samples', 'sample_rate', 'phonemes': [(ipa, start_s, stressed)]}
py::dict synthesize(const std::string& text, const std::string& language, const std::string& variant, int rate_wpm,
                    int pitch, int pitch_range) {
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
  d["samples"] = copy_vector(u.samples);
  d["sample_rate"] = u.sample_rate;
  d["phonemes"] = ph;
  return d;
}

py::dict demo_head() {
  const mesh::DemoHead h = mesh::make_demo_head();
  py::dict d;
  d["vertices"] = copy_matrix(h.mesh.V);
  d["faces"] = copy_matrix(h.mesh.F);
  d["mouth_loop"] = h.mouth_loop;
  d["lip_vertices"] = h.lip_vertices;
  d["neck_loop"] = h.neck_loop;
  d["regions"] = copy_array(h.regions.data(), {py::ssize_t(h.regions.size())});
  py::list names;
  for (int r = 0; r < mesh::kNumRegions; ++r) names.append(mesh::region_name(r));
  d["region_names"] = names;
  return d;
}

/// Phoneme events from (ipa, start_s[, stressed]) tuples.
std::vector<speech::PhonemeEvent> phoneme_events(const py::list& phonemes) {
  std::vector<speech::PhonemeEvent> ev;
  for (const auto& item : phonemes) {
    const auto t = item.cast<py::tuple>();
    if (t.size() < 2) throw InvalidArgument("phonemes must be (ipa, start_s[, stressed]) tuples");
    speech::PhonemeEvent e;
    e.ipa = t[0].cast<std::string>();
    e.start_s = t[1].cast<double>();
    ev.push_back(e);
  }
  return ev;
}

/// Articulation (F, 6): jaw, round, protrude, spread, close, tuck.
py::array_t<float> articulation_track(const py::list& phonemes, double duration_s, double fps,
                                      const py::object& gains, double timing_offset_s,
                                      bool stops_at_release) {
  const std::vector<speech::PhonemeEvent> ev = phoneme_events(phonemes);
  articulation::Coarticulation co;
  co.stops_at_release = stops_at_release;
  articulation::Style style;
  style.timing_offset_s = timing_offset_s;
  if (!gains.is_none()) {
    const auto g = gains.cast<std::vector<float>>();
    if (g.size() != articulation::kChannels) throw InvalidArgument("gains must have 6 values");
    std::copy(g.begin(), g.end(), style.gain.begin());
  }
  return copy_matrix(articulation::track(ev, duration_s, fps, style, co));
}

/// Vertices (N, 3) of a head.
CArray<float> head_vertices(const py::object& vertices) {
  CArray<float> v = array_arg<float>(vertices, "vertices must be a float array (N, 3)");
  expect_shape(v, "vertices", {-1, 3});
  return v;
}

/// Vertices (F, N, 3) of the rig driven by a track (F, 6).
py::array_t<float> animate(const rig::MouthRig& r, const py::object& track, py::ssize_t n) {
  CArray<float> t = array_arg<float>(track, "track must be a float array (F, 6)");
  expect_shape(t, "track", {-1, articulation::kChannels});
  const MatR<float> tr = matrix_of(t);
  py::array_t<float> out({t.shape(0), n, py::ssize_t(3)});
  float* o = out.mutable_data();
  py::gil_scoped_release nogil;
  r.animate(tr, o);
  return out;
}

void bind_mouth_rig(py::module_& m) {
  py::class_<rig::MouthRig>(m, "MouthRig", "Procedural mouth rig built from a template's mouth loop.")
      .def(py::init([](const py::object& vertices, const std::vector<int32_t>& loop) {
             return new rig::MouthRig(MatR<float>(matrix_of(head_vertices(vertices))), loop);
           }), py::arg("vertices"), py::arg("mouth_loop"))
      .def("animate", &animate, py::arg("track"), py::arg("num_vertices"), "Vertices (F, N, 3) for a track (F, 6).")
      .def("lip_gap", [](const rig::MouthRig& r, const py::object& verts) {
             return r.lip_gap(head_vertices(verts).data());
           }, py::arg("vertices"), "Vertical lip opening (m) of one frame's vertices (N, 3).")
      .def_property_readonly("lip_region", &rig::MouthRig::lip_region);
  m.def("boundary_loops", [](const py::object& faces) {
        const CArray<int32_t> f = array_arg<int32_t>(faces, "faces must be an integer array (M, 3)");
        expect_shape(f, "faces", {-1, 3});
        return rig::boundary_loops(matrix_of(f));
      }, py::arg("faces"), "Boundary loops (lists of vertex indices in walking order), largest first.");
  m.def("find_mouth_loop", [](const py::object& vertices, const py::object& faces) {
        const MeshArrays a = mesh_arrays(vertices, faces);
        return rig::find_mouth_loop(matrix_of(a.vertices), matrix_of(a.faces));
      }, py::arg("vertices"), py::arg("faces"),
      "The mouth's boundary loop of a y-up, +z-facing head (vertex indices); ValueError when there is none.");
}

}  // namespace

void bind_synth(py::module_& m) {
  m.def("synthesize", &synthesize, py::arg("text"), py::arg("language") = "en", py::arg("variant") = "",
        py::arg("rate_wpm") = 160, py::arg("pitch") = 50, py::arg("pitch_range") = 50,
        "espeak-ng speech: {'samples', 'sample_rate', 'phonemes': [(ipa, start_s, stressed)]}.");
  m.def("demo_head", &demo_head,
        "The built-in demo head generated in code: {'vertices' (N, 3), 'faces' (M, 3), 'mouth_loop', "
        "'lip_vertices', 'neck_loop', 'regions' (N,) uint8, 'region_names'}; region_names[regions[i]] says "
        "what vertex i shows (skin, lips, brows, eye_white, iris, pupil).");
  m.def("articulation_track", &articulation_track, py::arg("phonemes"), py::arg("duration_s"), py::arg("fps"),
        py::arg("gains") = py::none(), py::arg("timing_offset_s") = 0.0, py::arg("stops_at_release") = true,
        "Coarticulated articulation (F, 6): jaw, round, protrude, spread, close, tuck. "
        "stops_at_release: whether a /p/ event (and a /b/ shorter than 45 ms) marks the stop's "
        "release (espeak-ng's phoneme events) rather than the start of its closure (festival's "
        "and flite's phones; gdpnet.voices.stops_at_release(engine)).");
  bind_mouth_rig(m);
}

}  // namespace gdpnet::python

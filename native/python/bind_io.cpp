// gdpnet._native: meshes on disk (read_mesh, write_mesh, write_obj_sequence), audio
// (decode, resample, noise) and the native feature windows.
#include "convert.h"

#include "gdpnet/io/audio.h"
#include "gdpnet/io/features.h"
#include "gdpnet/io/mesh.h"

#include <pybind11/stl.h>

namespace gdpnet::python {

namespace {

/// (V (N, 3) float32, F (M, 3) int32)
py::tuple read_mesh(const Path& path) {
  mesh::Mesh mh;
  {
    py::gil_scoped_release nogil;
    mh = mesh::read_mesh(path.string());
  }
  return py::make_tuple(copy_matrix(mh.V), copy_matrix(mh.F));
}

void write_mesh(const Path& path, const py::object& vertices, const py::object& faces) {
  const MeshArrays a = mesh_arrays(vertices, faces);
  mesh::Mesh mh;
  mh.V = matrix_of(a.vertices);
  mh.F = matrix_of(a.faces);
  py::gil_scoped_release nogil;
  mesh::write_mesh(path.string(), mh);
}

py::list write_obj_sequence(const Path& dir, const Path& prefix,
                                            const py::object& frames, const py::object& faces) {
  const std::string not_numeric = "frames and faces must be numeric arrays";
  CArray<float> a = array_arg<float>(frames, not_numeric);
  CArray<int32_t> f = array_arg<int32_t>(faces, not_numeric);
  expect_shape(a, "frames", {-1, -1, 3});
  expect_shape(f, "faces", {-1, 3});
  mesh::Mesh topo;
  topo.V = MatR<float>::Zero(a.shape(1), 3);
  topo.F = matrix_of(f);
  std::vector<std::string> paths;
  {
    py::gil_scoped_release nogil;
    paths = mesh::write_obj_sequence(dir.string(), prefix.string(), a.data(), a.shape(0), topo);
  }
  py::list out;
  for (const std::string& p : paths) out.append(path_str(p));
  return out;
}

void bind_meshes(py::module_& m) {
  m.def("read_mesh", &read_mesh, py::arg("path"),
        "Reads a PLY or OBJ mesh keeping the file's vertex order -> (V (N,3) float32, F (M,3) int32).");
  m.def("write_mesh", &write_mesh, py::arg("path"), py::arg("vertices"), py::arg("faces"),
        "Writes .ply (binary) or .obj by extension.");
  m.def("write_obj_sequence", &write_obj_sequence, py::arg("dir"), py::arg("prefix"), py::arg("frames"),
        py::arg("faces"), "Writes frames (F,N,3) as prefix_000000.obj ... in dir; returns the paths.");
}

py::array_t<float> windows_array(const features::Windows& w) {
  return copy_array(w.data.data(), {py::ssize_t(w.frames), py::ssize_t(w.window), py::ssize_t(w.dim)});
}

py::tuple decode_audio(const Path& path, int sample_rate) {
  audio::Decoded d;
  {
    py::gil_scoped_release nogil;
    d = sample_rate > 0 ? audio::load_mono(path.string(), sample_rate) : audio::decode(path.string());
  }
  return py::make_tuple(copy_vector(d.samples), d.sample_rate);
}

py::array_t<float> audio_features(const Path& path, double fps) {
  features::Windows w;
  {
    py::gil_scoped_release nogil;
    w = features::logmel_windows_from_file(path.string(), fps);
  }
  return windows_array(w);
}

void bind_audio(py::module_& m) {
  m.attr("NATIVE_FEATURE_TYPE") = features::kLogMelType;
  m.def("decode_audio", &decode_audio, py::arg("path"), py::arg("sample_rate") = 16000,
        "Decodes WAV/FLAC/OGG to mono float32 and resamples to sample_rate (0 keeps the file's "
        "rate) -> (samples, rate). FormatError names the file and the problem.");
  m.def("resample", [](const py::object& x, double in_rate, double out_rate) {
        return copy_vector(audio::resample(float_vector(x, "samples"), in_rate, out_rate));
      }, py::arg("samples"), py::arg("in_rate"), py::arg("out_rate"), "libsoxr HQ resampling of mono audio.");
  m.def("audio_features", &audio_features, py::arg("path"), py::arg("fps") = 60.0,
        "Native log-mel windows (F, 16, 40) of an audio file, F = round(duration * fps).");
  m.def("samples_features", [](const py::object& x, int sample_rate, double fps) {
        return windows_array(features::logmel_windows(float_vector(x, "samples"), sample_rate, fps));
      }, py::arg("samples"), py::arg("sample_rate"), py::arg("fps") = 60.0,
      "Native log-mel windows (F, 16, 40) of mono samples.");
  m.def("add_white_noise", [](const py::object& x, double snr_db, uint64_t seed) {
        return copy_vector(audio::add_white_noise(float_vector(x, "samples"), snr_db, seed));
      }, py::arg("samples"), py::arg("snr_db"), py::arg("seed") = 0);
  m.def("mix_noise", [](const py::object& x, const py::object& noise, double snr_db) {
        return copy_vector(audio::mix_noise(float_vector(x, "samples"), float_vector(noise, "noise"), snr_db));
      }, py::arg("samples"), py::arg("noise"), py::arg("snr_db"));
  m.def("coloured_noise", [](std::size_t n, double exponent, uint64_t seed) {
        return copy_vector(audio::coloured_noise(n, exponent, seed));
      }, py::arg("n"), py::arg("exponent"), py::arg("seed") = 0, "0 white, 1 pink, 2 brown; unit power.");
  m.def("add_impulses", [](const py::object& x, int rate, double per_second, double amplitude, uint64_t seed) {
        return copy_vector(audio::add_impulses(float_vector(x, "samples"), rate, per_second, amplitude, seed));
      }, py::arg("samples"), py::arg("sample_rate"), py::arg("per_second"), py::arg("amplitude"),
      py::arg("seed") = 0);
}

}  // namespace

void bind_io(py::module_& m) {
  bind_meshes(m);
  bind_audio(m);
}

}  // namespace gdpnet::python

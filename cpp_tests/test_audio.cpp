// Tests of gdpnet/audio.h and gdpnet/features.h on real files written by libsndfile.
#include "gdpnet/io/audio.h"
#include "gdpnet/io/features.h"

#include <gtest/gtest.h>
#include <sndfile.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

using namespace gdpnet;

namespace {

constexpr double kPi = 3.14159265358979323846;

/// A fresh temp directory per process, removed at exit.
struct TmpDir {
  std::string path;
  TmpDir() {
    char tmpl[] = "/tmp/gdpnet_audio_XXXXXX";
    const char* d = mkdtemp(tmpl);
    path = d ? d : "";
  }
  ~TmpDir() {
    std::error_code ec;
    if (!path.empty()) std::filesystem::remove_all(path, ec);
  }
};

const std::string& tmpdir() {
  static const TmpDir dir;
  return dir.path;
}

std::string tmp(const std::string& name) { return tmpdir() + "/" + name; }

/// Writes interleaved x (frames * channels) with libsndfile.
void write_file(const std::string& path, int format, int rate, int channels,
                const std::vector<float>& x) {
  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  info.samplerate = rate;
  info.channels = channels;
  info.format = format;
  SNDFILE* f = sf_open(path.c_str(), SFM_WRITE, &info);
  ASSERT_NE(f, nullptr) << sf_strerror(nullptr);
  const sf_count_t frames = sf_count_t(x.size() / channels);
  if (frames > 0) {
    ASSERT_EQ(sf_writef_float(f, x.data(), frames), frames);
  }
  sf_close(f);
}

std::vector<float> sine(double freq, int rate, int64_t n, double amp = 0.5) {
  std::vector<float> x(n);
  for (int64_t i = 0; i < n; ++i) x[i] = float(amp * std::sin(2 * kPi * freq * i / rate));
  return x;
}

/// Frequency from upward zero crossings over the middle 80 % of x.
double zc_frequency(const std::vector<float>& x, int rate) {
  const std::size_t a = x.size() / 10, b = x.size() - x.size() / 10;
  int64_t first = -1, last = -1, count = 0;
  for (std::size_t i = a + 1; i < b; ++i) {
    if (x[i - 1] < 0 && x[i] >= 0) {
      if (first < 0) first = int64_t(i);
      last = int64_t(i);
      ++count;
    }
  }
  if (count < 2) return 0.0;
  return double(count - 1) * rate / double(last - first);
}

std::string expect_format_error(const std::string& path) {
  try {
    audio::decode(path);
  } catch (const FormatError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no exception for " << path;
  return "";
}

bool starts_with(const std::string& s, const std::string& p) { return s.compare(0, p.size(), p) == 0; }

}  // namespace

// --------------------------------------------------------------------------- decode

TEST(Audio, DecodesFormatsAndRatesToMono) {
  struct Case {
    const char* ext;
    int format;
  };
  const Case cases[] = {{"wav", SF_FORMAT_WAV | SF_FORMAT_PCM_16},
                        {"flac", SF_FORMAT_FLAC | SF_FORMAT_PCM_16},
                        {"ogg", SF_FORMAT_OGG | SF_FORMAT_VORBIS},
                        {"f.wav", SF_FORMAT_WAV | SF_FORMAT_FLOAT}};
  const int rates[] = {8000, 22050, 44100, 48000};
  for (const Case& c : cases) {
    for (int rate : rates) {
      for (int ch : {1, 2}) {
        const int64_t n = int64_t(rate * 0.75);  // 0.75 s
        std::vector<float> l = sine(440.0, rate, n, 0.5);
        std::vector<float> inter(n * ch);
        for (int64_t i = 0; i < n; ++i) {
          inter[i * ch] = l[i];
          if (ch == 2) inter[i * ch + 1] = 0.25f;  // DC on the right: mix = 0.5 * l + 0.125
        }
        const std::string p =
            tmp("s_" + std::to_string(rate) + "_" + std::to_string(ch) + "." + c.ext);
        write_file(p, c.format, rate, ch, inter);
        SCOPED_TRACE(p);
        audio::Decoded d = audio::decode(p);
        EXPECT_EQ(d.sample_rate, rate);
        EXPECT_EQ(d.channels, ch);
        ASSERT_EQ(int64_t(d.samples.size()), n);
        const bool lossy = std::string(c.ext) == "ogg";
        if (!lossy) {
          double maxerr = 0;
          for (int64_t i = 0; i < n; ++i) {
            const double want = ch == 2 ? 0.5 * (l[i] + 0.25) : l[i];
            maxerr = std::max(maxerr, std::abs(d.samples[i] - want));
          }
          EXPECT_LT(maxerr, 1e-4);
        } else if (ch == 2) {
          double mean = 0;
          for (float v : d.samples) mean += v;
          EXPECT_NEAR(mean / n, 0.125, 0.02);
        }
        // Resample to 16 kHz: length and frequency kept.
        audio::Decoded m = audio::load_mono(p, 16000);
        EXPECT_EQ(m.sample_rate, 16000);
        EXPECT_NEAR(double(m.samples.size()), std::round(n * 16000.0 / rate), 2.0);
        EXPECT_NEAR(zc_frequency(m.samples, 16000), 440.0, 2.0);
      }
    }
  }
}

TEST(Audio, ResampleChirpLengthAndDeterminism) {
  const int rate = 44100;
  const int64_t n = rate * 2;
  std::vector<float> x(n);
  for (int64_t i = 0; i < n; ++i) {
    const double t = double(i) / rate;
    x[i] = float(0.4 * std::sin(2 * kPi * (200 * t + 400 * t * t)));  // 200 -> 1800 Hz
  }
  const auto a = audio::resample(x, rate, 16000);
  const auto b = audio::resample(x, rate, 16000);
  EXPECT_EQ(a.size(), std::size_t(std::llround(n * 16000.0 / rate)));
  EXPECT_EQ(a, b);
  EXPECT_THROW(audio::resample(x, 0, 16000), InvalidArgument);
  EXPECT_EQ(audio::resample(x, 16000, 16000), x);
}

TEST(Audio, BadFiles) {
  // Missing.
  std::string m = expect_format_error(tmp("does_not_exist.wav"));
  EXPECT_TRUE(starts_with(m, tmp("does_not_exist.wav") + ": cannot open file")) << m;
  EXPECT_NE(m.find("No such file"), std::string::npos) << m;
  // 0 bytes.
  { std::ofstream(tmp("empty.wav"), std::ios::binary); }
  m = expect_format_error(tmp("empty.wav"));
  EXPECT_NE(m.find("contains no audio samples"), std::string::npos) << m;
  // Text named .wav.
  { std::ofstream(tmp("text.wav")) << "this is not audio, only some text in a file\n"; }
  m = expect_format_error(tmp("text.wav"));
  EXPECT_TRUE(starts_with(m, tmp("text.wav") + ": not a supported audio file")) << m;
  // Zero-sample WAV.
  write_file(tmp("zero.wav"), SF_FORMAT_WAV | SF_FORMAT_PCM_16, 16000, 1, {});
  m = expect_format_error(tmp("zero.wav"));
  EXPECT_NE(m.find("contains no audio samples"), std::string::npos) << m;
  // NaN in a float WAV.
  std::vector<float> x = sine(440, 16000, 1000);
  x[123] = std::numeric_limits<float>::quiet_NaN();
  write_file(tmp("nan.wav"), SF_FORMAT_WAV | SF_FORMAT_FLOAT, 16000, 1, x);
  m = expect_format_error(tmp("nan.wav"));
  EXPECT_NE(m.find("non-finite"), std::string::npos) << m;
  EXPECT_NE(m.find("frame 123"), std::string::npos) << m;
  // Inf.
  x[123] = 0;
  x[500] = std::numeric_limits<float>::infinity();
  write_file(tmp("inf.wav"), SF_FORMAT_WAV | SF_FORMAT_FLOAT, 16000, 1, x);
  m = expect_format_error(tmp("inf.wav"));
  EXPECT_NE(m.find("frame 500"), std::string::npos) << m;
  // Absurd sample rate (header patched to 5 Hz).
  write_file(tmp("rate.wav"), SF_FORMAT_WAV | SF_FORMAT_PCM_16, 16000, 1, sine(440, 16000, 1000));
  {
    std::fstream f(tmp("rate.wav"), std::ios::in | std::ios::out | std::ios::binary);
    const unsigned char r[4] = {5, 0, 0, 0};
    f.seekp(24);
    f.write(reinterpret_cast<const char*>(r), 4);
  }
  m = expect_format_error(tmp("rate.wav"));
  EXPECT_TRUE(m.find("absurd sample rate") != std::string::npos ||
              m.find("not a supported audio file") != std::string::npos)
      << m;
  // Directory.
  m = expect_format_error(tmpdir());
  EXPECT_NE(m.find("directory"), std::string::npos) << m;
}

// A WAV whose LIST/INFO chunk holds an entry that runs past the chunk: libsndfile 1.2.0
// loops for good on it, so the project's chunk walk refuses it first. A LIST chunk of
// well-formed entries (as ffmpeg writes titles and artists) still reads.
TEST(Audio, ListChunksThatRunPastThemselvesAreRefused) {
  auto wav = [](const std::string& list_body) {
    std::string w = "RIFF0000WAVEfmt ";
    const unsigned char fmt[20] = {16, 0, 0, 0, 1, 0, 1, 0, 0x80, 0x3e, 0, 0, 0, 0x7d, 0, 0, 2, 0, 16, 0};
    w.append(reinterpret_cast<const char*>(fmt), 20);
    auto le32 = [](uint32_t v) {
      return std::string{char(v & 255), char(v >> 8 & 255), char(v >> 16 & 255), char(v >> 24 & 255)};
    };
    w += "LIST" + le32(uint32_t(list_body.size())) + list_body;
    const std::string samples(3200, '\0');
    w += "data" + le32(uint32_t(samples.size())) + samples;
    w.replace(4, 4, le32(uint32_t(w.size() - 8)));
    return w;
  };
  const std::string good = std::string("INFO") + "INAM" + std::string("\x08\0\0\0", 4) + std::string("A title\0", 8);
  { std::ofstream(tmp("list_ok.wav"), std::ios::binary) << wav(good); }
  EXPECT_EQ(gdpnet::audio::decode(tmp("list_ok.wav")).samples.size(), 1600u);
  // A zero-length entry, then one claiming 4 GiB (the fuzzer's file, reduced).
  const std::string bad = std::string("INFO") + "IS~T" + std::string(4, '\0') + "JUNK" +
                          std::string(4, '\xff') + std::string(8, '\xff');
  { std::ofstream(tmp("list_bad.wav"), std::ios::binary) << wav(bad); }
  const std::string m = expect_format_error(tmp("list_bad.wav"));
  EXPECT_NE(m.find("malformed WAV: an entry of its LIST chunk"), std::string::npos) << m;
}

TEST(Audio, TruncatedFilesNeverCrash) {
  const std::vector<float> x = sine(440, 16000, 16000);
  for (const char* ext : {"wav", "flac", "ogg"}) {
    const std::string p = tmp(std::string("full.") + ext);
    const int fmt = std::string(ext) == "wav"    ? SF_FORMAT_WAV | SF_FORMAT_PCM_16
                    : std::string(ext) == "flac" ? SF_FORMAT_FLAC | SF_FORMAT_PCM_16
                                                 : SF_FORMAT_OGG | SF_FORMAT_VORBIS;
    write_file(p, fmt, 16000, 1, x);
    std::ifstream in(p, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    for (std::size_t cut : {bytes.size() / 2, std::size_t(30), std::size_t(4)}) {
      const std::string q = tmp("cut_" + std::to_string(cut) + "." + ext);
      std::ofstream(q, std::ios::binary).write(bytes.data(), std::streamsize(cut));
      SCOPED_TRACE(q);
      try {
        audio::Decoded d = audio::decode(q);
        // A file cut in half may still decode its first half (libsndfile clamps the
        // data length to the file): then it has fewer samples than the full file.
        EXPECT_GT(d.samples.size(), 0u);
        EXPECT_LT(d.samples.size(), x.size());
        for (float v : d.samples) ASSERT_TRUE(std::isfinite(v));
      } catch (const FormatError& e) {
        EXPECT_TRUE(starts_with(e.what(), q + ": ")) << e.what();
      }
    }
    // Every cut is an error for WAV and FLAC (header lengths); OGG cuts are caught
    // when the stream cannot be opened, else they decode a prefix.
    if (std::string(ext) != "ogg") {
      for (std::size_t cut : {bytes.size() / 2, std::size_t(30), std::size_t(4)}) {
        const std::string q = tmp("cut_" + std::to_string(cut) + "." + ext);
        EXPECT_THROW(audio::decode(q), FormatError) << q;
      }
      const std::string q = tmp("cut_" + std::to_string(bytes.size() / 2) + "." + ext);
      try {
        audio::decode(q);
      } catch (const FormatError& e) {
        EXPECT_NE(std::string(e.what()).find("corrupt or truncated file"), std::string::npos)
            << e.what();
      }
    }
  }
}

TEST(Audio, SilentAudioIsNotAnError) {
  write_file(tmp("silent.wav"), SF_FORMAT_WAV | SF_FORMAT_PCM_16, 22050, 2,
             std::vector<float>(22050 * 2, 0.0f));
  audio::Decoded d = audio::load_mono(tmp("silent.wav"));
  EXPECT_EQ(d.samples.size(), 16000u);
  for (float v : d.samples) EXPECT_EQ(v, 0.0f);
  features::Windows w = features::logmel_windows_from_file(tmp("silent.wav"), 30);
  EXPECT_EQ(w.frames, 30);
  for (float v : w.data) ASSERT_EQ(v, 0.0f);
}

// --------------------------------------------------------------------------- noise

TEST(Audio, NoiseSnr) {
  const std::vector<float> x = sine(440, 16000, 32000, 0.3);
  const double px = audio::mean_power(x);
  auto snr = [&](const std::vector<float>& y) {
    double pn = 0;
    for (std::size_t i = 0; i < x.size(); ++i) pn += double(y[i] - x[i]) * (y[i] - x[i]);
    pn /= double(x.size());
    return 10 * std::log10(px / pn);
  };
  for (double s : {-5.0, 0.0, 10.0, 20.0, 40.0}) {
    auto y = audio::add_white_noise(x, s, 7);
    EXPECT_NEAR(snr(y), s, 0.5);
    EXPECT_EQ(y, audio::add_white_noise(x, s, 7));
    for (double e : {audio::kWhite, audio::kPink, audio::kBrown}) {
      auto nz = audio::coloured_noise(5000, e, 3);  // looped to 32000
      ASSERT_EQ(nz.size(), 5000u);
      EXPECT_NEAR(audio::mean_power(nz), 1.0, 1e-3);
      EXPECT_NEAR(snr(audio::mix_noise(x, nz, s)), s, 0.5);
    }
  }
  // Silent signal unchanged.
  std::vector<float> z(1000, 0.0f);
  EXPECT_EQ(audio::add_white_noise(z, 10, 1), z);
  EXPECT_EQ(audio::mix_noise(z, {1.0f}, 10), z);
  EXPECT_THROW(audio::mix_noise(x, {}, 10), InvalidArgument);
  EXPECT_THROW(audio::mix_noise(x, {0.0f, 0.0f}, 10), InvalidArgument);
}

TEST(Audio, ColouredNoiseSlope) {
  // Pink noise: more power below 500 Hz than white; brown even more.
  auto low_share = [](const std::vector<float>& v) {
    // one-pole low-pass energy share as a cheap spectral tilt proxy
    double lp = 0, e_lp = 0, e = 0;
    for (float s : v) {
      lp = 0.9 * lp + 0.1 * s;
      e_lp += lp * lp;
      e += double(s) * s;
    }
    return e_lp / e;
  };
  const double w = low_share(audio::coloured_noise(1 << 15, audio::kWhite, 1));
  const double p = low_share(audio::coloured_noise(1 << 15, audio::kPink, 1));
  const double b = low_share(audio::coloured_noise(1 << 15, audio::kBrown, 1));
  EXPECT_LT(w, p);
  EXPECT_LT(p, b);
  EXPECT_EQ(audio::coloured_noise(1000, 1.0, 5), audio::coloured_noise(1000, 1.0, 5));
}

TEST(Audio, Impulses) {
  const std::vector<float> x(16000 * 3, 0.01f);
  auto y = audio::add_impulses(x, 16000, 5.0, 0.9f, 11);
  int count = 0;
  for (float v : y)
    if (std::abs(v) == 0.9f) ++count;
  EXPECT_EQ(count, 15);
  EXPECT_EQ(y, audio::add_impulses(x, 16000, 5.0, 0.9f, 11));
  EXPECT_EQ(audio::add_impulses(x, 16000, 0.0, 0.9f, 11), x);
}

// --------------------------------------------------------------------------- features

TEST(Features, FrameCountsAndWindows) {
  for (double fps : {24.0, 25.0, 29.97, 30.0, 60.0}) {
    for (double dur : {0.05, 0.5, 1.0, 1.234, 3.7}) {
      for (int rate : {16000, 44100}) {
        const int64_t n = int64_t(std::llround(dur * rate));
        auto x = sine(300, rate, n, 0.2);
        features::Windows w = features::logmel_windows(x, rate, fps);
        SCOPED_TRACE(std::to_string(fps) + " fps, " + std::to_string(dur) + " s, " +
                     std::to_string(rate));
        ASSERT_EQ(w.frames, int(std::llround(double(n) / rate * fps)));
        ASSERT_EQ(w.window, 16);
        ASSERT_EQ(w.dim, 40);
        EXPECT_EQ(w.feature_type, "gdpnet-logmel40-v1");
        ASSERT_EQ(w.data.size(), std::size_t(w.frames) * 16 * 40);
        for (float v : w.data) ASSERT_TRUE(std::isfinite(v));
      }
    }
  }
}

TEST(Features, CutWindowsLayout) {
  const int F = 20, D = 3;
  MatR<float> m(F, D);
  for (int i = 0; i < F; ++i)
    for (int c = 0; c < D; ++c) m(i, c) = float(1 + i * 10 + c);
  features::Windows w = features::cut_windows(m, 60, "x");
  ASSERT_EQ(w.frames, F);
  for (int k = 0; k < F; ++k) {
    for (int r = 0; r < 16; ++r) {
      const int src = k - 8 + r;
      for (int c = 0; c < D; ++c) {
        const float want = (src >= 0 && src < F) ? m(src, c) : 0.0f;
        ASSERT_EQ(w.row(k, r)[c], want) << k << " " << r;
      }
    }
    for (int c = 0; c < D; ++c) ASSERT_EQ(w.row(k, 8)[c], m(k, c));
  }
  // Edge windows: window 0 rows 0..7 zero; last window rows 12..15 zero.
  for (int r = 0; r < 8; ++r) EXPECT_EQ(w.row(0, r)[0], 0.0f);
  for (int r = 12; r < 16; ++r) EXPECT_EQ(w.row(F - 1, r)[0], 0.0f);
}

TEST(Features, InterpolateRows) {
  // DeepSpeech-like: 50 fps -> 60 fps, VOCA duration n / 50.
  const int n = 100, D = 2;
  MatR<float> in(n, D);
  for (int j = 0; j < n; ++j) {
    in(j, 0) = float(j);
    in(j, 1) = float(2 * j + 1);
  }
  MatR<float> out = features::interpolate_rows(in, 50, 60);
  ASSERT_EQ(out.rows(), 120);
  for (int i = 0; i < 120; ++i) {
    const double pos = std::min(i * 50.0 / 60.0, double(n - 1));  // edge held
    EXPECT_NEAR(out(i, 0), pos, 1e-4);
    EXPECT_NEAR(out(i, 1), 2 * pos + 1, 1e-4);
  }
  EXPECT_EQ(features::interpolate_rows(in, 50, 29.97, 1.5).rows(), std::llround(1.5 * 29.97));
  EXPECT_THROW(features::interpolate_rows(in, 50, 0), InvalidArgument);
  EXPECT_THROW(features::interpolate_rows(in, -1, 60), InvalidArgument);
  EXPECT_EQ(features::interpolate_rows(MatR<float>(0, 4), 50, 60, 1.0).rows(), 60);
}

TEST(Features, ToneBurstAlignment) {
  // 3 s of silence with a 1 kHz burst from 1.50 s to 1.80 s.
  for (int rate : {16000, 48000}) {
    const int64_t n = 3 * rate;
    std::vector<float> x(n, 0.0f);
    // 10 ms raised-cosine ramps, so that the burst's edges do not splatter.
    const int64_t a = int64_t(1.5 * rate), b = int64_t(1.8 * rate), ramp = rate / 100;
    for (int64_t i = a; i < b; ++i) {
      double g = 1.0;
      if (i - a < ramp) g = 0.5 - 0.5 * std::cos(kPi * double(i - a) / ramp);
      if (b - 1 - i < ramp) g = 0.5 - 0.5 * std::cos(kPi * double(b - 1 - i) / ramp);
      x[i] = float(0.5 * g * std::sin(2 * kPi * 1000.0 * i / rate));
    }
    for (double fps : {24.0, 25.0, 30.0, 60.0}) {
      features::Windows w = features::logmel_windows(x, rate, fps);
      std::vector<double> energy(w.frames, 0.0);
      for (int k = 0; k < w.frames; ++k)
        for (int c = 0; c < w.dim; ++c) energy[k] += w.row(k, 8)[c];
      double hi = -1e30, lo = 1e30;
      for (double e : energy) {
        hi = std::max(hi, e);
        lo = std::min(lo, e);
      }
      const double half = 0.5 * (hi + lo);
      int first = -1, last = -1;
      for (int k = 0; k < w.frames; ++k)
        if (energy[k] > half) {
          if (first < 0) first = k;
          last = k;
        }
      SCOPED_TRACE(std::to_string(rate) + " Hz, " + std::to_string(fps) + " fps");
      EXPECT_NEAR(first, 1.5 * fps, 1.01);
      EXPECT_NEAR(last, 1.8 * fps, 1.01);
    }
  }
}

TEST(Features, DeterministicAndSilence) {
  std::vector<float> x = audio::add_white_noise(sine(220, 22050, 30000, 0.3), 10, 9);
  features::Windows a = features::logmel_windows(x, 22050, 30);
  features::Windows b = features::logmel_windows(x, 22050, 30);
  ASSERT_EQ(a.data.size(), b.data.size());
  EXPECT_EQ(std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(float)), 0);
  // Normalised bands: zero mean, unit std over the utterance.
  MatR<float> m = features::logmel(x.data(), int64_t(x.size()));
  for (int c = 0; c < m.cols(); ++c) {
    EXPECT_NEAR(m.col(c).cast<double>().mean(), 0.0, 1e-4);
    EXPECT_NEAR(std::sqrt(m.col(c).cast<double>().array().square().mean()), 1.0, 1e-3);
  }
  EXPECT_EQ(features::logmel_raw(x.data(), 16000).rows(), 101);
  // Silence: all-zero, finite.
  std::vector<float> z(8000, 0.0f);
  features::Windows s = features::logmel_windows(z, 16000, 60);
  EXPECT_EQ(s.frames, 30);
  for (float v : s.data) ASSERT_EQ(v, 0.0f);
  // Empty input: no frames. Bad arguments.
  EXPECT_EQ(features::logmel_windows({}, 16000, 60).frames, 0);
  EXPECT_THROW(features::logmel_windows(z, 16000, 0), InvalidArgument);
  EXPECT_THROW(features::logmel_windows(z, 0, 30), InvalidArgument);
  z[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(features::logmel_windows(z, 16000, 30), InvalidArgument);
}

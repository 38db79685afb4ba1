#include "gdpnet/synth/speech.h"

#include "gdpnet/common.h"

// GDPNET_WITH_ESPEAK=0 (CMake option GDPNET_WITH_ESPEAK=OFF, the portable module) builds
// the library without espeak-ng: synthesize() then says so, everything else is unchanged.
#ifndef GDPNET_WITH_ESPEAK
#define GDPNET_WITH_ESPEAK 1
#endif

#if !GDPNET_WITH_ESPEAK
#include <stdexcept>

namespace gdpnet::speech {

Utterance synthesize(const std::string&, const Voice&) {
  throw std::runtime_error(
      "synthesize: this build of gdpnet has no speech synthesiser (it was built without espeak-ng, "
      "as the portable module for Blender is). Speech synthesis, and so the synthetic corpus "
      "(python3 -m gdpnet synth / speak), needs the developer build: bash scripts/build.sh on "
      "Debian 12 with espeak-ng installed (bash scripts/setup.sh), see README.md");
}

}  // namespace gdpnet::speech

#else  // GDPNET_WITH_ESPEAK

#include <espeak-ng/speak_lib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <sys/wait.h>
#include <unistd.h>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <stdexcept>

namespace gdpnet::speech {

namespace {
std::mutex g_mutex;  // espeak-ng keeps global state: one synthesis at a time
int g_rate = 0;      // sample rate after initialisation, 0 before
// The utterance being synthesised (under g_mutex). Audio blocks can arrive with an event
// list holding only the terminator, so the target is not taken from the events' user_data.
Utterance* g_current = nullptr;

// Removes espeak-ng's stress and length marks from an IPA name; reports stress.
std::string clean_ipa(const std::string& raw, bool& stressed) {
  std::string out;
  stressed = false;
  for (size_t i = 0; i < raw.size();) {
    // U+02C8 (primary stress) and U+02CC (secondary stress): bytes CB 88 / CB 8C
    if (i + 1 < raw.size() && uint8_t(raw[i]) == 0xCB &&
        (uint8_t(raw[i + 1]) == 0x88 || uint8_t(raw[i + 1]) == 0x8C)) {
      stressed = true;
      i += 2;
      continue;
    }
    out += raw[i++];
  }
  return out;
}

int synth_callback(short* wav, int n, espeak_EVENT* events) {
  Utterance* u = g_current;
  if (!u) return 0;
  for (espeak_EVENT* e = events; e && e->type != espeakEVENT_LIST_TERMINATED; ++e) {
    if (e->type == espeakEVENT_PHONEME) {
      const char* s = e->id.string;
      const std::string raw(s, strnlen(s, sizeof(e->id.string)));
      PhonemeEvent p;
      p.ipa = clean_ipa(raw, p.stressed);
      p.start_s = e->audio_position / 1000.0;
      if (!p.ipa.empty()) u->phonemes.push_back(p);
    } else if (e->type == espeakEVENT_WORD) {
      u->words.push_back(WordEvent{e->text_position, e->length, e->audio_position / 1000.0});
    }
  }
  if (wav && n > 0)
    for (int i = 0; i < n; ++i) u->samples.push_back(float(wav[i]) / 32768.0f);
  return 0;  // 0 = continue synthesis
}

void ensure_initialized() {
  if (g_rate > 0) return;
  const int rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, nullptr,
                                     espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_PHONEME_IPA |
                                         espeakINITIALIZE_DONT_EXIT);
  if (rate <= 0)
    throw std::runtime_error("espeak-ng could not be initialised (is espeak-ng-data installed? "
                             "scripts/setup.sh installs it)");
  espeak_SetSynthCallback(synth_callback);
  g_rate = rate;
}

// Synthesis in the current process (the child of synthesize()).
Utterance synthesize_here(const std::string& text, const Voice& voice) {
  ensure_initialized();
  if (espeak_SetVoiceByName(voice.name().c_str()) != EE_OK)
    throw InvalidArgument("synthesize: espeak-ng has no voice '" + voice.name() +
                          "' (language codes such as en, en-us, de, fr; variants such as m3, f2)");
  espeak_SetParameter(espeakRATE, voice.rate_wpm, 0);
  espeak_SetParameter(espeakPITCH, voice.pitch, 0);
  espeak_SetParameter(espeakRANGE, voice.pitch_range, 0);
  Utterance u;
  u.sample_rate = g_rate;
  g_current = &u;
  const espeak_ERROR err = espeak_Synth(text.c_str(), text.size() + 1, 0, POS_CHARACTER, 0,
                                        espeakCHARS_UTF8, nullptr, nullptr);
  g_current = nullptr;
  if (err != EE_OK) throw std::runtime_error("espeak-ng failed to synthesise the text");
  std::stable_sort(u.phonemes.begin(), u.phonemes.end(),
                   [](const PhonemeEvent& a, const PhonemeEvent& b) { return a.start_s < b.start_s; });
  return u;
}

// A tiny byte stream for the child -> parent pipe.
struct Writer {
  std::string out;
  template <typename T> void pod(const T& v) { out.append(reinterpret_cast<const char*>(&v), sizeof(T)); }
  void str(const std::string& s) { pod(uint32_t(s.size())); out += s; }
};
struct Reader {
  const std::string& in;
  size_t pos = 0;
  template <typename T> T pod() {
    if (pos + sizeof(T) > in.size()) throw std::runtime_error("synthesize: truncated reply from the synthesis process");
    T v;
    std::memcpy(&v, in.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  std::string str() {
    const uint32_t n = pod<uint32_t>();
    if (pos + n > in.size()) throw std::runtime_error("synthesize: truncated reply from the synthesis process");
    std::string s = in.substr(pos, n);
    pos += n;
    return s;
  }
};

std::string encode(const Utterance& u) {
  Writer w;
  w.pod(uint8_t(0));  // 0 = ok
  w.pod(int32_t(u.sample_rate));
  w.pod(uint64_t(u.samples.size()));
  w.out.append(reinterpret_cast<const char*>(u.samples.data()), u.samples.size() * sizeof(float));
  w.pod(uint32_t(u.phonemes.size()));
  for (const auto& p : u.phonemes) {
    w.str(p.ipa);
    w.pod(p.start_s);
    w.pod(uint8_t(p.stressed));
  }
  w.pod(uint32_t(u.words.size()));
  for (const auto& x : u.words) {
    w.pod(int32_t(x.text_position));
    w.pod(int32_t(x.length));
    w.pod(x.start_s);
  }
  return w.out;
}

Utterance decode(const std::string& bytes) {
  Reader r{bytes};
  const uint8_t status = r.pod<uint8_t>();
  if (status == 1) throw InvalidArgument(r.str());
  if (status != 0) throw std::runtime_error(r.str());
  Utterance u;
  u.sample_rate = r.pod<int32_t>();
  const uint64_t n = r.pod<uint64_t>();
  if (n > (bytes.size() - r.pos) / sizeof(float)) throw std::runtime_error("synthesize: truncated audio from the synthesis process");
  u.samples.resize(size_t(n));
  std::memcpy(u.samples.data(), bytes.data() + r.pos, size_t(n) * sizeof(float));
  r.pos += size_t(n) * sizeof(float);
  const uint32_t np = r.pod<uint32_t>();
  for (uint32_t i = 0; i < np; ++i) {
    PhonemeEvent p;
    p.ipa = r.str();
    p.start_s = r.pod<double>();
    p.stressed = r.pod<uint8_t>() != 0;
    u.phonemes.push_back(p);
  }
  const uint32_t nw = r.pod<uint32_t>();
  for (uint32_t i = 0; i < nw; ++i) {
    WordEvent x;
    x.text_position = r.pod<int32_t>();
    x.length = r.pod<int32_t>();
    x.start_s = r.pod<double>();
    u.words.push_back(x);
  }
  return u;
}
}  // namespace

Utterance synthesize(const std::string& text, const Voice& voice) {
  require(text.find_first_not_of(" \t\r\n") != std::string::npos, "synthesize: the text is empty");
  require(voice.rate_wpm >= 80 && voice.rate_wpm <= 450,
          "synthesize: rate_wpm must be in 80..450, got " + std::to_string(voice.rate_wpm));
  require(voice.pitch >= 0 && voice.pitch <= 100 && voice.pitch_range >= 0 && voice.pitch_range <= 100,
          "synthesize: pitch and pitch_range must be in 0..100");
  std::lock_guard<std::mutex> lock(g_mutex);
  // espeak-ng carries state from one synthesis to the next (a second call of the same text
  // came out ~1% longer or shorter), and re-initialising it in-process hangs. So every
  // synthesis runs in a forked child that initialises espeak-ng afresh: identical input
  // gives identical samples, which makes the corpus reproducible. The parent never
  // initialises espeak-ng; the child only synthesises and writes to a pipe.
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error(std::string("synthesize: pipe failed: ") + std::strerror(errno));
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    throw std::runtime_error(std::string("synthesize: fork failed: ") + std::strerror(errno));
  }
  if (pid == 0) {  // child
    close(fds[0]);
    std::string reply;
    try {
      reply = encode(synthesize_here(text, voice));
    } catch (const InvalidArgument& e) {
      Writer w;
      w.pod(uint8_t(1));
      w.str(e.what());
      reply = w.out;
    } catch (const std::exception& e) {
      Writer w;
      w.pod(uint8_t(2));
      w.str(e.what());
      reply = w.out;
    }
    size_t done = 0;
    while (done < reply.size()) {
      const ssize_t k = write(fds[1], reply.data() + done, reply.size() - done);
      if (k <= 0) break;
      done += size_t(k);
    }
    close(fds[1]);
    _exit(0);
  }
  close(fds[1]);
  std::string bytes;
  char buf[65536];
  for (;;) {
    const ssize_t k = read(fds[0], buf, sizeof(buf));
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) break;
    bytes.append(buf, size_t(k));
  }
  close(fds[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || bytes.empty())
    throw std::runtime_error("synthesize: the espeak-ng synthesis process failed");
  return decode(bytes);
}

}  // namespace gdpnet::speech

#endif  // GDPNET_WITH_ESPEAK

#include "gdpnet/synth/articulation.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

namespace gdpnet::articulation {

namespace {
//                                    jaw   round protr spread close tuck
const std::map<std::string, Target>& table() {
  static const std::map<std::string, Target> t = {
      // open and mid vowels
      {"a", {0.85f, 0.0f, 0.0f, 0.30f, 0, 0}},  {"ɑ", {0.95f, 0.0f, 0.0f, 0.15f, 0, 0}},
      {"æ", {0.80f, 0.0f, 0.0f, 0.45f, 0, 0}},  {"ɐ", {0.65f, 0.0f, 0.0f, 0.20f, 0, 0}},
      {"ʌ", {0.65f, 0.0f, 0.0f, 0.15f, 0, 0}},  {"ɒ", {0.80f, 0.35f, 0.15f, 0.0f, 0, 0}},
      {"ɔ", {0.65f, 0.60f, 0.35f, 0.0f, 0, 0}},  {"o", {0.45f, 0.75f, 0.45f, 0.0f, 0, 0}},
      {"ɛ", {0.55f, 0.0f, 0.0f, 0.50f, 0, 0}},  {"e", {0.40f, 0.0f, 0.0f, 0.60f, 0, 0}},
      {"ə", {0.40f, 0.0f, 0.0f, 0.10f, 0, 0}},  {"ɜ", {0.45f, 0.10f, 0.05f, 0.10f, 0, 0}},
      {"ɚ", {0.35f, 0.25f, 0.15f, 0.0f, 0, 0}},  {"ɝ", {0.40f, 0.25f, 0.15f, 0.0f, 0, 0}},
      // close vowels
      {"i", {0.15f, 0.0f, 0.0f, 0.90f, 0, 0}},  {"ɪ", {0.25f, 0.0f, 0.0f, 0.70f, 0, 0}},
      {"u", {0.15f, 1.0f, 0.85f, 0.0f, 0, 0}},  {"ʊ", {0.25f, 0.75f, 0.55f, 0.0f, 0, 0}},
      {"y", {0.15f, 0.9f, 0.7f, 0.0f, 0, 0}},   {"ø", {0.35f, 0.8f, 0.6f, 0.0f, 0, 0}},
      {"œ", {0.50f, 0.6f, 0.4f, 0.0f, 0, 0}},   {"ɨ", {0.2f, 0.2f, 0.1f, 0.3f, 0, 0}},
      // bilabials: lips closed, jaw nearly shut
      {"p", {0.05f, 0.0f, 0.0f, 0.0f, 1.0f, 0}}, {"b", {0.05f, 0.0f, 0.0f, 0.0f, 1.0f, 0}},
      {"m", {0.05f, 0.0f, 0.0f, 0.0f, 1.0f, 0}},
      // labiodentals: lower lip under the upper teeth
      {"f", {0.12f, 0.0f, 0.0f, 0.0f, 0.0f, 1.0f}}, {"v", {0.12f, 0.0f, 0.0f, 0.0f, 0.0f, 1.0f}},
      // rounded consonants
      {"w", {0.15f, 0.95f, 0.80f, 0.0f, 0, 0}},  {"ʍ", {0.15f, 0.95f, 0.80f, 0.0f, 0, 0}},
      {"ɹ", {0.25f, 0.45f, 0.35f, 0.0f, 0, 0}},  {"r", {0.25f, 0.30f, 0.20f, 0.0f, 0, 0}},
      {"ʃ", {0.15f, 0.55f, 0.70f, 0.0f, 0, 0}},  {"ʒ", {0.15f, 0.55f, 0.70f, 0.0f, 0, 0}},
      {"tʃ", {0.15f, 0.55f, 0.70f, 0.0f, 0, 0}}, {"dʒ", {0.15f, 0.55f, 0.70f, 0.0f, 0, 0}},
      // dental, alveolar, palatal, velar, glottal
      {"θ", {0.20f, 0.0f, 0.0f, 0.15f, 0, 0}},  {"ð", {0.20f, 0.0f, 0.0f, 0.15f, 0, 0}},
      {"t", {0.15f, 0.0f, 0.0f, 0.25f, 0, 0}},  {"d", {0.15f, 0.0f, 0.0f, 0.25f, 0, 0}},
      {"n", {0.15f, 0.0f, 0.0f, 0.20f, 0, 0}},  {"l", {0.25f, 0.0f, 0.0f, 0.15f, 0, 0}},
      {"s", {0.10f, 0.0f, 0.0f, 0.45f, 0, 0}},  {"z", {0.10f, 0.0f, 0.0f, 0.45f, 0, 0}},
      {"ɾ", {0.20f, 0.0f, 0.0f, 0.2f, 0, 0}},   {"j", {0.15f, 0.0f, 0.0f, 0.60f, 0, 0}},
      {"k", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},  {"g", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},
      {"ɡ", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},  {"ŋ", {0.20f, 0.0f, 0.0f, 0.10f, 0, 0}},
      {"x", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},  {"ç", {0.15f, 0.0f, 0.0f, 0.5f, 0, 0}},
      {"h", {0.35f, 0.0f, 0.0f, 0.0f, 0, 0}},   {"ʔ", {0.20f, 0.0f, 0.0f, 0.0f, 0, 0}},
      // other languages' consonants (cross-language test set)
      {"ʁ", {0.25f, 0.20f, 0.15f, 0.0f, 0, 0}},  {"ʀ", {0.25f, 0.20f, 0.15f, 0.0f, 0, 0}},
      {"ɲ", {0.15f, 0.0f, 0.0f, 0.40f, 0, 0}},  {"ʎ", {0.20f, 0.0f, 0.0f, 0.40f, 0, 0}},
      {"β", {0.10f, 0.0f, 0.0f, 0.0f, 0.6f, 0}}, {"ɣ", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},
      {"ɥ", {0.15f, 0.90f, 0.70f, 0.0f, 0, 0}},  {"ʝ", {0.15f, 0.0f, 0.0f, 0.55f, 0, 0}},
      {"χ", {0.25f, 0.0f, 0.0f, 0.10f, 0, 0}},
      // pauses
      {"_", {0, 0, 0, 0, 0, 0}},
  };
  return t;
}

const Target kRest{0.05f, 0, 0, 0, 0, 0};

// UTF-8 length of the code point starting at byte c.
size_t utf8_len(unsigned char c) { return c < 0x80 ? 1 : c < 0xE0 ? 2 : c < 0xF0 ? 3 : 4; }

// Drops length, tie and diacritic marks espeak-ng may attach (ː ˑ ̃ ʲ ˞ ̩ ʰ ʷ -, the tie bar).
std::string strip_marks(const std::string& s) {
  static const char* marks[] = {"ː", "ˑ", "\u0303", "ʲ", "˞", "\u0329", "\u0361", "\u035C", "ʰ", "ʷ", "-"};
  std::string out = s;
  for (const char* m : marks)
    for (size_t p; (p = out.find(m)) != std::string::npos;) out.erase(p, std::strlen(m));
  return out;
}
}  // namespace

std::vector<std::string> split_segments(const std::string& ipa) {
  const std::string s = strip_marks(ipa);
  std::vector<std::string> out;
  for (size_t i = 0; i < s.size();) {
    // longest table key starting at i (keys are 1 or 2 code points)
    size_t best = 0;
    size_t one = utf8_len(static_cast<unsigned char>(s[i]));
    if (i + one < s.size()) {
      const size_t two = one + utf8_len(static_cast<unsigned char>(s[i + one]));
      if (table().count(s.substr(i, two))) best = two;
    }
    if (!best) best = std::min(one, s.size() - i);
    out.push_back(s.substr(i, best));
    i += best;
  }
  return out;
}

Target segment_target(const std::string& ipa, bool* known) {
  auto it = table().find(strip_marks(ipa));
  if (known) *known = it != table().end();
  return it == table().end() ? kRest : it->second;
}

MatR<float> track(const std::vector<speech::PhonemeEvent>& ph, double duration_s, double fps,
                  const Style& style, const Coarticulation& co) {
  require(fps > 0 && std::isfinite(fps), "articulation: fps must be positive");
  require(duration_s >= 0 && std::isfinite(duration_s), "articulation: duration must be >= 0");
  const int64_t frames = int64_t(std::llround(duration_s * fps));
  const double dt = 0.001;  // 1 ms grid
  const double lead = co.anticipation_s + style.timing_offset_s;
  const int64_t n = int64_t(std::ceil((duration_s + 0.5) / dt)) + 1;
  MatR<double> raw = MatR<double>::Zero(n, kChannels);  // rest outside the phonemes
  for (size_t i = 0; i < ph.size(); ++i) {
    const double t0 = ph[i].start_s - lead;
    const double t1 = (i + 1 < ph.size() ? ph[i + 1].start_s : std::min(duration_s, ph[i].start_s + 0.15)) - lead;
    const auto segs = split_segments(ph[i].ipa);
    if (segs.empty() || t1 <= t0) continue;
    for (size_t s = 0; s < segs.size(); ++s) {
      const Target tg = segment_target(segs[s]);
      const double a = t0 + (t1 - t0) * double(s) / double(segs.size());
      const double b = t0 + (t1 - t0) * double(s + 1) / double(segs.size());
      for (int64_t k = std::max<int64_t>(0, int64_t(std::ceil(a / dt))); k < std::min<int64_t>(n, int64_t(std::ceil(b / dt))); ++k)
        for (int c = 0; c < kChannels; ++c)
          if (c != kClose) raw(k, c) = tg[size_t(c)];
      if (tg[kClose] <= 0) continue;
      // The closure as it sounds (Coarticulation::closure_lead_s): [a, b] without the
      // anticipation (the style's offset kept), then the leads of the lips' own motion.
      double c0 = a + co.anticipation_s, c1 = b + co.anticipation_s;
      const bool released = segs[s] == "p" || (segs[s] == "b" && b - a < co.short_stop_s);
      if (co.stops_at_release && released) {
        c1 = c0;
        c0 -= co.stop_closure_s;
      }
      c0 -= co.closure_lead_s;
      c1 -= co.release_lead_s;
      for (int64_t k = std::max<int64_t>(0, int64_t(std::ceil(c0 / dt))); k < std::min<int64_t>(n, int64_t(std::ceil(c1 / dt))); ++k)
        raw(k, kClose) = std::max(raw(k, kClose), double(tg[kClose]));
    }
  }
  // Gaussian blend per channel, then sample at the frame times.
  MatR<float> out(frames, kChannels);
  for (int c = 0; c < kChannels; ++c) {
    const double sigma = (c == kClose || c == kTuck) ? co.lip_smoothing_s : co.smoothing_s;
    const int64_t half = int64_t(std::ceil(3 * sigma / dt));
    std::vector<double> w(size_t(2 * half + 1));
    double ws = 0;
    for (int64_t j = -half; j <= half; ++j) ws += (w[size_t(j + half)] = std::exp(-0.5 * std::pow(j * dt / sigma, 2)));
    for (int64_t f = 0; f < frames; ++f) {
      const int64_t k0 = int64_t(std::llround(double(f) / fps / dt));
      double acc = 0;
      for (int64_t j = -half; j <= half; ++j) {
        const int64_t k = k0 + j;
        acc += w[size_t(j + half)] * (k >= 0 && k < n ? raw(k, c) : 0.0);
      }
      out(f, c) = float(std::clamp(acc / ws * style.gain[size_t(c)], 0.0, 1.0));
    }
  }
  return out;
}

}  // namespace gdpnet::articulation

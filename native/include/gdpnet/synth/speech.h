// Speech synthesis with exact phoneme timing, through the espeak-ng library. This is
// the sound source of the synthetic talking-head corpus (docs/spec.md §5): every
// phoneme event carries the time at which espeak-ng starts to say it, so the mouth rig
// can be driven in sync with the audio it came from.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace gdpnet::speech {

/// An espeak-ng voice: language (e.g. "en", "en-us", "de", "fr"), an optional variant
/// ("m1".."m7", "f1".."f5", "klatt", ... from espeak-ng-data/voices/!v), and prosody.
struct Voice {
  std::string language = "en";
  std::string variant;     ///< empty: the language's default voice
  int rate_wpm = 160;      ///< words per minute, espeak-ng accepts 80..450
  int pitch = 50;          ///< base pitch 0..100
  int pitch_range = 50;    ///< intonation range 0..100
  /// "en+m3" style name as espeak-ng's SetVoiceByName takes it.
  std::string name() const { return variant.empty() ? language : language + "+" + variant; }
};

/// One phoneme as espeak-ng reports it: IPA name and start time.
struct PhonemeEvent {
  std::string ipa;      ///< IPA symbol(s), e.g. "h", "ə", "oʊ"; stress marks removed
  double start_s = 0;   ///< start time within the utterance's audio, seconds (ms resolution)
  bool stressed = false;  ///< carried a primary or secondary stress mark
};

/// One word: its character offset in the text and start time.
struct WordEvent {
  int text_position = 0;  ///< 1-based character position, as espeak-ng gives it
  int length = 0;         ///< characters
  double start_s = 0;
};

struct Utterance {
  std::vector<float> samples;  ///< mono, in [-1, 1]
  int sample_rate = 0;         ///< espeak-ng's native rate (22,050 Hz)
  std::vector<PhonemeEvent> phonemes;  ///< in time order
  std::vector<WordEvent> words;
  double duration_s() const { return sample_rate ? double(samples.size()) / sample_rate : 0.0; }
};

/// Synthesises `text` (UTF-8) with `voice`. Deterministic for the same text and voice.
/// Thread-safe (espeak-ng has global state: calls are serialised). Throws
/// gdpnet::InvalidArgument for empty text or an unknown voice, std::runtime_error when
/// espeak-ng cannot be initialised (message names the data path it tried).
Utterance synthesize(const std::string& text, const Voice& voice = {});

}  // namespace gdpnet::speech

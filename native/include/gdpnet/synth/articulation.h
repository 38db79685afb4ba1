// Phoneme-to-articulation targets and coarticulated per-frame trajectories: the
// "performance" side of the synthetic talking-head corpus (docs/spec.md §5). A mouth rig
// (separate) turns each frame's articulation vector into vertex displacements.
#pragma once

#include "gdpnet/common.h"
#include "gdpnet/synth/speech.h"

#include <array>
#include <string>
#include <vector>

namespace gdpnet::articulation {

/// The articulators, each a weight in [0, 1]:
///   jaw      jaw opening (1 = the rig's widest opening)
///   round    lip rounding (narrow, rounded aperture: /u/, /w/, /o/)
///   protrude lip protrusion (forward push: /u/, /w/, /ʃ/)
///   spread   lip spreading (wide lips: /i/, /e/)
///   close    lip closure (bilabials /p b m/: the lips press together)
///   tuck     lower lip tucked under the upper teeth (labiodentals /f v/)
enum Channel { kJaw, kRound, kProtrude, kSpread, kClose, kTuck, kChannels };
using Target = std::array<float, kChannels>;

/// Target of one IPA segment (one vowel, consonant or pause symbol, length marks
/// ignored). `known` (if given) is false for symbols the table lacks: they get the
/// neutral, slightly open rest target.
Target segment_target(const std::string& ipa, bool* known = nullptr);

/// Splits an espeak-ng IPA phoneme name (e.g. "aɪ", "tʃ", "oʊ", "iː") into the
/// table's segments, longest match first: diphthongs become two vowels, affricates stay one.
std::vector<std::string> split_segments(const std::string& ipa);

/// How targets blend into a continuous motion.
struct Coarticulation {
  double anticipation_s = 0.05;  ///< targets start this much before the phoneme's sound
  double smoothing_s = 0.035;    ///< Gaussian sigma of the blend (all channels but close/tuck)
  double lip_smoothing_s = 0.012;  ///< sigma for close and tuck, so short /p/ still closes
  double rest_lead_s = 0.12;     ///< time from rest to the first target and back at the end
  /// The close channel follows the sound of the closure itself, not the anticipation: the
  /// lips are shut while a bilabial's silence (/p b/) or murmur (/m/) sounds and part at
  /// its release. The hold starts this much before the closure sounds ...
  double closure_lead_s = 0.015;
  /// ... and ends this much before the release (the burst of /p b/, the vowel after /m/):
  /// with none the lips are half parted at the burst and fully 20 ms after it.
  double release_lead_s = 0.0;
  /// Whether a /p/ event marks the stop's release (espeak-ng: its silent closure lies at
  /// the end of the phoneme before) rather than the start of its closure (festival, flite).
  /// espeak-ng does the same with a /b/ shorter than short_stop_s; a longer /b/ is its
  /// voiced closure itself (the event at the closure's start, the burst at the next phoneme).
  bool stops_at_release = true;
  /// With stops_at_release: the length of the silent closure before the event.
  double stop_closure_s = 0.045;
  /// With stops_at_release: a /b/ event marks its release when the phoneme lasts less.
  double short_stop_s = 0.045;
};

/// A speaker's speaking style: gains on each channel (clamped to [0, 1] after scaling)
/// and a timing offset added to the anticipation.
struct Style {
  Target gain{1, 1, 1, 1, 1, 1};
  double timing_offset_s = 0.0;
};

/// Per-frame articulation (F, 6) with F = round(duration_s * fps): frame k samples time
/// k / fps. Phoneme i holds its target(s) from start_i - anticipation to
/// start_{i+1} - anticipation (a diphthong's two vowels split that interval); the
/// piecewise-constant track is blended with Gaussian kernels on a 1 ms grid. Before the
/// first phoneme and after the last the mouth is at rest (all zero).
/// The close channel instead holds each bilabial's closure as it sounds: from
/// c0 - closure_lead to c1 - release_lead, where [c0, c1] is [start_i, start_{i+1}] (for
/// /p/, and /b/ shorter than short_stop_s, with stops_at_release: [start_i - stop_closure,
/// start_i]); the style's timing offset shifts it too.
MatR<float> track(const std::vector<speech::PhonemeEvent>& phonemes, double duration_s, double fps,
                  const Style& style = {}, const Coarticulation& co = {});

}  // namespace gdpnet::articulation

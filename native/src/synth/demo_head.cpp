// The demo head generated in code; see gdpnet/demo_head.h for the contract.
#include "gdpnet/synth/demo_head.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

namespace gdpnet::mesh {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kProfiles = 5;   // at 0, 45, 90, 135, 180 degrees from the front
constexpr int kControls = 12;  // control points per profile
constexpr double kAxisZ = -0.045;  // the vertical axis the profiles are measured from

struct P2 {
  double r;  // distance from the axis, in the column's direction
  double y;  // height
};

// Profiles: (distance from the axis x = 0, z = kAxisZ; height), same anatomical
// landmark at the same index in every profile:
// 0 crown pole, 1 crown, 2 upper forehead, 3 brow, 4 eyes, 5 nose, 6 mouth,
// 7 lower lip / chin front, 8 chin bottom / jaw angle, 9 under the jaw, 10 throat,
// 11 neck bottom (the open boundary). Neck rows follow an ellipse centred at
// z = -0.07 with half-axes 0.056 (x) and 0.060 (z).
constexpr std::array<std::array<P2, kControls>, kProfiles> kProfile = {{
    // 0 degrees: the face (z = kAxisZ + r)
    {{{0.000, 0.135}, {0.055, 0.124}, {0.085, 0.095}, {0.098, 0.055}, {0.097, 0.020},
      {0.100, -0.015}, {0.100, -0.045}, {0.098, -0.072}, {0.090, -0.098}, {0.055, -0.111},
      {0.035, -0.128}, {0.038, -0.180}}},
    // 45 degrees: temples, cheeks, jaw
    {{{0.000, 0.135}, {0.055, 0.124}, {0.085, 0.095}, {0.095, 0.055}, {0.094, 0.020},
      {0.093, -0.015}, {0.087, -0.045}, {0.080, -0.072}, {0.068, -0.094}, {0.048, -0.108},
      {0.0387, -0.128}, {0.0417, -0.180}}},
    // 90 degrees: the side (x = r)
    {{{0.000, 0.135}, {0.050, 0.124}, {0.072, 0.095}, {0.079, 0.055}, {0.080, 0.020},
      {0.077, -0.015}, {0.071, -0.045}, {0.064, -0.072}, {0.058, -0.094}, {0.050, -0.108},
      {0.0509, -0.128}, {0.0539, -0.180}}},
    // 135 degrees
    {{{0.000, 0.135}, {0.060, 0.124}, {0.090, 0.095}, {0.102, 0.055}, {0.103, 0.020},
      {0.097, -0.015}, {0.087, -0.045}, {0.078, -0.072}, {0.070, -0.094}, {0.066, -0.108},
      {0.0716, -0.128}, {0.0746, -0.180}}},
    // 180 degrees: the back of the head and the nape (z = kAxisZ - r)
    {{{0.000, 0.135}, {0.065, 0.124}, {0.098, 0.095}, {0.112, 0.055}, {0.113, 0.020},
      {0.106, -0.015}, {0.095, -0.045}, {0.086, -0.070}, {0.080, -0.090}, {0.079, -0.108},
      {0.085, -0.128}, {0.088, -0.180}}},
}};

// Uniform Catmull-Rom segment between p1 and p2, t in [0, 1].
double catmull_rom(double p0, double p1, double p2, double p3, double t) {
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * (2.0 * p1 + (-p0 + p2) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 +
                (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3);
}

double gauss(double d, double sigma) { return std::exp(-0.5 * (d / sigma) * (d / sigma)); }

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

using Controls = std::array<P2, kControls>;

// The control points of the profile at angle phi (radians) from the front: Catmull-Rom
// across the five profiles, mirrored at 0 and 180 degrees (left-right symmetry).
Controls column_controls(double phi) {
  double a = std::fabs(std::remainder(phi, 2.0 * kPi)) / (kPi / 4.0);  // 0 .. 4
  a = std::clamp(a, 0.0, 4.0);
  const int seg = std::min(int(a), kProfiles - 2);
  const double t = a - seg;
  auto idx = [](int p) {  // mirror: profile -1 = 1, profile 5 = 3
    if (p < 0) return -p;
    if (p > kProfiles - 1) return 2 * (kProfiles - 1) - p;
    return p;
  };
  Controls c{};
  for (int k = 0; k < kControls; ++k) {
    const P2& p0 = kProfile[size_t(idx(seg - 1))][size_t(k)];
    const P2& p1 = kProfile[size_t(idx(seg))][size_t(k)];
    const P2& p2 = kProfile[size_t(idx(seg + 1))][size_t(k)];
    const P2& p3 = kProfile[size_t(idx(seg + 2))][size_t(k)];
    c[size_t(k)] = {catmull_rom(p0.r, p1.r, p2.r, p3.r, t), catmull_rom(p0.y, p1.y, p2.y, p3.y, t)};
  }
  return c;
}

// The profile curve at parameter u in [0, kControls - 1]. A mirrored phantom point at
// the crown makes the curve leave the pole horizontally (no cone); a linear phantom at
// the neck makes it end straight.
P2 eval_profile(const Controls& c, double u) {
  u = std::clamp(u, 0.0, double(kControls - 1));
  const int seg = std::min(int(u), kControls - 2);
  const double t = u - seg;
  auto at = [&](int k) -> P2 {
    if (k < 0) return {-c[1].r, c[1].y};
    if (k > kControls - 1) {
      const P2& a = c[kControls - 1];
      const P2& b = c[kControls - 2];
      return {2.0 * a.r - b.r, 2.0 * a.y - b.y};
    }
    return c[size_t(k)];
  };
  const P2 p0 = at(seg - 1), p1 = at(seg), p2 = at(seg + 1), p3 = at(seg + 2);
  return {catmull_rom(p0.r, p1.r, p2.r, p3.r, t), catmull_rom(p0.y, p1.y, p2.y, p3.y, t)};
}

// Row parameters u_0 = 0 (pole) .. u_rows = kControls - 1 (neck), spaced evenly along
// the front profile weighted by a density that is higher over the face, highest at the
// eyes (y 0.022), the brows (0.041), the nose (-0.012) and the mouth (-0.050): rows 2.6
// (eyes) to 4.5 mm (nose) apart there; a nose longer than 22 mm gets more rows.
std::vector<double> row_parameters(int rows, double nose_length) {
  const double nose = 0.6 + 1.5 * std::max(0.0, nose_length / 0.022 - 1.0);
  const Controls front = column_controls(0.0);
  const int n = 4000;
  std::vector<double> u(size_t(n) + 1), w(size_t(n) + 1, 0.0);
  P2 prev = eval_profile(front, 0.0);
  for (int s = 0; s <= n; ++s) {
    u[size_t(s)] = double(kControls - 1) * s / n;
    const P2 p = eval_profile(front, u[size_t(s)]);
    if (s > 0) {
      const double ds = std::hypot(p.r - prev.r, p.y - prev.y);
      const double ym = 0.5 * (p.y + prev.y);
      const double density = 1.0 + 0.9 * gauss(ym + 0.03, 0.045) + 2.6 * gauss(ym - 0.022, 0.011) +
                              1.2 * gauss(ym - 0.041, 0.007) + nose * gauss(ym + 0.012, 0.012) +
                              1.8 * gauss(ym + 0.050, 0.011) - 0.3 * smoothstep(-0.12, -0.17, ym);
      w[size_t(s)] = w[size_t(s) - 1] + ds * density;
    }
    prev = p;
  }
  std::vector<double> out(size_t(rows) + 1);
  int s = 0;
  for (int i = 0; i <= rows; ++i) {
    const double target = w[size_t(n)] * i / rows;
    while (s < n && w[size_t(s) + 1] < target) ++s;
    const double span = w[size_t(s) + 1] - w[size_t(s)];
    const double f = span > 0 ? std::clamp((target - w[size_t(s)]) / span, 0.0, 1.0) : 0.0;
    out[size_t(i)] = u[size_t(s)] + f * (u[size_t(s) + 1] - u[size_t(s)]);
  }
  out.front() = 0.0;
  out.back() = double(kControls - 1);
  return out;
}

// Column angles (radians from the front, mirror-symmetric: angle j and angle C - j are
// opposite). A density in the angle places them: that of phi = s - 0.4 sin(s) for
// s = 2 pi j / C (denser towards the front), raised by 45% from 15 to 38 degrees
// (the eyes, cheeks and mouth corners: columns about 3.2 mm apart there) and lowered
// at the back by as much; over the first 14 degrees (the mouth) it is unchanged.
std::vector<double> column_angles(int columns) {
  const int n = 8000;
  std::vector<double> a(size_t(n) + 1), w(size_t(n) + 1), bump(size_t(n) + 1), back(size_t(n) + 1);
  for (int i = 0; i <= n; ++i) {
    const double s = kPi * i / n;
    a[size_t(i)] = s - 0.4 * std::sin(s);
    bump[size_t(i)] = smoothstep(0.24, 0.30, a[size_t(i)]) * smoothstep(0.70, 0.62, a[size_t(i)]);
    back[size_t(i)] = smoothstep(1.9, 2.8, a[size_t(i)]);
  }
  // Integrals over the angle of the base density (ds) times the bump and the back ramp.
  double ib = 0.0, ik = 0.0;
  for (int i = 1; i <= n; ++i) {
    const double ds = kPi / n;
    ib += ds * 0.5 * (bump[size_t(i)] + bump[size_t(i) - 1]);
    ik += ds * 0.5 * (back[size_t(i)] + back[size_t(i) - 1]);
  }
  const double raise = 0.45, lower = raise * ib / ik;
  w[0] = 0.0;
  for (int i = 1; i <= n; ++i) {
    const double ds = kPi / n;
    const double d0 = 1.0 + raise * bump[size_t(i) - 1] - lower * back[size_t(i) - 1];
    const double d1 = 1.0 + raise * bump[size_t(i)] - lower * back[size_t(i)];
    w[size_t(i)] = w[size_t(i) - 1] + ds * 0.5 * (d0 + d1);
  }
  const int half = columns / 2;
  std::vector<double> out(static_cast<size_t>(columns));
  int i = 0;
  for (int j = 0; j <= half; ++j) {
    const double target = w[size_t(n)] * j / half;
    while (i < n && w[size_t(i) + 1] < target) ++i;
    const double span = w[size_t(i) + 1] - w[size_t(i)];
    const double f = span > 0 ? std::clamp((target - w[size_t(i)]) / span, 0.0, 1.0) : 0.0;
    out[size_t(j)] = a[size_t(i)] + f * (a[size_t(i) + 1] - a[size_t(i)]);
  }
  out[0] = 0.0;
  out[size_t(half)] = kPi;
  for (int j = half + 1; j < columns; ++j) out[size_t(j)] = 2.0 * kPi - out[size_t(columns - j)];
  return out;
}

// Face landmarks: the configuration's and those snapped to the grid (metres, on the
// base surface; the left eye, x > 0, the right one is its mirror image).
struct Landmarks {
  double eye_x = 0.031, eye_y = 0.022;  // eye centre: a grid vertex (the pupil)
  double mouth_y = -0.050, mouth_hw = 0.024;
  double nose = 0.022;  // nose length
};

// Eye opening (palpebral fissure): an almond around the eye centre, 28 mm wide, the
// upper lid 6.8 mm above the centre and the lower lid 4.8 mm below, the outer corner
// slightly raised. u, v: offsets from the eye centre (|x| - eye_x, y - eye_y).
constexpr double kEyeHalfWidth = 0.0140;
constexpr double kEyeTilt = 0.05;
double eyelid_q(double u) {
  const double t = u / kEyeHalfWidth;
  return std::fabs(t) < 1.0 ? std::pow(1.0 - t * t, 0.75) : 0.0;
}
double upper_lid(double u) { return 0.0068 * eyelid_q(u) + kEyeTilt * u; }
double lower_lid(double u) { return -0.0048 * eyelid_q(u) + kEyeTilt * u; }
// How far (u, v) lies inside the opening (metres; > 0 inside, < 0 outside).
double eye_inside(double u, double v) {
  return std::min({upper_lid(u) - v, v - lower_lid(u), kEyeHalfWidth - std::fabs(u)});
}
constexpr double kIrisRadius = 0.0060, kPupilRadius = 0.0020;

// Upper lip's and lower lip's red (vermilion) heights above and below the slit at x:
// a cupid's bow on the upper lip (a dip at the centre, peaks at +-5.5 mm), both
// tapering to the mouth corners at mouth_hw + 1.5 mm.
double mouth_corner(const Landmarks& L) { return L.mouth_hw + 0.0015; }
double lip_across(const Landmarks& L, double ax) {
  const double t = ax / mouth_corner(L);
  return t < 1.0 ? std::pow(1.0 - t * t, 0.6) : 0.0;
}
double upper_vermilion(const Landmarks& L, double ax) {
  return (0.0072 - 0.0012 * gauss(ax, 0.0026) + 0.0005 * gauss(ax - 0.0055, 0.0030)) * lip_across(L, ax);
}
double lower_vermilion(const Landmarks& L, double ax) { return 0.0095 * lip_across(L, ax); }

// Brow: a band above the eye from its head (u = -0.019, beside the nose) to its tail
// (u = +0.021); its lower edge (above the eye centre) arches highest a little outside
// the pupil; it is 9.5 mm tall at the head, thinning to 3 mm over the outer third.
constexpr double kBrowHead = -0.019, kBrowTail = 0.021;
double brow_bottom(double u) {
  const double t = (u - 0.006) / 0.025;
  return 0.0145 + 0.0035 * std::max(0.0, 1.0 - t * t);
}
double brow_thickness(double u) { return 0.0095 - 0.0065 * smoothstep(-0.012, 0.012, u); }

// Displacements (metres, along the outward normal) of the face's features at base
// point (x, y); each is zero away from its feature.
double eye_offset(const Landmarks& L, double ax, double y) {
  const double u = ax - L.eye_x, v = y - L.eye_y;
  const double r = std::hypot(u, v);
  const double open = smoothstep(-0.0020, 0.0020, eye_inside(u, v));
  double f = 0.0;
  // Orbit (socket), wider than the eyeball in it; the cornea bulges in the opening.
  f -= 0.0105 * gauss(u + 0.001, 0.0160) * gauss(v - 0.001, 0.0140);
  const double b = std::max(0.0, 1.0 - (r / 0.017) * (r / 0.017));
  f += 0.0065 * b * b;
  f += 0.0010 * open * gauss(r, 0.0045);
  f -= 0.0030 * open * gauss(r, 0.0030);  // the pupil, a shallow pit (reads as a gaze)
  // Lids: skin 3.5 mm (upper) and 1.5 mm (lower) thick over the eyeball, absent in the
  // opening, so that its edge is a step onto the eyeball; each lid is a band along the
  // opening's edge (7 mm tall above it, 3.5 mm below), thinning away from the edge.
  const double inside = eye_inside(u, v);
  const double upper = smoothstep(-0.003, 0.003, v - kEyeTilt * u);
  const double thick = 0.0015 + 0.0020 * upper, band = 0.0035 + 0.0035 * upper;
  const double along = smoothstep(kEyeHalfWidth + 0.003, kEyeHalfWidth - 0.003, std::fabs(u));
  f += thick * along * (1.0 - open) * smoothstep(-band, -0.4 * band, inside);
  // Upper lid crease above the lid.
  f -= 0.0008 * along * gauss(v - (upper_lid(u) + 0.0065), 0.0030);
  return f;
}

double brow_offset(const Landmarks& L, double x, double ax, double y) {
  const double u = ax - L.eye_x, v = y - L.eye_y;
  double f = 0.0;
  // Brow ridge over each eye and the glabella between them.
  f += 0.0045 * gauss(u + 0.002, 0.016) * gauss(v - 0.021, 0.0065);
  f += 0.0020 * gauss(x, 0.010) * gauss(v - 0.018, 0.008);
  // The hair of the brow, a thin layer along its line.
  const double in = smoothstep(kBrowHead - 0.003, kBrowHead + 0.002, u) *
                    smoothstep(kBrowTail + 0.003, kBrowTail - 0.002, u);
  f += 0.0008 * in * gauss(v - brow_bottom(u) - 0.5 * brow_thickness(u), 0.45 * brow_thickness(u));
  return f;
}

double nose_offset(const Landmarks& L, double x, double ax, double y) {
  // A ridge from the nasion (yn, between the eyes) to the tip (yt), gone by the
  // subnasale (ys): narrow at the bridge, wider at the tip; the tip's lobule, the
  // wings (alae) beside it with the groove around them, and the nostrils under it.
  const double k = L.nose / 0.022;
  const double yn = L.eye_y + 0.008, yt = -0.008, ys = -0.026;
  double h = 0.0, w = 0.011;
  if (y >= yt) {
    const double t = std::clamp((yn - y) / (yn - yt), 0.0, 1.0);
    h = 0.15 + 0.85 * std::pow(t, 1.4);
    if (y > yn) h = 0.15 * gauss(y - yn, 0.008);
    w = 0.0050 + 0.0040 * t;
  } else {
    h = 1.0 - smoothstep(yt, ys, y);
    h = h * (0.30 + 0.70 * h);
    w = 0.0090 - 0.0030 * smoothstep(yt, ys, y);
  }
  // A longer nose than the default is wider too, so that its tip stays round.
  const double widen = std::sqrt(std::max(1.0, k));
  double f = L.nose * h * gauss(x, w * widen);
  f += 0.0035 * k * gauss(x, 0.0065 * widen) * gauss(y - (yt + 0.001), 0.0055 * widen);
  // Alae, the alar groove around their top and outside, the nostrils.
  const double da = std::hypot(ax - 0.0150, 1.1 * (y + 0.0165));
  f += 0.0070 * k * gauss(ax - 0.0150, 0.0050) * gauss(y + 0.0165, 0.0045);
  f -= 0.0015 * k * gauss(da - 0.0080, 0.0016) * smoothstep(-0.024, -0.016, y);
  f -= 0.0040 * k * gauss(ax - 0.0070, 0.0030) * gauss(y + 0.0200, 0.0030);
  return f;
}

double cheek_offset(const Landmarks& L, double ax, double y) {
  double f = 0.0;
  // Cheekbones and cheeks.
  f += 0.0040 * gauss(ax - 0.047, 0.013) * gauss(y - 0.004, 0.008);
  f += 0.0050 * gauss(ax - 0.043, 0.016) * gauss(y + 0.022, 0.016);
  // Nasolabial fold: a groove from beside the ala to past the mouth corner, with the
  // cheek's fullness outside it.
  const double x0 = 0.021, y0 = -0.020, x1 = mouth_corner(L) + 0.009, y1 = L.mouth_y - 0.008;
  const double dx = x1 - x0, dy = y1 - y0;
  const double s = std::clamp(((ax - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy), 0.0, 1.0);
  const double ex = ax - (x0 + s * dx), ey = y - (y0 + s * dy);
  const double d = std::hypot(ex, ey);
  const double fade = std::sin(kPi * (0.15 + 0.85 * s));  // strongest in its upper half
  const double side = (ex * (-dy) + ey * dx) / std::hypot(dx, dy);  // < 0 outside the fold
  const double outside = smoothstep(0.002, -0.002, side);
  f -= 0.0011 * fade * gauss(d, 0.0025);
  f += 0.0012 * fade * outside * gauss(d - 0.006, 0.004);
  return f;
}

double mouth_offset(const Landmarks& L, double x, double ax, double y) {
  const double v = y - L.mouth_y;
  const double across = lip_across(L, ax);
  const double hu = std::max(upper_vermilion(L, ax), 1e-4), hl = std::max(lower_vermilion(L, ax), 1e-4);
  // Width of the lips' forward push: beyond the mouth corners, fading into the cheeks.
  const double wide = std::pow(std::max(0.0, 1.0 - (ax / (L.mouth_hw + 0.012)) * (ax / (L.mouth_hw + 0.012))), 1.5);
  double f = 0.0;
  // The skin around the mouth slopes forward from under the nose (ys) to the slit and
  // back below it. On it, the red of each lip is a rounded roll, zero at the slit and at
  // its border (a crease there: the slope changes) and fullest in between: a third of
  // the way up on the upper lip, in the middle of the fuller lower lip.
  const double ys = -0.026;
  if (v >= 0.0) {
    f += 0.0035 * wide * std::pow(std::clamp((ys - y) / (ys - L.mouth_y), 0.0, 1.0), 1.3);
    if (v < hu) f += 0.0030 * across * std::sqrt(std::sin(kPi * std::pow(1.0 - v / hu, 0.8)));
  } else {
    f += 0.0035 * wide * std::max(0.0, 1.0 + v / 0.014);
    if (-v < hl) f += 0.0050 * across * std::sqrt(std::sin(kPi * -v / hl));
  }
  f += 0.0005 * across * (gauss(v - hu, 0.0010) + gauss(v + hl, 0.0012));
  // The slit curls inwards; the corners are dimples.
  f -= 0.0012 * across * gauss(v, 0.0016);
  f -= 0.0018 * gauss(ax - mouth_corner(L), 0.0030) * gauss(v, 0.0035);
  // Philtrum: two ridges from the nose to the upper lip's border, a groove between.
  const double yb0 = L.mouth_y + upper_vermilion(L, 0.0);
  const double span = smoothstep(ys + 0.002, ys - 0.003, y) * smoothstep(yb0 - 0.0005, yb0 + 0.0025, y);
  const double t = std::clamp((ys - y) / (ys - yb0), 0.0, 1.0);
  f += span * (0.0010 * gauss(ax - (0.0035 + 0.0015 * t), 0.0020) - 0.0006 * gauss(x, 0.0025));
  // Groove under the lower lip, then the chin.
  f -= 0.0030 * gauss(x, 0.016) * gauss(v + 0.019, 0.0045);
  f += 0.0070 * gauss(x, 0.015) * gauss(y + 0.088, 0.009);
  return f;
}

// Displacement (metres, along the outward normal) of the features at base point
// (x, y, z) in column angle phi.
double feature_offset(const DemoHeadConfig& cfg, const Landmarks& L, double x, double y, double z, double phi) {
  const double front = smoothstep(0.25, 0.75, std::cos(phi));
  const double ax = std::fabs(x);
  double d = 0.0;
  if (front > 0.0)
    d += front * (eye_offset(L, ax, y) + brow_offset(L, x, ax, y) + nose_offset(L, x, ax, y) +
                  cheek_offset(L, ax, y) + mouth_offset(L, x, ax, y));
  if (cfg.ears) {
    const double side = smoothstep(0.85, 0.97, std::fabs(std::sin(phi)));
    d += 0.014 * side * gauss(y - 0.002, 0.019) * gauss(z + 0.058, 0.0105);
  }
  return d;
}

// The region of base point (x, y) in column angle phi (see Region).
uint8_t region_of(const Landmarks& L, double x, double y, double phi) {
  if (std::cos(phi) < 0.5) return kSkin;
  const double ax = std::fabs(x);
  const double u = ax - L.eye_x, v = y - L.eye_y;
  if (eye_inside(u, v) > 0.0) {
    const double r = std::hypot(u, v);
    return r < kPupilRadius ? kPupil : r < kIrisRadius ? kIris : kEyeWhite;
  }
  if (u >= kBrowHead && u <= kBrowTail && v >= brow_bottom(u) && v <= brow_bottom(u) + brow_thickness(u))
    return kBrows;
  const double vm = y - L.mouth_y;
  if (ax < mouth_corner(L) && vm <= upper_vermilion(L, ax) && vm >= -lower_vermilion(L, ax))
    return kLips;
  return kSkin;
}

}  // namespace

const char* region_name(int region) {
  static constexpr const char* kNames[kNumRegions] = {"skin", "lips", "brows", "eye_white", "iris", "pupil"};
  require(region >= 0 && region < kNumRegions,
          "region_name: region " + std::to_string(region) + " is not in 0 .. " + std::to_string(kNumRegions - 1));
  return kNames[region];
}

DemoHead make_demo_head(const DemoHeadConfig& cfg) {
  require(cfg.columns >= 24 && cfg.columns % 2 == 0 && cfg.columns <= 4096,
          "make_demo_head: columns must be even, in 24 .. 4096");
  require(cfg.rows >= 24 && cfg.rows <= 4096, "make_demo_head: rows must be in 24 .. 4096");
  require(std::isfinite(cfg.mouth_y) && cfg.mouth_y > -0.07f && cfg.mouth_y < -0.03f,
          "make_demo_head: mouth_y must be in (-0.07, -0.03)");
  require(cfg.mouth_half_width >= 0.010f && cfg.mouth_half_width <= 0.035f,
          "make_demo_head: mouth_half_width must be in 0.010 .. 0.035");
  require(cfg.mouth_gap > 0.0f && cfg.mouth_corner_gap > 0.0f && cfg.mouth_gap <= 0.01f &&
              cfg.mouth_corner_gap <= cfg.mouth_gap,
          "make_demo_head: need 0 < mouth_corner_gap <= mouth_gap <= 0.01");
  require(cfg.nose_length >= 0.0f && cfg.nose_length <= 0.04f,
          "make_demo_head: nose_length must be in 0 .. 0.04");
  require(std::isfinite(cfg.scale) && cfg.scale > 0.0f, "make_demo_head: scale must be > 0");

  const int C = cfg.columns, R = cfg.rows;
  const std::vector<double> u = row_parameters(R, cfg.nose_length);
  const std::vector<double> phi = column_angles(C);
  std::vector<Controls> ctrl(static_cast<size_t>(C));
  for (int j = 0; j < C; ++j) ctrl[size_t(j)] = column_controls(phi[size_t(j)]);

  // The mouth row: u_m where the front profile reaches mouth_y; the slit lies between
  // rows im and im + 1 with u[im] <= u_m < u[im + 1].
  const Controls& front = ctrl[0];
  double lo = 4.0, hi = 8.0;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (eval_profile(front, mid).y > cfg.mouth_y ? lo : hi) = mid;
  }
  const double um = 0.5 * (lo + hi);
  int im = 1;
  while (im + 1 <= R && u[size_t(im) + 1] <= um) ++im;
  require(im >= 3 && im + 3 <= R, "make_demo_head: too few rows around the mouth");
  const double dydu = std::fabs(eval_profile(front, um + 1e-4).y - eval_profile(front, um - 1e-4).y) / 2e-4;

  // Mouth columns: -k .. k around the front column 0, those within the mouth's width.
  const double hw = cfg.mouth_half_width;
  std::vector<double> mouth_x(static_cast<size_t>(C));
  for (int j = 0; j < C; ++j)
    mouth_x[size_t(j)] = eval_profile(ctrl[size_t(j)], um).r * std::sin(phi[size_t(j)]);
  int k = 0;
  while (k + 1 < C / 4 && std::fabs(mouth_x[size_t(k) + 1]) < hw) ++k;
  require(k >= 2, "make_demo_head: mouth narrower than the column spacing");

  // Per-vertex row parameters: across the mouth, rows im and im + 1 are pulled to the
  // slit (gap mouth_gap at the centre, mouth_corner_gap at the corners), rows im - 1
  // and im + 2 to halfway; the pull fades out past the corners.
  auto vertex_u = [&](int i, int j) {
    const double x = mouth_x[size_t(j)];
    if (i < im - 1 || i > im + 2 || std::cos(phi[size_t(j)]) <= 0.0) return u[size_t(i)];
    const double ax = std::fabs(x);
    const double pull = ax <= hw ? 1.0 : gauss(ax - hw, 0.010);
    const double gap_y = cfg.mouth_corner_gap +
                         (cfg.mouth_gap - cfg.mouth_corner_gap) *
                             std::sqrt(std::max(0.0, 1.0 - (x / hw) * (x / hw)));
    const double gap_u = gap_y / dydu;
    const double t_up = um - 0.5 * gap_u, t_dn = um + 0.5 * gap_u;
    double target = u[size_t(i)];
    if (i == im) target = t_up;
    if (i == im + 1) target = t_dn;
    if (i == im - 1) target = 0.5 * (u[size_t(im) - 2] + t_up);
    if (i == im + 2) target = 0.5 * (t_dn + u[size_t(im) + 3]);
    return (1.0 - pull) * u[size_t(i)] + pull * target;
  };

  // Base surface.
  const int64_t nv = 1 + int64_t(R) * C;
  auto vid = [&](int i, int j) -> int32_t {
    if (i == 0) return 0;
    return int32_t(1 + int64_t(i - 1) * C + ((j % C) + C) % C);
  };
  // (std::vector of Vector3d, not a row-major MatR: adding a Vector3d to a row of a
  // dynamic matrix trips GCC 12's -Warray-bounds inside Eigen under -march=native.)
  std::vector<Eigen::Vector3d> base(static_cast<size_t>(nv));
  base[0] = Eigen::Vector3d(0.0, eval_profile(front, 0.0).y, kAxisZ);
  for (int i = 1; i <= R; ++i)
    for (int j = 0; j < C; ++j) {
      const P2 p = eval_profile(ctrl[size_t(j)], vertex_u(i, j));
      const int32_t v = vid(i, j);
      base[size_t(v)] = Eigen::Vector3d(p.r * std::sin(phi[size_t(j)]), p.y,
                                        kAxisZ + p.r * std::cos(phi[size_t(j)]));
    }

  // Faces. Quads are split along a diagonal mirrored between the two halves (the
  // mesh is left-right symmetric); the mouth band (row im, intervals -k .. k-1) is
  // left out, which leaves the slit as a boundary loop.
  auto in_mouth = [&](int i, int j) {  // interval [j, j+1] of row band [i, i+1]
    if (i != im) return false;
    const int jj = j >= C / 2 ? j - C : j;
    return jj >= -k && jj <= k - 1;
  };
  // flip (row band i, interval j < C / 2): split that quad along the other diagonal
  // (and its mirror image likewise); none at first.
  std::vector<uint8_t> flip(size_t(R) * size_t(C / 2), 0);
  auto make_faces = [&]() {
    std::vector<std::array<int32_t, 3>> fs;
    fs.reserve(size_t(2 * R * C));
    for (int j = 0; j < C; ++j) fs.push_back({vid(0, 0), vid(1, j), vid(1, j + 1)});
    for (int i = 1; i < R; ++i)
      for (int j = 0; j < C; ++j) {
        if (in_mouth(i, j)) continue;
        const int32_t a = vid(i, j), b = vid(i + 1, j), c = vid(i + 1, j + 1), d = vid(i, j + 1);
        const bool left = j < C / 2;
        const bool f = flip[size_t(i) * size_t(C / 2) + size_t(left ? j : C - 1 - j)] != 0;
        if (left != f) {  // diagonal a-c
          fs.push_back({a, b, c});
          fs.push_back({a, c, d});
        } else {  // diagonal b-d
          fs.push_back({a, b, d});
          fs.push_back({b, c, d});
        }
      }
    return fs;
  };
  std::vector<std::array<int32_t, 3>> faces = make_faces();

  // Normals of the base surface (area-weighted, from the uncut grid's faces: the
  // slit's band is included so the lips' normals do not tilt at the hole).
  std::vector<Eigen::Vector3d> normal(static_cast<size_t>(nv), Eigen::Vector3d::Zero());
  auto add_normal = [&](int32_t a, int32_t b, int32_t c) {
    const Eigen::Vector3d& pa = base[size_t(a)];
    const Eigen::Vector3d n = (base[size_t(b)] - pa).cross(base[size_t(c)] - pa);
    normal[size_t(a)] += n;
    normal[size_t(b)] += n;
    normal[size_t(c)] += n;
  };
  for (const auto& f : faces) add_normal(f[0], f[1], f[2]);
  for (int j = -k; j < k; ++j) {  // split like the faces beside them: mirror-symmetric
    const int32_t a = vid(im, j), b = vid(im + 1, j), c = vid(im + 1, j + 1), d = vid(im, j + 1);
    if (j >= 0) {
      add_normal(a, b, c);
      add_normal(a, c, d);
    } else {
      add_normal(a, b, d);
      add_normal(b, c, d);
    }
  }

  // Landmarks: the eye centre is the front grid vertex nearest (0.031, 0.022), so that
  // the pupil is a vertex with the iris around it at any resolution.
  Landmarks L;
  L.mouth_y = cfg.mouth_y;
  L.mouth_hw = cfg.mouth_half_width;
  L.nose = cfg.nose_length;
  {
    double best = 1e300;
    for (int i = 1; i <= R; ++i)
      for (int j = 0; j < C / 4; ++j) {
        const Eigen::Vector3d& p = base[size_t(vid(i, j))];
        const double d = std::hypot(p.x() - 0.031, p.y() - 0.022);
        if (d < best) {
          best = d;
          L.eye_x = p.x();
          L.eye_y = p.y();
        }
      }
  }

  // Features along the normals.
  for (auto& n : normal) {
    const double len = n.norm();
    n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d(0, 1, 0);
  }
  std::vector<Eigen::Vector3d> pos(static_cast<size_t>(nv));
  for (int64_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d& p = base[size_t(v)];
    const double ph = v == 0 ? kPi : phi[size_t((v - 1) % C)];
    pos[size_t(v)] = p + feature_offset(cfg, L, p.x(), p.y(), p.z(), ph) * normal[size_t(v)];
  }

  // Each quad of the x > 0 half (and its mirror image) is split along the diagonal
  // whose midpoint lies nearer the featured surface at the quad's centre (when that is
  // nearer by over 0.25 mm), so that creases and ridges running across the grid (lids,
  // lip borders, the nose) follow the triangles instead of zigzagging over them.
  for (int i = 1; i < R; ++i)
    for (int j = 0; j < C / 2; ++j) {
      if (in_mouth(i, j)) continue;
      const int32_t a = vid(i, j), b = vid(i + 1, j), c = vid(i + 1, j + 1), d = vid(i, j + 1);
      const Eigen::Vector3d c0 = 0.25 * (base[size_t(a)] + base[size_t(b)] + base[size_t(c)] + base[size_t(d)]);
      const Eigen::Vector3d n0 =
          (normal[size_t(a)] + normal[size_t(b)] + normal[size_t(c)] + normal[size_t(d)]).normalized();
      const double ph = 0.5 * (phi[size_t(j)] + phi[size_t(j) + 1]);
      const Eigen::Vector3d centre = c0 + feature_offset(cfg, L, c0.x(), c0.y(), c0.z(), ph) * n0;
      const double ac = (0.5 * (pos[size_t(a)] + pos[size_t(c)]) - centre).norm();
      const double bd = (0.5 * (pos[size_t(b)] + pos[size_t(d)]) - centre).norm();
      if (bd < ac - 2.5e-4) flip[size_t(i) * size_t(C / 2) + size_t(j)] = 1;
    }
  faces = make_faces();

  DemoHead out;
  out.mesh.V.resize(nv, 3);
  for (int64_t v = 0; v < nv; ++v)
    for (int a = 0; a < 3; ++a) out.mesh.V(v, a) = float(pos[size_t(v)][a] * cfg.scale);
  out.mesh.F.resize(Eigen::Index(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f)
    for (int a = 0; a < 3; ++a) out.mesh.F(Eigen::Index(f), a) = faces[f][size_t(a)];

  // Loops and lip vertices.
  for (int j = -k; j <= k; ++j) out.mouth_loop.push_back(vid(im, j));
  for (int j = k; j >= -k; --j) out.mouth_loop.push_back(vid(im + 1, j));
  for (int j = 0; j < C; ++j) out.neck_loop.push_back(vid(R, j));
  for (int i = std::max(1, im - 3); i <= std::min(R, im + 4); ++i)
    for (int j = 0; j < C; ++j)
      if (std::cos(phi[size_t(j)]) > 0.0 && std::fabs(mouth_x[size_t(j)]) < hw + 0.008)
        out.lip_vertices.push_back(vid(i, j));
  std::sort(out.lip_vertices.begin(), out.lip_vertices.end());

  // Regions, from the base surface (the same landmarks as the features); the mouth
  // loop is lip.
  out.regions.assign(size_t(nv), uint8_t(kSkin));
  for (int64_t v = 1; v < nv; ++v) {
    const Eigen::Vector3d& p = base[size_t(v)];
    out.regions[size_t(v)] = region_of(L, p.x(), p.y(), phi[size_t((v - 1) % C)]);
  }
  for (int32_t v : out.mouth_loop) out.regions[size_t(v)] = kLips;
  return out;
}

}  // namespace gdpnet::mesh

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
// the front profile weighted by a density that is higher over the face.
std::vector<double> row_parameters(int rows) {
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
      const double density = 1.0 + 0.9 * gauss(ym + 0.03, 0.045) - 0.3 * smoothstep(-0.12, -0.17, ym);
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

// Column angle: denser towards the front (phi = 0), mirror-symmetric.
double column_angle(int j, int columns) {
  const double s = 2.0 * kPi * j / columns;
  return s - 0.4 * std::sin(s);
}

// Displacement (metres, along the outward normal) of the face features at base point
// (x, y, z) in column angle phi.
double feature_offset(const DemoHeadConfig& cfg, double x, double y, double z, double phi) {
  const double c = std::cos(phi);
  const double front = smoothstep(0.25, 0.75, c);
  const double ax = std::fabs(x);
  double d = 0.0;
  if (front > 0.0) {
    double f = 0.0;
    // Brow ridge and glabella.
    f += 0.0045 * gauss(ax - 0.029, 0.016) * gauss(y - 0.044, 0.0065);
    f += 0.0020 * gauss(x, 0.010) * gauss(y - 0.040, 0.008);
    // Eye sockets, eyeballs under closed lids, a lid crease.
    f -= 0.0130 * gauss(ax - 0.033, 0.014) * gauss(y - 0.024, 0.0105);
    f += 0.0085 * gauss(ax - 0.033, 0.0100) * gauss(y - 0.022, 0.0065);
    // Nose: a ridge from the nasion (y 0.030) to the tip (y -0.008), gone by the
    // subnasale (y -0.025); wider towards the tip; the alae beside it.
    const double yn = 0.030, yt = -0.008, ys = -0.025;
    double h = 0.0, w = 0.011;
    if (y >= yt) {
      const double t = std::clamp((yn - y) / (yn - yt), 0.0, 1.0);
      h = 0.12 + 0.88 * std::pow(t, 1.5);
      if (y > yn) h = 0.12 * gauss(y - yn, 0.007);
      w = 0.0062 + 0.0045 * t;
    } else {
      h = 1.0 - smoothstep(yt, ys, y);
      h = h * (0.35 + 0.65 * h);
    }
    f += cfg.nose_length * h * gauss(x, w);
    f += 0.0030 * gauss(x, 0.006) * gauss(y - yt, 0.005) * (cfg.nose_length / 0.022);
    f += 0.0060 * gauss(ax - 0.0145, 0.0055) * gauss(y + 0.017, 0.0045);
    // Cheekbones and cheeks.
    f += 0.0040 * gauss(ax - 0.047, 0.013) * gauss(y - 0.004, 0.008);
    f += 0.0050 * gauss(ax - 0.043, 0.016) * gauss(y + 0.022, 0.016);
    // Lips: upper and lower lip rolls across the mouth, the slit curling inwards.
    const double hw = cfg.mouth_half_width, ym = cfg.mouth_y;
    const double across = std::pow(std::max(0.0, 1.0 - (x / (hw + 0.004)) * (x / (hw + 0.004))), 1.2);
    f += 0.0055 * across * gauss(y - (ym + 0.0055), 0.0036);
    f += 0.0065 * across * gauss(y - (ym - 0.0068), 0.0048);
    f -= 0.0020 * across * gauss(y - ym, 0.0016);
    // Groove under the lower lip, then the chin.
    f -= 0.0030 * gauss(x, 0.016) * gauss(y - (ym - 0.022), 0.0045);
    f += 0.0070 * gauss(x, 0.015) * gauss(y + 0.088, 0.009);
    d += front * f;
  }
  if (cfg.ears) {
    const double side = smoothstep(0.85, 0.97, std::fabs(std::sin(phi)));
    d += 0.014 * side * gauss(y - 0.002, 0.019) * gauss(z + 0.058, 0.0105);
  }
  return d;
}

}  // namespace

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
  const std::vector<double> u = row_parameters(R);
  std::vector<double> phi(static_cast<size_t>(C));
  std::vector<Controls> ctrl(static_cast<size_t>(C));
  for (int j = 0; j < C; ++j) {
    phi[size_t(j)] = column_angle(j, C);
    ctrl[size_t(j)] = column_controls(phi[size_t(j)]);
  }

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
  std::vector<std::array<int32_t, 3>> faces;
  faces.reserve(size_t(2 * R * C));
  for (int j = 0; j < C; ++j) faces.push_back({vid(0, 0), vid(1, j), vid(1, j + 1)});
  for (int i = 1; i < R; ++i)
    for (int j = 0; j < C; ++j) {
      if (in_mouth(i, j)) continue;
      const int32_t a = vid(i, j), b = vid(i + 1, j), c = vid(i + 1, j + 1), d = vid(i, j + 1);
      if (j < C / 2) {
        faces.push_back({a, b, c});
        faces.push_back({a, c, d});
      } else {
        faces.push_back({a, b, d});
        faces.push_back({b, c, d});
      }
    }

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
  for (int j = -k; j < k; ++j) {
    add_normal(vid(im, j), vid(im + 1, j), vid(im + 1, j + 1));
    add_normal(vid(im, j), vid(im + 1, j + 1), vid(im, j + 1));
  }

  // Features along the normals.
  DemoHead out;
  out.mesh.V.resize(nv, 3);
  for (int64_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d& p = base[size_t(v)];
    Eigen::Vector3d n = normal[size_t(v)];
    const double len = n.norm();
    n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d(0, 1, 0);
    const double ph = v == 0 ? kPi : phi[size_t((v - 1) % C)];
    const Eigen::Vector3d q = p + feature_offset(cfg, p.x(), p.y(), p.z(), ph) * n;
    for (int a = 0; a < 3; ++a) out.mesh.V(v, a) = float(q[a] * cfg.scale);
  }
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
  return out;
}

}  // namespace gdpnet::mesh

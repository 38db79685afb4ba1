#include "gdpnet/mgcn/mesh_hierarchy.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace gdpnet::mesh {

namespace {

struct DoubleTraits : public OpenMesh::DefaultTraits {
  typedef OpenMesh::Vec3d Point;
  typedef OpenMesh::Vec3d Normal;
};
using OMesh = OpenMesh::TriMesh_ArrayKernelT<DoubleTraits>;

void check_mesh(const MatR<double>& V, const MatR<int32_t>& F, const std::string& what) {
  require(V.rows() > 0 && V.cols() == 3, what + ": vertices must be #V by 3 with #V > 0");
  require(F.rows() > 0 && F.cols() == 3, what + ": faces must be #F by 3 with #F > 0");
  require(V.allFinite(), what + ": vertex positions must be finite");
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      require(F(f, k) >= 0 && F(f, k) < V.rows(),
              what + ": face " + std::to_string(f) + " has vertex index " + std::to_string(F(f, k)) +
                  " outside [0, " + std::to_string(V.rows()) + ")");
}

/// One quadric-decimation step: the surviving vertices (ascending fine indices) and
/// the coarse faces in coarse indices.
void decimate(const MatR<double>& V, const MatR<int32_t>& F, int target, std::vector<int32_t>& kept,
              MatR<int32_t>& coarse_faces, int level) {
  OMesh m;
  std::vector<OMesh::VertexHandle> vh(size_t(V.rows()));
  for (Eigen::Index i = 0; i < V.rows(); ++i) vh[size_t(i)] = m.add_vertex(OMesh::Point(V(i, 0), V(i, 1), V(i, 2)));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const auto fh = m.add_face(vh[size_t(F(f, 0))], vh[size_t(F(f, 1))], vh[size_t(F(f, 2))]);
    require(fh.is_valid(), "mesh hierarchy level " + std::to_string(level) + ": face " + std::to_string(f) +
                               " is refused by OpenMesh (non-manifold or degenerate)");
  }
  OpenMesh::Decimater::DecimaterT<OMesh> dec(m);
  OpenMesh::Decimater::ModQuadricT<OMesh>::Handle quadric;
  dec.add(quadric);
  dec.module(quadric).unset_max_err();
  dec.initialize();
  dec.decimate_to(size_t(target));
  std::vector<int32_t> remap(size_t(V.rows()), -1);
  kept.clear();
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    if (!m.status(vh[size_t(i)]).deleted()) {
      remap[size_t(i)] = int32_t(kept.size());
      kept.push_back(int32_t(i));
    }
  std::vector<int32_t> tris;
  for (const auto& fh : m.faces()) {  // face handles in index order: deterministic
    if (m.status(fh).deleted()) continue;
    for (const auto& v : m.fv_range(fh)) tris.push_back(remap[size_t(v.idx())]);
  }
  coarse_faces = Eigen::Map<MatR<int32_t>>(tris.data(), Eigen::Index(tris.size() / 3), 3);
}

/// U (fine x coarse): every fine vertex projected onto its nearest coarse triangle.
void upsampling(const MatR<double>& Vf, const MatR<double>& Vc, const MatR<int32_t>& Fc,
                MatR<int32_t>& index, MatR<double>& weight) {
  const Eigen::Index n = Vf.rows();
  index.resize(n, 3);
  weight.resize(n, 3);
#pragma omp parallel for schedule(static)
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = Vf.row(i).transpose();
    double best = std::numeric_limits<double>::infinity();
    for (Eigen::Index f = 0; f < Fc.rows(); ++f) {
      const Eigen::Vector3d a = Vc.row(Fc(f, 0)).transpose(), b = Vc.row(Fc(f, 1)).transpose(),
                            c = Vc.row(Fc(f, 2)).transpose();
      // Cheap rejection: the triangle's bounding sphere is farther than the best so far.
      const Eigen::Vector3d centre = (a + b + c) / 3.0;
      const double radius = std::sqrt(std::max({(a - centre).squaredNorm(), (b - centre).squaredNorm(),
                                                (c - centre).squaredNorm()}));
      const double dc = (p - centre).norm() - radius;
      if (dc > 0 && dc * dc >= best) continue;
      const Eigen::Vector3d w = closest_barycentric(p, a, b, c);
      const double d2 = (p - (w[0] * a + w[1] * b + w[2] * c)).squaredNorm();
      if (d2 < best) {
        best = d2;
        for (int k = 0; k < 3; ++k) {  // element-wise: GCC warns on Eigen's masked AVX-512 copy
          index(i, k) = Fc(f, k);
          weight(i, k) = w[k];
        }
      }
    }
  }
}

SparseR from_rows(Eigen::Index rows, Eigen::Index cols, const MatR<int32_t>& index, const MatR<double>& weight) {
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(size_t(index.size()));
  for (Eigen::Index i = 0; i < index.rows(); ++i)
    for (Eigen::Index k = 0; k < index.cols(); ++k)
      if (weight(i, k) != 0.0) t.emplace_back(int(i), index(i, k), weight(i, k));
  SparseR s(rows, cols);
  s.setFromTriplets(t.begin(), t.end());
  return s;
}

SparseR selection(const std::vector<int32_t>& kept, Eigen::Index fine) {
  MatR<int32_t> idx = Eigen::Map<const MatR<int32_t>>(kept.data(), Eigen::Index(kept.size()), 1);
  return from_rows(Eigen::Index(kept.size()), fine, idx, MatR<double>::Ones(Eigen::Index(kept.size()), 1));
}

}  // namespace

std::vector<int> MeshHierarchy::sizes() const {
  std::vector<int> s;
  for (const auto& l : levels) s.push_back(int(l.V.rows()));
  return s;
}

Eigen::Vector3d closest_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // Ericson, Real-Time Collision Detection, 5.1.5: Voronoi regions of the triangle.
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return {0, 0, 1};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    const double w = d2 / (d2 - d6);
    return {1 - w, 0, w};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0 && (d4 - d3) + (d5 - d6) > 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - w, w};
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) {  // degenerate triangle: the closest of its vertices
    const double da = ap.squaredNorm(), db = bp.squaredNorm(), dcc = cp.squaredNorm();
    if (da <= db && da <= dcc) return {1, 0, 0};
    return db <= dcc ? Eigen::Vector3d(0, 1, 0) : Eigen::Vector3d(0, 0, 1);
  }
  const double v = std::clamp(vb / sum, 0.0, 1.0), w = std::clamp(vc / sum, 0.0, 1.0);
  return {std::max(0.0, 1 - v - w), v, w};
}

SparseR rescaled_laplacian(const MatR<int32_t>& F, int n) {
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(size_t(F.rows()) * 6);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      t.emplace_back(a, b, 1.0);
      t.emplace_back(b, a, 1.0);
    }
  SparseR A(n, n);
  A.setFromTriplets(t.begin(), t.end(), [](double, double) { return 1.0; });  // binary adjacency
  VecX<double> dinv = VecX<double>::Zero(n);
  for (int i = 0; i < n; ++i) {
    const double deg = double(A.outerIndexPtr()[i + 1] - A.outerIndexPtr()[i]);
    if (deg > 0) dinv[i] = 1.0 / std::sqrt(deg);
  }
  for (int i = 0; i < n; ++i)
    for (SparseR::InnerIterator it(A, i); it; ++it) it.valueRef() = -dinv[i] * dinv[it.col()];
  return A;
}

MeshHierarchy assemble_hierarchy(const MatR<double>& V0, const std::vector<MatR<int32_t>>& faces,
                                 const std::vector<std::vector<int32_t>>& kept,
                                 const std::vector<MatR<int32_t>>& up_index,
                                 const std::vector<MatR<double>>& up_weight) {
  const size_t L = faces.size();
  require(L >= 1 && kept.size() == L - 1 && up_index.size() == L - 1 && up_weight.size() == L - 1,
          "mesh hierarchy: inconsistent number of levels");
  MeshHierarchy h;
  h.levels.resize(L);
  h.levels[0].V = V0;
  for (size_t l = 0; l < L; ++l) {
    const std::string what = "mesh hierarchy level " + std::to_string(l);
    MeshLevel& lv = h.levels[l];
    if (l > 0) {
      const MatR<double>& Vf = h.levels[l - 1].V;
      const auto& k = kept[l - 1];
      require(!k.empty(), what + ": no vertices");
      lv.V.resize(Eigen::Index(k.size()), 3);
      for (size_t i = 0; i < k.size(); ++i) {
        require(k[i] >= 0 && k[i] < Vf.rows() && (i == 0 || k[i] > k[i - 1]),
                what + ": kept vertex " + std::to_string(i) + " is out of range or out of order");
        lv.V.row(Eigen::Index(i)) = Vf.row(k[i]);
      }
    }
    lv.F = faces[l];
    check_mesh(lv.V, lv.F, what);
    lv.laplacian = rescaled_laplacian(lv.F, int(lv.V.rows()));
  }
  for (size_t l = 0; l + 1 < L; ++l) {
    const std::string what = "mesh hierarchy up-sampling " + std::to_string(l);
    const Eigen::Index nf = h.levels[l].V.rows(), nc = h.levels[l + 1].V.rows();
    const MatR<int32_t>& idx = up_index[l];
    const MatR<double>& w = up_weight[l];
    require(idx.rows() == nf && idx.cols() == 3 && w.rows() == nf && w.cols() == 3,
            what + ": expected (" + std::to_string(nf) + ", 3) indices and weights");
    for (Eigen::Index i = 0; i < nf; ++i) {
      double s = 0;
      for (int k = 0; k < 3; ++k) {
        require(idx(i, k) >= 0 && idx(i, k) < nc, what + ": row " + std::to_string(i) + " has an index out of range");
        require(std::isfinite(w(i, k)) && w(i, k) >= -1e-6 && w(i, k) <= 1 + 1e-6,
                what + ": row " + std::to_string(i) + " has a weight outside [0, 1]");
        s += w(i, k);
      }
      require(std::abs(s - 1) < 1e-4, what + ": row " + std::to_string(i) + " does not sum to one");
    }
    h.kept.push_back(kept[l]);
    h.down.push_back(selection(kept[l], nf));
    h.up.push_back(from_rows(nf, nc, idx, w));
  }
  return h;
}

MeshHierarchy build_hierarchy(const MatR<double>& V, const MatR<int32_t>& F, const HierarchyConfig& config) {
  check_mesh(V, F, "mesh hierarchy");
  std::vector<MatR<int32_t>> faces{F}, up_index;
  std::vector<MatR<double>> up_weight;
  std::vector<std::vector<int32_t>> kept;
  MatR<double> Vl = V;
  for (size_t l = 0; l < config.factors.size(); ++l) {
    const double factor = config.factors[l];
    require(std::isfinite(factor) && factor > 1, "mesh hierarchy: factor " + std::to_string(l) + " must be > 1");
    const int target = std::max(3, int(std::ceil(double(Vl.rows()) / factor)));
    std::vector<int32_t> k;
    MatR<int32_t> Fc;
    decimate(Vl, faces.back(), target, k, Fc, int(l));
    require(Fc.rows() > 0, "mesh hierarchy level " + std::to_string(l + 1) + ": decimation left no faces");
    MatR<double> Vc(Eigen::Index(k.size()), 3);
    for (size_t i = 0; i < k.size(); ++i) Vc.row(Eigen::Index(i)) = Vl.row(k[i]);
    MatR<int32_t> idx;
    MatR<double> w;
    upsampling(Vl, Vc, Fc, idx, w);
    faces.push_back(Fc);
    kept.push_back(std::move(k));
    up_index.push_back(std::move(idx));
    up_weight.push_back(std::move(w));
    Vl = std::move(Vc);
  }
  return assemble_hierarchy(V, faces, kept, up_index, up_weight);
}

}  // namespace gdpnet::mesh

// Triangle meshes on disk (PLY, OBJ) and animation output (OBJ sequences).
//
// Reading and PLY writing go through OpenMesh; OBJ is written by hand (so that every
// float is printed with %.9g and reads back bit-identical). Vertex order is part of
// the contract: the FLAME topology is indexed by vertex number, so read_mesh returns
// the vertices exactly in file order, isolated (unreferenced) vertices included, and
// refuses (FormatError) any file that OpenMesh would silently change (see read_mesh).
#pragma once

#include "gdpnet/common.h"

#include <cstdint>
#include <string>
#include <vector>

namespace gdpnet::mesh {

/// A triangle mesh.
struct Mesh {
  MatR<float> V;    ///< V  #V by 3 vertex positions, in file order
  MatR<int32_t> F;  ///< F  #F by 3 triangles, 0-based indices into V, file orientation
};

/// Reads a mesh from `path`; the format is chosen by the extension (case-insensitive):
/// .ply (ascii, binary_little_endian, binary_big_endian) or .obj.
///
/// Inputs:
///   path  file to read
/// Returns:
///   Mesh with V  #V by 3 (#V = the file's vertex count, in file order, isolated
///   vertices kept) and F  #F by 3. A face with k > 3 sides (v0, v1, ..., v{k-1}) is
///   triangulated as the fan (v0, v1, v2), (v0, v2, v3), ..., (v0, v{k-2}, v{k-1}),
///   its triangles placed where the polygon was; faces keep their file order.
///
/// Vertex order: the file is first scanned by this function (PLY header counts, OBJ
/// 'v'/'f' lines); after OpenMesh has read it, the vertex and face counts must equal
/// the scanned ones. OpenMesh appends duplicated vertices for non-manifold faces and
/// drops faces with repeated or invalid indices; both are refused, never repaired.
///
/// Throws FormatError("read_mesh: <path>: <problem>") for: a missing/unopenable file,
/// an unsupported extension, a malformed header or file OpenMesh cannot read, a
/// truncated binary PLY, no vertices, non-finite coordinates, a face index out of
/// range, a face with fewer than 3 or repeated vertices, non-manifold faces.
Mesh read_mesh(const std::string& path);

/// Writes `mesh` to `path`, format by extension: .ply (binary little-endian, float
/// x y z and uchar/int32 face lists, written through OpenMesh) or .obj ("v x y z"
/// with %.9g, "f a b c" 1-based). Vertex order and count (isolated vertices too) are
/// kept; PLY floats are stored bit-exactly, OBJ floats read back bit-identical.
/// The file is written to a temporary name next to `path`, then renamed over it.
///
/// Throws InvalidArgument for a mesh that is not #V by 3 / #F by 3, has an index out
/// of range, or (PLY only) a face OpenMesh refuses (degenerate or non-manifold);
/// FormatError for an unsupported extension or an I/O failure.
void write_mesh(const std::string& path, const Mesh& mesh);

/// Writes one OBJ per frame: dir/prefix_000000.obj, dir/prefix_000001.obj, ...
/// (creating `dir` when needed), each with the vertices of that frame and the faces
/// of `topology`.
///
/// Inputs:
///   dir       output folder
///   prefix    file name prefix
///   frames    F by N by 3 floats, row-major (frame, vertex, xyz)
///   n_frames  F
///   topology  mesh whose F gives the faces; N = topology.V.rows()
/// Returns the paths written, in frame order.
/// Throws InvalidArgument (null frames, negative F, bad topology, non-finite values)
/// or FormatError (I/O).
std::vector<std::string> write_obj_sequence(const std::string& dir, const std::string& prefix,
                                            const float* frames, int64_t n_frames,
                                            const Mesh& topology);

}  // namespace gdpnet::mesh

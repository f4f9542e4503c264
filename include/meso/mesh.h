// Triangle meshes: the base surface the shell is extruded from. Generators, file loading (assimp),
// angle-weighted normals and uv generation.
#pragma once
#include <array>
#include <cstdint>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "meso/params.h"

namespace meso {

// Indexed triangles. Vertices carry position, normal and uv; a vertex duplicated along a uv seam or a
// normal crease (as real files do) is legal: the shell welds by position (DESIGN section 3).
struct TriangleMesh {
    std::vector<glm::vec3> positions;
    std::vector<glm::vec3> normals;  // per vertex; empty until computed or loaded
    std::vector<glm::vec2> uvs;      // per vertex; empty when the source has none
    std::vector<uint32_t> indices;   // 3 per triangle

    size_t vertex_count() const { return positions.size(); }
    size_t triangle_count() const { return indices.size() / 3; }
    bool has_uv() const { return !uvs.empty(); }
};

// Axis-aligned box and bounding sphere (centre of the box, radius to its farthest vertex).
struct Bounds {
    glm::vec3 lo{0.0f}, hi{0.0f};
    glm::vec3 centre{0.0f};
    float radius = 0.0f;
};
Bounds compute_bounds(const std::vector<glm::vec3>& positions);

// Sum of the triangles' areas, in double.
double surface_area(const TriangleMesh& mesh);

// Angle-weighted vertex normals of indexed triangles (3 indices each); zero for a vertex no usable
// triangle touches.
std::vector<glm::vec3> angle_weighted_normals(std::span<const glm::vec3> positions,
                                              std::span<const uint32_t> indices);

// Angle-weighted vertex normals over the mesh's own indexing (no welding); +y where undefined.
void compute_normals(TriangleMesh& mesh);

// Auto: an atlas of near-planar charts (generate_uv_atlas), in object units.
enum class UvMode { Spherical, Cylindrical, Planar, Auto };
UvMode parse_uv_mode(const std::string& text);  // throws Error listing the valid names
const char* to_string(UvMode mode);

// Replaces the uvs with generated ones. The result has one vertex per triangle corner so that a
// triangle straddling the wrap-around seam gets u values on one side of it (no smeared strip).
void generate_uv(TriangleMesh& mesh, UvMode mode);

// How far a uv map (scaled by the tiling: the texture coordinates a shell uses) is from one texel
// density (over the triangles, area-weighted): the spread of the
// density sqrt(uv area / surface area) as its 90th over 10th percentile, and the mean anisotropy (the
// larger over the smaller singular value of the map from uv to the surface). A map in object units
// with no stretch measures 1 and 1. Degenerate uv triangles (zero uv area over a surface) count as
// kDegenerateAnisotropy and a density of zero.
struct UvStretch {
    static constexpr double kDegenerateAnisotropy = 100.0;
    bool measured = false;  // false: no uv, or no triangle with an area
    float density_spread = 1.0f, anisotropy = 1.0f;
    float degenerate_fraction = 0.0f;  // of the area
    float texels_per_unit = 1.0f;      // the median density: uv units per object unit
};
UvStretch measure_uv(const TriangleMesh& mesh, glm::vec2 tiling = {1.0f, 1.0f});  // of uv * tiling

// Rescales each chart of the mesh's uv (triangles joined across edges whose ends share position and
// uv) so that its uv area equals its surface area: uv in object units, one density across charts
// (an atlas packs its charts at whatever scale fits). Vertices charts share at a corner are split.
// Returns the number of charts.
size_t normalize_uv_density(TriangleMesh& mesh);

// Replaces the uv with an atlas of near-planar charts: grown over edge neighbours from the largest
// triangles, each takes the triangles within 37 degrees of its seed's normal and projects them onto
// the seed's plane (stretch at most 1.25, in object units), v along `up` as seen in that plane. A
// tiling texture needs no packing: charts may overlap in uv. Returns the number of charts.
size_t generate_uv_atlas(TriangleMesh& mesh, glm::vec3 up = {0.0f, 1.0f, 0.0f});

// Splits every edge longer than max_edge at its midpoint (a triangle into 2, 3 or 4, conforming: an
// edge is split from both sides at the same point), pass after pass, while the triangle count stays
// under max_triangles. The surface is unchanged; uv and normals interpolate. Returns the vertices
// added (after the mesh's own, in order; with `parents`, each one's two edge ends, appended). A fitted
// shell varies its thickness per vertex: on long edges it would thin a whole large triangle for a
// conflict at one corner.
size_t refine_long_edges(TriangleMesh& mesh, float max_edge, size_t max_triangles,
                         std::vector<std::array<uint32_t, 2>>* parents = nullptr);

// Winds every part of the mesh (connected across edges two triangles share, vertices welded by
// position) consistently, and outward: a closed part so that it encloses a positive volume, an open
// one as most of its area is wound in the file. Returns what it reversed.
struct Orientation {
    size_t parts = 0, parts_changed = 0, reversed_triangles = 0;
};
Orientation orient_outward(TriangleMesh& mesh);

// Checks the mesh for non-finite values and out-of-range indices; throws Error naming `what`.
void validate(const TriangleMesh& mesh, const std::string& what);

// Generators, by spec "NAME:key=value...". Names: sphere (uv sphere), icosphere, plane, cylinder
// (open tube), torus, vase, crease, teapot.
TriangleMesh generate_mesh(const Params& params);
std::vector<std::string> mesh_generator_names();
std::vector<ParamInfo> mesh_generator_params(const std::string& name);
// The keys with their ranges (meso meshes).
std::vector<ParamDoc> mesh_generator_docs(const std::string& name);
// The file extensions the loader reads ("obj", "ply", ...).
std::vector<std::string> mesh_file_extensions();

TriangleMesh make_uv_sphere(float radius, int segments, int rings);
TriangleMesh make_icosphere(float radius, int subdivisions);
TriangleMesh make_plane(float size, int cells);
TriangleMesh make_cylinder(float radius, float height, int segments, int rings);
TriangleMesh make_torus(float major_radius, float minor_radius, int segments, int sides);
// The paper's vase (Table 1: 8640 triangles at 72 x 60): a bulb, a neck and a flared lip.
TriangleMesh make_vase(float height, int segments, int rings);
// Figure 5: an open cylinder with a sharp V-shaped crease around its middle (`depth` of the groove as a
// fraction of the radius); the crease is a ring of vertices where the surface normal jumps.
TriangleMesh make_creased_cylinder(float radius, float height, float depth, int segments, int rings);
// The Utah teapot from Newell's 32 Bezier patches (y up, `height` tall, lid and bottom included), with
// grids sized to come as close as they can to `triangles` (the paper's teapot has 2142). The spout and
// handle are cut `clearance` outside the body instead of piercing it, so the surface never intersects
// itself; a clearance above the shell thickness keeps their shells apart from the body's. uv: u once
// around the body and lid, a quarter around each tube (so a u tiling that is a multiple of 4 is
// seamless); v along them, at one texel density.
TriangleMesh make_teapot(float height, int triangles, float clearance);

// How files are loaded. A third-party importer can crash, assert, loop or allocate without bound on a
// malformed file; isolated, it runs in a child process whose address space is capped at max_memory
// bytes and its processor time at max_seconds, and any of those becomes an Error.
struct LoadOptions {
    bool isolate = true;
    size_t max_memory = default_max_memory();
    int max_seconds = 600;
    static size_t default_max_memory();
};

// Loads every mesh of a file (OBJ, PLY, STL, glTF/GLB, Collada, ... through assimp), node transforms
// applied, triangulated, merged. Throws Error("path", problem) on a missing, unreadable or malformed
// file, one with no triangle, one that declares more than its size can hold, or one the importer
// crashes on or cannot load within the memory budget.
// What a file says about itself: its up axis ('y' or 'z'), from its metadata where it has one (FBX),
// else by its format's convention (Blender, STL, 3DS, 3MF, AMF, IFC, OpenGEX, DXF: z), else y.
struct MeshFileInfo {
    char up_axis = 'y';
    std::string up_axis_source;  // "the file's metadata", "the convention of .blend files", "the default"
};
TriangleMesh load_mesh(const std::string& path, const LoadOptions& options = {},
                       MeshFileInfo* info = nullptr);

// Turns a Z-up mesh Y-up ((x, y, z) -> (x, z, -y): a right-handed quarter turn about x, so that a
// Z-up file's front, -y, faces +z, where the default view looks from).
void z_up_to_y_up(TriangleMesh& mesh);

// A generator spec or a file path, as given to --mesh.
TriangleMesh make_mesh(const std::string& spec_or_path, const LoadOptions& options = {},
                       MeshFileInfo* info = nullptr);  // info: files only
// Whether make_mesh takes it as a generator spec (a generator's name, and no such file).
bool is_mesh_generator_spec(const std::string& spec_or_path);

// A mesh file's motion (docs/scene-format.md, "mesh_animation"): where its vertices are at any time, in
// the order make_mesh gives them for the rest pose. Nothing is baked: a frame is evaluated (or read)
// when it is asked for.
class MeshMotion {
  public:
    virtual ~MeshMotion() = default;
    // Seconds of one cycle; a time past it wraps (an animation loops, a sequence starts again).
    virtual float duration() const = 0;
    // The positions at `time`; throws Error naming the file (a frame whose topology differs).
    virtual std::vector<glm::vec3> positions(float time) const = 0;
    // "48 frames of f_%04d.obj at 24 fps", "animation 'Walk', 2.5 s: 3 nodes, 12 bones, 2 morph targets".
    virtual std::string description() const = 0;
};

struct MotionOptions {
    // An animation of a file by name or by number ("" the first; "none": no motion).
    std::string animation;
    float fps = 24.0f;  // a numbered sequence's frames per second
    LoadOptions load;
};
// The motion of `spec`: a numbered sequence of mesh files ("frames/f_%04d.obj", any format load_mesh
// reads, the same triangles in every frame) or the node, skeletal (skinning) and morph-target animation
// of a file assimp reads (glTF, FBX, Collada, ...). Null where it has none (a generator, a file without
// animation, or animation "none"). Throws Error naming the file and the problem (no animation of that
// name, listing those it has).
std::shared_ptr<const MeshMotion> load_mesh_motion(const std::string& spec,
                                                   const MotionOptions& options = {});
// Whether --mesh names a numbered sequence (one %d); make_mesh reads its first frame.
bool is_mesh_sequence(const std::string& spec);

// Writes a Wavefront OBJ (positions, uvs, normals), through a temporary file and rename.
void save_obj(const TriangleMesh& mesh, const std::string& path);

}  // namespace meso

// Mesh files through assimp: every mesh of the scene, node transforms applied, merged into one.
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <new>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/numbered_files.h"
#include "mesh/assimp_walk.h"
#include "mesh/ply.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

// Points and lines are dropped; we keep triangles only. Identical vertices are joined so that the
// file's own indexing survives, but the shell welds by position anyway.
unsigned assimp_walk::import_flags() {
    return aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_SortByPType;
}

// Checks and normalises what a loader produced.
static TriangleMesh finish_loaded(TriangleMesh out, const std::string& path);

namespace {

// An OFF header's counts against the file's size: each vertex takes at least 6 bytes of text ("0 0 0\n")
// and each face 8 ("3 0 1 2\n"), so a 309-byte file cannot hold 353,535,235,358 vertices. Refused
// before any importer allocates for them.
void check_off_counts(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string word;
    auto next = [&]() -> bool {
        while (in >> word) {
            if (word[0] == '#') {
                std::getline(in, word);
                continue;
            }
            return true;
        }
        return false;
    };
    if (!next()) return;
    if (word.find("OFF") == std::string::npos) return;  // not a header we know: the importer decides
    double counts[2];
    for (double& c : counts) {
        if (!next()) return;
        char* end = nullptr;
        c = std::strtod(word.c_str(), &end);
        if (end == word.c_str() || *end != 0) return;
    }
    std::error_code ec;
    const double size = double(std::filesystem::file_size(path, ec));
    if (!(counts[0] >= 0.0 && counts[1] >= 0.0) || 6.0 * counts[0] + 8.0 * counts[1] > size + 64.0)
        throw Error(path, "declares " + std::to_string((long long)counts[0]) + " vertices and " +
                              std::to_string((long long)counts[1]) + " faces, more than its " +
                              std::to_string((long long)size) + " bytes can hold");
}

// Every mesh of the scene under every node that names it, with the node's transform (normals by its
// inverse transpose), as one mesh. Walks the tree itself rather than asking assimp to pretransform
// (its PretransformVertices step asserts on some files' node graphs), and checks what assimp returned.
void gather(const aiScene* scene, TriangleMesh& out, bool& all_uv, bool& all_normals,
            const std::string& path) {
    auto visit = [&](const aiNode*, const aiMatrix4x4& world, const aiMesh* mesh) {
        aiMatrix3x3 normal_matrix(world);
        normal_matrix.Inverse().Transpose();
        const bool uv = mesh->HasTextureCoords(0), normals = mesh->HasNormals();
        if (!uv) all_uv = false;
        if (!normals) all_normals = false;
        const uint32_t base = uint32_t(out.positions.size());
        for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
            const aiVector3D p = world * mesh->mVertices[v];
            out.positions.emplace_back(p.x, p.y, p.z);
            out.uvs.emplace_back(uv ? mesh->mTextureCoords[0][v].x : 0.0f,
                                 uv ? mesh->mTextureCoords[0][v].y : 0.0f);
            const aiVector3D n = normals ? normal_matrix * mesh->mNormals[v] : aiVector3D(0.0f);
            out.normals.emplace_back(n.x, n.y, n.z);
        }
        for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
            const aiFace& face = mesh->mFaces[f];
            if (face.mNumIndices != 3 || !face.mIndices) continue;
            for (int c = 0; c < 3; ++c) {
                if (face.mIndices[c] >= mesh->mNumVertices) throw Error(path, "triangle index out of range");
                out.indices.push_back(base + face.mIndices[c]);
            }
        }
    };
    assimp_walk::walk_scene(
        scene, [](const aiNode* n) { return n->mTransformation; }, visit, path);
}

// The up axis a file's metadata declares (FBX: UpAxis 1 or 2 with UpAxisSign): 'y', 'z' or 0.
char metadata_up_axis(const aiScene* scene) {
    if (!scene->mMetaData) return 0;
    int32_t axis = -1, sign = 1;
    if (!scene->mMetaData->Get("UpAxis", axis)) return 0;
    scene->mMetaData->Get("UpAxisSign", sign);
    if (sign < 0) return 0;  // a downward axis: leave it to the caller
    return axis == 1 ? 'y' : axis == 2 ? 'z' : 0;
}

TriangleMesh import_with_assimp(const std::string& path, char* up_axis = nullptr) {
    Assimp::Importer importer;
    importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const aiScene* scene = importer.ReadFile(path, assimp_walk::import_flags());
    if (!scene || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) {
        std::string why = importer.GetErrorString();
        // (A file read whole whose scene places no mesh, a library of lights, cameras, materials or
        // animation, comes back flagged incomplete, with no error.)
        if (why.empty() && scene)
            why =
                "holds no scene of meshes to draw (assimp reads it as incomplete: lights, cameras, "
                "materials or animation only)";
        if (why.empty()) why = "unreadable or unsupported mesh file";
        throw Error(path, why);
    }
    TriangleMesh out;
    bool all_uv = true, all_normals = true;
    gather(scene, out, all_uv, all_normals, path);
    if (!all_uv) out.uvs.clear();  // a part without uv: none is usable as one map
    if (!all_normals) out.normals.clear();
    if (up_axis) *up_axis = metadata_up_axis(scene);
    return out;
}

// The import in a child process, so that a crash, an assertion or a runaway allocation inside the
// importer costs an error, not the caller's process; its address space is capped at max_memory.
// The mesh comes back through a pipe.
bool write_all(int fd, const void* data, size_t n) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
        const ssize_t w = ::write(fd, p, n);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) return false;
        p += w, n -= size_t(w);
    }
    return true;
}
template <typename T>
bool write_vector(int fd, const std::vector<T>& v) {
    const uint64_t n = v.size();
    return write_all(fd, &n, sizeof n) && write_all(fd, v.data(), n * sizeof(T));
}

TriangleMesh import_isolated(const std::string& path, size_t max_memory, int max_seconds, char* up_axis) {
    int fds[2];
    if (::pipe(fds) != 0) return import_with_assimp(path, up_axis);  // no pipe: import here
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) {
        ::close(fds[0]), ::close(fds[1]);
        return import_with_assimp(path, up_axis);
    }
    if (pid == 0) {
        ::close(fds[0]);
        if (max_seconds > 0) {  // an importer that loops forever is stopped (SIGXCPU), not waited for
            rlimit limit{rlim_t(max_seconds), rlim_t(max_seconds) + 5};  // SIGXCPU, then SIGKILL
            ::setrlimit(RLIMIT_CPU, &limit);
        }
#if !defined(__SANITIZE_ADDRESS__)
        if (max_memory) {
            rlimit limit{rlim_t(max_memory), rlim_t(max_memory)};
            ::setrlimit(RLIMIT_AS, &limit);
        }
#endif
        uint8_t status = 0;
        std::string message;
        TriangleMesh m;
        char up = 0;
        try {
            m = import_with_assimp(path, &up);
        } catch (const Error& e) {
            status = 1, message = e.problem();
        } catch (const std::bad_alloc&) {
            status = 2;
        } catch (const std::exception& e) {
            status = 1, message = e.what();
        }
        bool ok = write_all(fds[1], &status, 1) && write_all(fds[1], &up, 1) &&
                  write_vector(fds[1], std::vector<char>(message.begin(), message.end()));
        if (status == 0)
            ok = ok && write_vector(fds[1], m.positions) && write_vector(fds[1], m.normals) &&
                 write_vector(fds[1], m.uvs) && write_vector(fds[1], m.indices);
        ::close(fds[1]);
        ::_exit(ok ? 0 : 3);
    }
    ::close(fds[1]);
    std::vector<char> bytes;
    char buffer[1 << 16];
    for (;;) {
        const ssize_t r = ::read(fds[0], buffer, sizeof buffer);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        bytes.insert(bytes.end(), buffer, buffer + r);
    }
    ::close(fds[0]);
    int wstatus = 0;
    while (::waitpid(pid, &wstatus, 0) < 0 && errno == EINTR) {
    }
    if (WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGXCPU)
        throw Error(path, "the importer ran past " + std::to_string(max_seconds) +
                              " s of processor time reading this file; it is malformed or too large");
    if (WIFSIGNALED(wstatus))
        throw Error(path, "the importer crashed reading this file (" +
                              std::string(strsignal(WTERMSIG(wstatus))) +
                              "); it is malformed or not supported");
    size_t at = 0;
    auto take = [&](void* dst, size_t n) {
        if (bytes.size() - at < n) throw Error(path, "the importer stopped before returning the mesh");
        if (n == 0) return;  // an empty vector's data() may be null
        std::memcpy(dst, bytes.data() + at, n);
        at += n;
    };
    auto take_vector = [&](auto& v) {
        uint64_t n = 0;
        take(&n, sizeof n);
        using T = typename std::decay_t<decltype(v)>::value_type;
        if (n > (bytes.size() - at) / sizeof(T)) throw Error(path, "the importer returned a truncated mesh");
        v.resize(size_t(n));
        take(v.data(), size_t(n) * sizeof(T));
    };
    uint8_t status = 0;
    take(&status, 1);
    char up = 0;
    take(&up, 1);
    if (up_axis) *up_axis = up;
    std::vector<char> message;
    take_vector(message);
    if (status == 2)
        throw Error(path, "loading needs more than the memory budget of " + std::to_string(max_memory >> 20) +
                              " MiB (--max-memory)");
    if (status != 0) throw Error(path, std::string(message.begin(), message.end()));
    TriangleMesh m;
    take_vector(m.positions), take_vector(m.normals), take_vector(m.uvs), take_vector(m.indices);
    return m;
}

}  // namespace

std::vector<std::string> mesh_file_extensions() {
    std::string list;
    Assimp::Importer().GetExtensionList(list);  // "*.3d;*.3ds;..."
    std::vector<std::string> out = {"ply"};
    for (size_t i = 0; i < list.size();) {
        size_t j = list.find(';', i);
        if (j == std::string::npos) j = list.size();
        std::string e = list.substr(i, j - i);
        if (e.rfind("*.", 0) == 0) e = e.substr(2);
        if (!e.empty() && e != "ply") out.push_back(e);
        i = j + 1;
    }
    std::sort(out.begin(), out.end());
    return out;
}

size_t LoadOptions::default_max_memory() {
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || page <= 0) return size_t(4) << 30;
    return size_t(double(pages) * double(page) * 0.5);
}

namespace {
// Formats whose files are Z-up by their tools' convention (Blender, 3ds Max, STL and 3MF/AMF from CAD
// and printing, IFC buildings, OpenGEX by default), when the file says nothing.
bool z_up_by_convention(const std::string& ext) {
    for (const char* e :
         {".blend", ".stl", ".3ds", ".ase", ".max", ".3mf", ".amf", ".ifc", ".ifczip", ".ogex", ".dxf"})
        if (ext == e) return true;
    return false;
}
}  // namespace

TriangleMesh load_mesh(const std::string& path, const LoadOptions& options, MeshFileInfo* info) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::exists(path, ec)) throw Error(path, "no such file");
    if (fs::is_directory(path, ec)) throw Error(path, "is a directory, not a mesh file");
    {
        std::ifstream probe(path, std::ios::binary);
        if (!probe) throw Error(path, "cannot open for reading");
        if (fs::file_size(path, ec) == 0) throw Error(path, "file is empty");
    }
    TriangleMesh out;
    std::string ext = fs::path(path).extension().string();
    for (auto& ch : ext) ch = char(std::tolower((unsigned char)ch));
    char up = 0;
    if (ext == ".ply") {
        out = read_ply(path);
    } else {
        if (ext == ".off") check_off_counts(path);
        out = options.isolate ? import_isolated(path, options.max_memory, options.max_seconds, &up)
                              : import_with_assimp(path, &up);
    }
    if (info) {
        info->up_axis = up ? up : z_up_by_convention(ext) ? 'z' : 'y';
        info->up_axis_source = up                        ? "the file's metadata"
                               : z_up_by_convention(ext) ? "the convention of " + ext + " files"
                                                         : "the default";
    }
    return finish_loaded(std::move(out), path);
}

static TriangleMesh finish_loaded(TriangleMesh out, const std::string& path) {
    if (out.indices.empty()) throw Error(path, "contains no triangles");
    validate(out, path);
    // Normals from the file may be zero or non-unit; recompute when any is unusable.
    bool normals_ok = !out.normals.empty();
    for (auto& n : out.normals) {
        float len = std::sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
        if (!(len > 1e-12f) || !std::isfinite(len))
            normals_ok = false;
        else
            n /= len;
    }
    if (!normals_ok) compute_normals(out);
    return out;
}

bool is_mesh_generator_spec(const std::string& spec_or_path) {
    std::error_code ec;
    const std::string name = spec_or_path.substr(0, spec_or_path.find(':'));
    bool is_generator = false;
    for (auto& g : mesh_generator_names()) is_generator = is_generator || g == name;
    return is_generator && !std::filesystem::exists(spec_or_path, ec);
}

TriangleMesh make_mesh(const std::string& spec_or_path, const LoadOptions& options, MeshFileInfo* info) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (is_mesh_sequence(spec_or_path)) return load_mesh(numbered_paths(spec_or_path).front(), options, info);
    if (is_mesh_generator_spec(spec_or_path)) {
        TriangleMesh m = generate_mesh(Params::parse(spec_or_path));
        validate(m, spec_or_path);
        return m;
    }
    if (fs::exists(spec_or_path, ec) || spec_or_path.find('/') != std::string::npos ||
        spec_or_path.find('.') != std::string::npos)
        return load_mesh(spec_or_path, options, info);
    return generate_mesh(Params::parse(spec_or_path));  // throws: unknown generator, listing the valid ones
}

}  // namespace meso

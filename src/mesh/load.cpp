// Mesh files through assimp: every mesh of the scene, node transforms applied, merged into one.
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "mesh/ply.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

// Checks and normalises what a loader produced.
static TriangleMesh finish_loaded(TriangleMesh out, const std::string& path);

TriangleMesh load_mesh(const std::string& path) {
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
    if (ext == ".ply") {
        out = read_ply(path);
        return finish_loaded(std::move(out), path);
    }
    Assimp::Importer importer;
    // Points and lines are dropped; we keep triangles only. Identical vertices are joined so that the
    // file's own indexing survives, but the shell welds by position anyway.
    importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                           aiProcess_PreTransformVertices | aiProcess_SortByPType;
    const aiScene* scene = importer.ReadFile(path, flags);
    if (!scene || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) {
        std::string why = importer.GetErrorString();
        if (why.empty()) why = "unreadable or unsupported mesh file";
        throw Error(path, why);
    }
    bool all_uv = true, all_normals = true;
    for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
        const aiMesh* mesh = scene->mMeshes[m];
        if (!(mesh->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
        all_uv = all_uv && mesh->HasTextureCoords(0);
        all_normals = all_normals && mesh->HasNormals();
    }
    for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
        const aiMesh* mesh = scene->mMeshes[m];
        if (!(mesh->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
        const uint32_t base = uint32_t(out.positions.size());
        for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
            const aiVector3D& p = mesh->mVertices[v];
            out.positions.emplace_back(p.x, p.y, p.z);
            if (all_uv) out.uvs.emplace_back(mesh->mTextureCoords[0][v].x, mesh->mTextureCoords[0][v].y);
            if (all_normals)
                out.normals.emplace_back(mesh->mNormals[v].x, mesh->mNormals[v].y, mesh->mNormals[v].z);
        }
        for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
            const aiFace& face = mesh->mFaces[f];
            if (face.mNumIndices != 3) continue;
            for (int c = 0; c < 3; ++c) {
                if (face.mIndices[c] >= mesh->mNumVertices) throw Error(path, "triangle index out of range");
                out.indices.push_back(base + face.mIndices[c]);
            }
        }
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

TriangleMesh make_mesh(const std::string& spec_or_path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (is_mesh_generator_spec(spec_or_path)) {
        TriangleMesh m = generate_mesh(Params::parse(spec_or_path));
        validate(m, spec_or_path);
        return m;
    }
    if (fs::exists(spec_or_path, ec) || spec_or_path.find('/') != std::string::npos ||
        spec_or_path.find('.') != std::string::npos)
        return load_mesh(spec_or_path);
    return generate_mesh(Params::parse(spec_or_path));  // throws: unknown generator, listing the valid ones
}

}  // namespace meso

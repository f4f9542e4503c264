// Mesh files that move: numbered sequences of files, and the animations inside files assimp reads
// (node transforms, skinning, morph targets), evaluated at the time asked for.
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <unordered_map>

#include "core/numbered_files.h"
#include "mesh/assimp_walk.h"
#include "meso/error.h"
#include "meso/mesh.h"

namespace meso {

namespace {

std::string strf_count(size_t n, const char* what) {
    return std::to_string(n) + " " + what + (n == 1 ? "" : "s");
}

// A numbered sequence: frame k of the files is shown from time k / fps; each is read when asked for.
class SequenceMotion final : public MeshMotion {
  public:
    SequenceMotion(std::string pattern, std::vector<std::string> paths, float fps, LoadOptions load)
        : pattern_(std::move(pattern)), paths_(std::move(paths)), fps_(fps), load_(load) {
        const TriangleMesh first = load_mesh(paths_.front(), load_);
        vertices_ = first.positions.size();
        indices_ = first.indices;
    }
    float duration() const override { return float(paths_.size()) / fps_; }
    std::vector<glm::vec3> positions(float time) const override {
        const long n = long(paths_.size());
        long k = long(std::floor(double(time) * double(fps_) + 1e-6)) % n;
        if (k < 0) k += n;
        const std::string& path = paths_[size_t(k)];
        TriangleMesh m = load_mesh(path, load_);
        if (m.positions.size() != vertices_ || m.indices != indices_)
            throw Error(path, strf_count(m.positions.size(), "vertex") + " and " +
                                  strf_count(m.indices.size() / 3, "triangle") + ", where the first frame " +
                                  paths_.front() + " has " + strf_count(vertices_, "vertex") + " and " +
                                  strf_count(indices_.size() / 3, "triangle") +
                                  " (every frame of a sequence has the same triangles)");
        return std::move(m.positions);
    }
    std::string description() const override {
        char fps[32];
        std::snprintf(fps, sizeof fps, "%g", double(fps_));
        return strf_count(paths_.size(), "frame") + " of " + pattern_ + " at " + fps + " fps";
    }

  private:
    std::string pattern_;
    std::vector<std::string> paths_;
    float fps_;
    LoadOptions load_;
    size_t vertices_ = 0;
    std::vector<uint32_t> indices_;
};

// The key pair around `tick` and the fraction between them (clamped at the ends).
template <typename Key>
const Key* bracket(const Key* keys, unsigned n, double tick, const Key*& next, double& f) {
    if (n == 1 || tick <= keys[0].mTime) {
        next = keys, f = 0.0;
        return keys;
    }
    if (tick >= keys[n - 1].mTime) {
        next = keys + n - 1, f = 0.0;
        return keys + n - 1;
    }
    const Key* hi =
        std::upper_bound(keys, keys + n, tick, [](double t, const Key& k) { return t < k.mTime; });
    const Key* lo = hi - 1;
    const double span = hi->mTime - lo->mTime;
    next = hi, f = span > 0.0 ? (tick - lo->mTime) / span : 0.0;
    return lo;
}

// An animation of a file: the importer's scene kept, posed on demand.
class AssimpMotion final : public MeshMotion {
  public:
    AssimpMotion(std::string path, std::unique_ptr<Assimp::Importer> importer, const aiAnimation* animation,
                 size_t vertices)
        : path_(std::move(path)),
          importer_(std::move(importer)),
          scene_(importer_->GetScene()),
          anim_(animation),
          vertices_(vertices) {
        tps_ = anim_->mTicksPerSecond > 0.0 ? anim_->mTicksPerSecond : 25.0;  // (assimp's default)
        for (unsigned c = 0; c < anim_->mNumChannels; ++c)
            if (const aiNodeAnim* ch = anim_->mChannels[c]; ch && scene_->mRootNode)
                if (const aiNode* n = scene_->mRootNode->FindNode(ch->mNodeName)) channels_[n] = ch;
        for (unsigned c = 0; c < anim_->mNumMorphMeshChannels; ++c)
            if (const aiMeshMorphAnim* m = anim_->mMorphMeshChannels[c]) morphs_[m->mName.C_Str()] = m;
        for (unsigned m = 0; m < scene_->mNumMeshes; ++m) {
            const aiMesh* mesh = scene_->mMeshes[m];
            if (!mesh) continue;
            bones_ += mesh->mNumBones, targets_ += mesh->mNumAnimMeshes;
            for (unsigned b = 0; b < mesh->mNumBones && mesh->mBones && scene_->mRootNode; ++b)
                if (const aiBone* bone = mesh->mBones[b])  // each bone's node, once (not per frame)
                    if (const aiNode* n = scene_->mRootNode->FindNode(bone->mName)) bone_nodes_[bone] = n;
        }
    }
    float duration() const override { return float(anim_->mDuration / tps_); }

    std::vector<glm::vec3> positions(float time) const override {
        double tick = double(time) * tps_;
        if (anim_->mDuration > 0.0) {
            tick = std::fmod(tick, anim_->mDuration);
            if (tick < 0.0) tick += anim_->mDuration;
        }
        auto local = [&](const aiNode* n) { return pose(n, tick); };
        // Every node's world transform at this tick (for the bones).
        std::unordered_map<const aiNode*, aiMatrix4x4> world;
        auto globals = [&](auto&& self, const aiNode* n, const aiMatrix4x4& parent, int depth) -> void {
            if (!n || depth > 256) return;
            const aiMatrix4x4 w = parent * local(n);
            world[n] = w;
            for (unsigned c = 0; c < n->mNumChildren && n->mChildren; ++c)
                self(self, n->mChildren[c], w, depth + 1);
        };
        if (scene_->mRootNode) globals(globals, scene_->mRootNode, aiMatrix4x4(), 0);

        std::vector<glm::vec3> out;
        out.reserve(vertices_);
        std::vector<aiVector3D> p;
        std::vector<float> weight;
        auto visit = [&](const aiNode* node, const aiMatrix4x4& node_world, const aiMesh* mesh) {
            const unsigned nv = mesh->mNumVertices;
            p.assign(mesh->mVertices, mesh->mVertices + nv);
            morph(node, mesh, tick, p);
            if (mesh->mNumBones == 0 || !mesh->mBones) {
                for (const aiVector3D& v : p) {
                    const aiVector3D w = node_world * v;
                    out.emplace_back(w.x, w.y, w.z);
                }
                return;
            }
            // Skinning: each vertex by its bones' poses times their offsets (mesh to bone space at
            // bind), weighted; the weights normalised; a vertex no bone holds by its node.
            std::vector<aiVector3D> skinned(nv, aiVector3D(0.0f));
            weight.assign(nv, 0.0f);
            for (unsigned b = 0; b < mesh->mNumBones; ++b) {
                const aiBone* bone = mesh->mBones[b];
                const auto node = bone_nodes_.find(bone);
                const auto it = node != bone_nodes_.end() ? world.find(node->second) : world.end();
                if (it == world.end()) continue;  // (a bone of no node: its vertices follow their node)
                const aiMatrix4x4 m = it->second * bone->mOffsetMatrix;
                for (unsigned k = 0; k < bone->mNumWeights && bone->mWeights; ++k) {
                    const aiVertexWeight& vw = bone->mWeights[k];
                    if (vw.mVertexId >= nv) throw Error(path_, "a bone weight's vertex is out of range");
                    skinned[vw.mVertexId] += vw.mWeight * (m * p[vw.mVertexId]);
                    weight[vw.mVertexId] += vw.mWeight;
                }
            }
            for (unsigned v = 0; v < nv; ++v) {
                const aiVector3D w = weight[v] > 0.0f ? skinned[v] / weight[v] : node_world * p[v];
                out.emplace_back(w.x, w.y, w.z);
            }
        };
        assimp_walk::walk_scene(scene_, local, visit, path_);
        if (out.size() != vertices_)
            throw Error(path_, "its animation gives " + std::to_string(out.size()) + " vertices of " +
                                   std::to_string(vertices_));
        for (const glm::vec3& v : out)
            if (!std::isfinite(v.x + v.y + v.z))
                throw Error(path_, "its animation gives positions that are not finite");
        return out;
    }

    std::string description() const override {
        char seconds[32];
        std::snprintf(seconds, sizeof seconds, "%.3g", double(duration()));
        return "animation '" + std::string(anim_->mName.C_Str()) + "', " + seconds +
               " s: " + strf_count(channels_.size(), "node") + ", " + strf_count(bones_, "bone") + ", " +
               strf_count(targets_, "morph target");
    }

  private:
    // A node's transform at the tick: its channel's keys (position and scale interpolated linearly,
    // rotation spherically), the file's own transform for what the channel does not key.
    aiMatrix4x4 pose(const aiNode* n, double tick) const {
        const auto it = channels_.find(n);
        if (it == channels_.end()) return n->mTransformation;
        const aiNodeAnim* ch = it->second;
        aiVector3D scale, position;
        aiQuaternion rotation;
        n->mTransformation.Decompose(scale, rotation, position);
        double f;
        if (ch->mNumPositionKeys && ch->mPositionKeys) {
            const aiVectorKey *b, *a = bracket(ch->mPositionKeys, ch->mNumPositionKeys, tick, b, f);
            position = a->mValue + float(f) * (b->mValue - a->mValue);
        }
        if (ch->mNumScalingKeys && ch->mScalingKeys) {
            const aiVectorKey *b, *a = bracket(ch->mScalingKeys, ch->mNumScalingKeys, tick, b, f);
            scale = a->mValue + float(f) * (b->mValue - a->mValue);
        }
        if (ch->mNumRotationKeys && ch->mRotationKeys) {
            const aiQuatKey *b, *a = bracket(ch->mRotationKeys, ch->mNumRotationKeys, tick, b, f);
            aiQuaternion::Interpolate(rotation, a->mValue, b->mValue, float(f));
            rotation.Normalize();
        }
        return aiMatrix4x4(scale, rotation, position);
    }

    // Morph targets (assimp's anim meshes hold each target's positions): the base plus each target's
    // offset times its weight, the weights keyed by the channel named as the node or the mesh (else
    // the targets' own weights).
    void morph(const aiNode* node, const aiMesh* mesh, double tick, std::vector<aiVector3D>& p) const {
        const unsigned nt = mesh->mNumAnimMeshes;
        if (!nt || !mesh->mAnimMeshes) return;
        std::vector<float> w(nt, 0.0f);
        for (unsigned t = 0; t < nt; ++t) w[t] = mesh->mAnimMeshes[t] ? mesh->mAnimMeshes[t]->mWeight : 0.0f;
        auto it = morphs_.find(node->mName.C_Str());
        if (it == morphs_.end()) it = morphs_.find(mesh->mName.C_Str());
        if (it != morphs_.end() && it->second->mNumKeys && it->second->mKeys) {
            const aiMeshMorphAnim* m = it->second;
            double f;
            const aiMeshMorphKey *b, *a = bracket(m->mKeys, m->mNumKeys, tick, b, f);
            std::fill(w.begin(), w.end(), 0.0f);
            for (const auto& [key, scale] : {std::pair{a, 1.0 - f}, std::pair{b, f}})
                for (unsigned j = 0; j < key->mNumValuesAndWeights && key->mValues && key->mWeights; ++j)
                    if (key->mValues[j] < nt) w[key->mValues[j]] += float(scale * key->mWeights[j]);
        }
        const std::vector<aiVector3D> base = p;
        for (unsigned t = 0; t < nt; ++t) {
            const aiAnimMesh* am = mesh->mAnimMeshes[t];
            if (!am || !am->mVertices || am->mNumVertices != mesh->mNumVertices || w[t] == 0.0f) continue;
            for (unsigned v = 0; v < mesh->mNumVertices; ++v) p[v] += w[t] * (am->mVertices[v] - base[v]);
        }
    }

    std::string path_;
    std::unique_ptr<Assimp::Importer> importer_;
    const aiScene* scene_;
    const aiAnimation* anim_;
    size_t vertices_;
    double tps_ = 25.0;
    std::unordered_map<const aiNode*, const aiNodeAnim*> channels_;
    std::unordered_map<std::string, const aiMeshMorphAnim*> morphs_;
    std::unordered_map<const aiBone*, const aiNode*> bone_nodes_;
    size_t bones_ = 0, targets_ = 0;
};

}  // namespace

bool is_mesh_sequence(const std::string& spec) {
    std::error_code ec;
    return is_numbered_pattern(spec) && !std::filesystem::exists(spec, ec);
}

std::shared_ptr<const MeshMotion> load_mesh_motion(const std::string& spec, const MotionOptions& options) {
    if (options.animation == "none") return nullptr;
    if (!(options.fps > 0.0f && options.fps <= 1e4f)) throw Error("mesh_fps", "must be in (0, 10000]");
    if (is_mesh_sequence(spec)) {
        std::vector<std::string> paths = numbered_paths(spec);
        return std::make_shared<SequenceMotion>(spec, std::move(paths), options.fps, options.load);
    }
    if (is_mesh_generator_spec(spec)) return nullptr;
    // The rest mesh first, through load_mesh (a child process where isolated): a file that crashes the
    // importer fails there, before it is read here again for its animation.
    const TriangleMesh rest = load_mesh(spec, options.load);
    if (std::filesystem::path(spec).extension() == ".ply") return nullptr;  // (no animation in PLY)
    auto importer = std::make_unique<Assimp::Importer>();
    importer->SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const aiScene* scene = importer->ReadFile(spec, assimp_walk::import_flags());
    if (!scene || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) throw Error(spec, importer->GetErrorString());
    if (!scene->mNumAnimations || !scene->mAnimations) {
        if (!options.animation.empty())
            throw Error(spec, "has no animation (mesh_animation '" + options.animation + "')");
        return nullptr;
    }
    const aiAnimation* chosen = nullptr;
    std::string names;
    for (unsigned a = 0; a < scene->mNumAnimations; ++a) {
        const aiAnimation* an = scene->mAnimations[a];
        if (!an) continue;
        const std::string name = an->mName.C_Str();
        names += (names.empty() ? "" : ", ") + std::to_string(a) + (name.empty() ? "" : " '" + name + "'");
        char* end = nullptr;
        const long index = std::strtol(options.animation.c_str(), &end, 10);
        if (!chosen && (options.animation.empty() || name == options.animation ||
                        (end && *end == 0 && !options.animation.empty() && index == long(a))))
            chosen = an;
    }
    if (!chosen) throw Error(spec, "no animation '" + options.animation + "' (it has: " + names + ")");
    return std::make_shared<AssimpMotion>(spec, std::move(importer), chosen, rest.positions.size());
}

}  // namespace meso

// The walk over an assimp scene's node tree that both load_mesh (the rest pose) and a mesh file's
// motion (each posed frame) take, so that their vertices come in the same order.
#pragma once
#include <assimp/scene.h>

#include <string>
#include <vector>

#include "meso/error.h"

namespace meso::assimp_walk {

// The assimp post-processing load_mesh reads files with (triangles only, identical vertices joined).
unsigned import_flags();

// Every triangle mesh under every node that names it, parents before children, with the node's world
// transform (`local(node)` gives each node's own: its file transform, or its pose at a time). Meshes
// without triangles or vertices are passed over; malformed trees and indices throw Error naming `path`.
template <typename Local, typename Visit>
void walk(const aiScene* scene, const aiNode* node, const aiMatrix4x4& parent, const Local& local,
          const Visit& visit, int depth, const std::string& path) {
    if (!node) return;
    if (depth > 256) throw Error(path, "node hierarchy deeper than 256 levels");
    const aiMatrix4x4 world = parent * local(node);
    for (unsigned k = 0; k < node->mNumMeshes; ++k) {
        if (!node->mMeshes || node->mMeshes[k] >= scene->mNumMeshes)
            throw Error(path, "mesh index out of range");
        const aiMesh* mesh = scene->mMeshes[node->mMeshes[k]];
        if (!mesh || !(mesh->mPrimitiveTypes & aiPrimitiveType_TRIANGLE) || !mesh->mVertices || !mesh->mFaces)
            continue;
        visit(node, world, mesh);
    }
    if (node->mNumChildren && !node->mChildren) throw Error(path, "malformed node hierarchy");
    for (unsigned c = 0; c < node->mNumChildren; ++c)
        walk(scene, node->mChildren[c], world, local, visit, depth + 1, path);
}

// The walk from the root (or, with no node tree, every mesh once, untransformed).
template <typename Local, typename Visit>
void walk_scene(const aiScene* scene, const Local& local, const Visit& visit, const std::string& path) {
    if (scene->mNumMeshes && !scene->mMeshes) throw Error(path, "malformed scene");
    if (scene->mRootNode) {
        walk(scene, scene->mRootNode, aiMatrix4x4(), local, visit, 0, path);
        return;
    }
    aiNode root;
    std::vector<unsigned> all(scene->mNumMeshes);
    for (unsigned m = 0; m < scene->mNumMeshes; ++m) all[m] = m;
    root.mNumMeshes = scene->mNumMeshes, root.mMeshes = all.data();
    try {
        walk(
            scene, &root, aiMatrix4x4(), [](const aiNode*) { return aiMatrix4x4(); }, visit, 0, path);
    } catch (...) {
        root.mNumMeshes = 0, root.mMeshes = nullptr;
        throw;
    }
    root.mNumMeshes = 0, root.mMeshes = nullptr;  // (not the node's to free)
}

}  // namespace meso::assimp_walk

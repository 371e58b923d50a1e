#pragma once

#include <string>

#include "mesh/scene.h"

namespace rad::mesh {

// Reads a glTF 2.0 scene (.gltf with external or data: buffers, or .glb)
// with tinygltf: the meshes of every node of the default scene, placed by
// the nodes' transforms (matrix or TRS, nested); triangles, strips and fans,
// indexed or not, any component type the specification allows for positions
// (KHR_mesh_quantization's included) and indices. Every accessor is checked
// against its buffer view and buffer, and every index against the vertex
// count, before anything is read.
//
// Materials: pbrMetallicRoughness.baseColorFactor (times the mean of the
// base colour texture, a warning) is the reflectance; emissiveFactor times
// KHR_materials_emissive_strength (times the emissive texture's mean) is the
// emitted radiosity E, in the scene's units as an OBJ's Ke. A doubleSided
// material reflects on both sides (a reversed copy of each triangle, as
// MGF's two-sided materials) but emits from its front only: the side its
// triangles' winding faces. Files this engine wrote carry each material's
// reflectance and emission in `extras` (their own material is unlit), and
// these take precedence. Throws InputError naming the file and the JSON
// element ("meshes[2].primitives[0]") at fault.
Scene load_gltf(const std::string& path);

}  // namespace rad::mesh

# Run by cli_test under `blender -b --factory-startup --python THIS -- FILE`:
# imports a glTF file with Blender's own importer and prints one line with
# what it made: mesh objects, how many carry a colour attribute, and the
# number and mean of the colour values.
import sys

import bpy
import numpy

if not hasattr(numpy, "bool"):  # Blender 3.4's importer uses numpy.bool, gone in numpy 1.24
    numpy.bool = bool

path = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=path)
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
coloured, values, total = 0, 0, [0.0, 0.0, 0.0]
for o in meshes:
    layers = getattr(o.data, "color_attributes", None) or o.data.vertex_colors
    if len(layers) == 0:
        continue
    coloured += 1
    for item in layers[0].data:
        for k in range(3):
            total[k] += item.color[k]
        values += 1
mean = [t / max(values, 1) for t in total]
print("RADIOSITY_IMPORT objects=%d coloured=%d values=%d mean=%.5f %.5f %.5f"
      % (len(meshes), coloured, values, mean[0], mean[1], mean[2]))

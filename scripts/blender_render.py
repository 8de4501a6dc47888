"""Render an exported matforge material in real Blender (the ``bpy`` wheel), for the export checks.

Run with a Python that has ``bpy`` (a separate virtual environment is fine)::

    python scripts/blender_render.py JOB.json

``JOB.json`` holds ``{"file": ".../material.gltf" or ".../material.usda", "out": "render.exr",
"size": [H, W], "fov_deg": 66, "light_m": [x, y, z], "power_w": P, "samples": 64, "report": "report.json"}``.

The scene is the imported quad (or a plain white diffuse quad when ``file`` is ``"white"``), a perspective
camera straight above it looking down (image top = +Y, Blender's Z up), one point light (radius 0, so a
point as in matforge's renderer) and a black world. Cycles renders on the CPU through the Standard view
transform (no tone mapping) into a linear float EXR. The report lists, for every Principled BSDF, which
inputs are linked and the colour space of each image that feeds them.

This script imports nothing from matforge: it runs in Blender's Python, not the project's.
"""

from __future__ import annotations

import json
import math
import sys

import bpy


def _import(path: str) -> None:
    if path == "white":
        bpy.ops.mesh.primitive_plane_add(size=1.0)
        mat = bpy.data.materials.new("white")
        mat.use_nodes = True
        bsdf = mat.node_tree.nodes["Principled BSDF"]
        bsdf.inputs["Base Color"].default_value = (1, 1, 1, 1)
        bsdf.inputs["Roughness"].default_value = 1.0
        bsdf.inputs["Specular IOR Level"].default_value = 0.0
        bpy.context.active_object.data.materials.append(mat)
    elif path.endswith((".gltf", ".glb")):
        bpy.ops.import_scene.gltf(filepath=path)
    elif path.endswith((".usda", ".usd", ".usdc")):
        bpy.ops.wm.usd_import(filepath=path)
    else:
        raise SystemExit(f"cannot import {path}")


def _principled_report() -> list[dict]:
    found = []
    for mat in bpy.data.materials:
        if not mat.use_nodes:
            continue
        for node in mat.node_tree.nodes:
            if node.type != "BSDF_PRINCIPLED":
                continue
            inputs = {}
            for socket in node.inputs:
                if not socket.is_linked:
                    continue
                images = []
                stack = [socket.links[0].from_node]
                while stack:  # walk upstream to the image textures
                    n = stack.pop()
                    if n.type == "TEX_IMAGE" and n.image is not None:
                        images.append({"image": n.image.name, "color_space": n.image.colorspace_settings.name})
                    stack += [link.from_node for s in n.inputs for link in s.links]
                inputs[socket.name] = images
            values = {name: _value(node.inputs[name]) for name in ("IOR", "Metallic", "Specular IOR Level",
                                                                    "Specular Tint", "Roughness")
                      if name in node.inputs and not node.inputs[name].is_linked}
            found.append({"material": mat.name, "linked": inputs, "values": values,
                          "distribution": node.distribution})
            # matforge's renderer is single-scattering GGX; Blender's default adds multiple scattering.
            node.distribution = "GGX"
    return found


def _value(socket):
    v = socket.default_value
    try:
        return [float(x) for x in v]
    except TypeError:
        return float(v)


def main(job_path: str) -> None:
    job = json.loads(open(job_path).read())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _import(job["file"])
    report = {"principled": _principled_report(),
              "objects": [{"name": o.name, "type": o.type, "dimensions": list(o.dimensions),
                           "normal_z": _normal_z(o)} for o in bpy.data.objects if o.type == "MESH"]}
    scene = bpy.context.scene
    h, w = job["size"]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(job.get("samples", 64))
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0  # direct light only, as matforge renders
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    scene.render.filter_size = 0.01  # pixel centres, as matforge's pixel_centers=True
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world

    fov = math.radians(job["fov_deg"])
    cam_data = bpy.data.cameras.new("camera")
    cam_data.sensor_fit = "HORIZONTAL" if w >= h else "VERTICAL"
    cam_data.angle = fov  # across the longer side, as the quad's long side spans the view
    cam = bpy.data.objects.new("camera", cam_data)
    cam.location = (0.0, 0.0, 0.5 / math.tan(fov / 2))
    scene.collection.objects.link(cam)
    scene.camera = cam

    light_data = bpy.data.lights.new("light", type="POINT")
    light_data.energy = float(job["power_w"])
    light_data.shadow_soft_size = 0.0
    light = bpy.data.objects.new("light", light_data)
    light.location = tuple(job["light_m"])
    scene.collection.objects.link(light)

    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.color_management = "OVERRIDE"
    scene.render.image_settings.linear_colorspace_settings.name = "Linear Rec.709"
    scene.render.filepath = job["out"]
    bpy.ops.render.render(write_still=True)
    with open(job["report"], "w") as f:
        json.dump(report, f, indent=2)


def _normal_z(obj) -> float:
    """World-space z of the mesh's first face normal (1 = lying as a floor, facing up)."""
    mesh = obj.data
    if not mesh.polygons:
        return 0.0
    n = obj.matrix_world.to_3x3() @ mesh.polygons[0].normal
    return float(n.normalized().z)


if __name__ == "__main__":
    main(sys.argv[1])

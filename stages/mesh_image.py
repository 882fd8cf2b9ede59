"""The mesh image (paper Sect. V-A.2): the target's unrolled surface as a float32 xyz image.

The paper renders the cylindrical target mesh with its xyz as vertex colours.
Open3D's renderer returns 8-bit colour only, so precision comes from its
float32 depth buffer instead: one orthographic pass looks at the unrolled mesh
(vertices (u * radius, v, r)) from outside, down the r axis, so the depth test
keeps the outermost surface where the projection overlaps itself (eyeballs,
teeth and mouth interior behind the lips); each covered pixel's (u, v) and the
rendered r give xyz exactly through the cylinder frame. Uncovered pixels are
(0, 0, 0), as in the paper, and 0 in the coverage channel.

Rendering is Open3D's offscreen renderer (Filament), headless: on a GPU where
there is one, else Mesa's llvmpipe (Vulkan or EGL).

    python -m stages.mesh_image --cylindrical-mesh T_cyl.obj --frame frame.json \\
        --width 1024 --out mesh_image.exr [--coverage coverage.png]

The EXR holds R, G, B = x, y, z (the aligned target's frame) and A = coverage;
its header attribute ``expression_analogy:extent`` (also written to
``<out>.json``) gives the (u * radius, v) extent of the image: pixel (row i,
column j) has its centre at ``s = s0 + (j + 0.5) * (s1 - s0) / W`` and
``v = v1 - (i + 0.5) * (v1 - v0) / H``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.cylinder import CylinderFrame
from stages.core.files import write_json_atomically
from stages.core.mesh_image_file import ImageExtent, write_exr
from stages.core.mesh_io import Mesh, MeshError, read_mesh


def render_radius(unrolled: Mesh, extent: ImageExtent) -> np.ndarray:
    """Outermost r at every pixel centre by an orthographic depth pass; NaN where uncovered."""
    from stages.core.open3d_lite import o3d

    rendering = o3d.visualization.rendering
    r_min = float(unrolled.vertices[:, 2].min())
    r_max = float(unrolled.vertices[:, 2].max())
    depth_range = (r_max - r_min) * 1.02 + 1e-9
    eye_r = r_max + 0.01 * depth_range
    renderer = rendering.OffscreenRenderer(extent.width, extent.height)
    try:
        geometry = o3d.t.geometry.TriangleMesh()
        geometry.vertex.positions = o3d.core.Tensor(unrolled.vertices.astype(np.float32))
        geometry.triangle.indices = o3d.core.Tensor(unrolled.triangles().astype(np.int32))
        material = rendering.MaterialRecord()
        material.shader = "defaultUnlit"
        renderer.scene.add_geometry("unrolled", geometry, material)
        renderer.scene.set_background([0, 0, 0, 0])
        centre_s, centre_v = (extent.s0 + extent.s1) / 2, (extent.v0 + extent.v1) / 2
        half_s, half_v = (extent.s1 - extent.s0) / 2, (extent.v1 - extent.v0) / 2
        # near = 0 keeps the depth linear: distance = depth * far (measured error ~1e-7 of far).
        renderer.scene.camera.set_projection(
            rendering.Camera.Projection.Ortho, -half_s, half_s, -half_v, half_v, 0.0, depth_range
        )
        renderer.scene.camera.look_at([centre_s, centre_v, r_min], [centre_s, centre_v, eye_r], [0, 1, 0])
        depth = np.asarray(renderer.render_to_depth_image(z_in_view_space=False)).astype(np.float64)
    finally:
        del renderer
    radius = eye_r - depth * depth_range
    radius[depth >= 1.0] = np.nan
    return radius


def mesh_image(unrolled: Mesh, frame: CylinderFrame, extent: ImageExtent) -> tuple[np.ndarray, np.ndarray]:
    """xyz (H, W, 3) float32 in the aligned frame, and coverage (H, W) bool."""
    radius = render_radius(unrolled, extent)
    covered = np.isfinite(radius)
    s, v = extent.pixel_centres()
    ss, vv = np.meshgrid(s, v)
    uvr = np.stack([ss[covered] / frame.radius, vv[covered], radius[covered]], axis=1)
    xyz = np.zeros((extent.height, extent.width, 3), dtype=np.float32)
    xyz[covered] = frame.unproject(uvr)
    return xyz, covered


def write_coverage_png(path: Path, covered: np.ndarray) -> None:
    import OpenImageIO as oiio

    buffer = oiio.ImageBuf(oiio.ImageSpec(covered.shape[1], covered.shape[0], 1, oiio.UINT8))
    buffer.set_pixels(oiio.ROI(), (covered * 255).astype(np.uint8)[..., None])
    if not buffer.write(str(path)):
        raise OSError(f"{path}: cannot write the coverage mask ({buffer.geterror()})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.mesh_image", description=__doc__.split("\n")[0])
    parser.add_argument("--cylindrical-mesh", required=True, type=Path)
    parser.add_argument("--frame", required=True, type=Path)
    parser.add_argument("--width", type=int, default=2048, help="pixels across; height follows the aspect")
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--coverage", type=Path, help="also write the coverage mask as an 8-bit PNG")

    def work(args: argparse.Namespace) -> None:
        unrolled = read_mesh(args.cylindrical_mesh)
        frame = CylinderFrame.from_json(json.loads(args.frame.read_text()))
        extent = ImageExtent.around(unrolled.vertices[np.unique(unrolled.face_vertex_indices)], args.width)
        xyz, covered = mesh_image(unrolled, frame, extent)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_exr(args.out, xyz, covered, extent)
        write_json_atomically(args.out.with_name(args.out.name + ".json"), extent.to_json())
        if args.coverage:
            write_coverage_png(args.coverage, covered)

    return run_stage(parser, argv, work, errors=(MeshError,))


if __name__ == "__main__":
    exit_now(main())

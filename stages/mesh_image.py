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
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.cylindrical import CylinderFrame
from stages.mesh_io import Mesh, MeshError, read_mesh

MARGIN = 0.02  # fraction of the extent added on every side


@dataclass(frozen=True)
class ImageExtent:
    """The rectangle of unrolled (s = u * radius, v) space an image covers, and its size."""

    s0: float
    s1: float
    v0: float
    v1: float
    width: int
    height: int

    @classmethod
    def around(cls, unrolled: np.ndarray, width: int) -> ImageExtent:
        low, high = unrolled[:, :2].min(0), unrolled[:, :2].max(0)
        pad = MARGIN * (high - low)
        low, high = low - pad, high + pad
        height = max(1, round(width * (high[1] - low[1]) / (high[0] - low[0])))
        return cls(float(low[0]), float(high[0]), float(low[1]), float(high[1]), int(width), int(height))

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.s0 + (np.arange(self.width) + 0.5) * (self.s1 - self.s0) / self.width
        v = self.v1 - (np.arange(self.height) + 0.5) * (self.v1 - self.v0) / self.height
        return s, v

    def to_pixel(self, s: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (column, row) coordinates of (s, v), pixel centres at integers."""
        col = (np.asarray(s) - self.s0) / (self.s1 - self.s0) * self.width - 0.5
        row = (self.v1 - np.asarray(v)) / (self.v1 - self.v0) * self.height - 0.5
        return col, row

    def to_json(self) -> dict:
        return dict(s0=self.s0, s1=self.s1, v0=self.v0, v1=self.v1, width=self.width, height=self.height)

    @classmethod
    def from_json(cls, data: dict) -> ImageExtent:
        return cls(**{k: data[k] for k in ("s0", "s1", "v0", "v1", "width", "height")})


def render_radius(unrolled: Mesh, extent: ImageExtent) -> np.ndarray:
    """Outermost r at every pixel centre by an orthographic depth pass; NaN where uncovered."""
    import open3d as o3d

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


def write_exr(path: Path, xyz: np.ndarray, covered: np.ndarray, extent: ImageExtent) -> None:
    import OpenImageIO as oiio

    pixels = np.concatenate([xyz, covered[..., None].astype(np.float32)], axis=2)
    spec = oiio.ImageSpec(extent.width, extent.height, 4, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A")
    spec.attribute("compression", "zip")
    spec.attribute("expression_analogy:extent", json.dumps(extent.to_json()))
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
    ok = out.write_image(pixels)
    out.close()
    if not ok:
        raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
    tmp.replace(path)


def read_exr(path: Path) -> tuple[np.ndarray, np.ndarray, ImageExtent]:
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise OSError(f"{path}: cannot read the mesh image ({oiio.geterror()})")
    spec = image.spec()
    pixels = image.read_image(oiio.FLOAT)
    extent = ImageExtent.from_json(json.loads(spec.getattribute("expression_analogy:extent")))
    image.close()
    return pixels[..., :3], pixels[..., 3] > 0.5, extent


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
    args = parser.parse_args(argv)
    try:
        unrolled = read_mesh(args.cylindrical_mesh)
    except MeshError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    frame = CylinderFrame.from_json(json.loads(args.frame.read_text()))
    extent = ImageExtent.around(unrolled.vertices[np.unique(unrolled.face_vertex_indices)], args.width)
    xyz, covered = mesh_image(unrolled, frame, extent)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_exr(args.out, xyz, covered, extent)
    args.out.with_name(args.out.name + ".json").write_text(json.dumps(extent.to_json(), indent=1) + "\n")
    if args.coverage:
        write_coverage_png(args.coverage, covered)
    return 0


if __name__ == "__main__":
    sys.exit(main())

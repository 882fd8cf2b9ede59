"""Vertex-tent-coordinate (VTC) deformation transfer, shared by the 3D and 2D paths.

Song, Dong, Theobalt, Wang, Liu, Seidel: "A Generic Framework for Efficient 2D
and 3D Facial Expression Analogy", Section IV.

The VTC of a vertex v0 with one-ring v1..vn (neighbours along polygon edges, so
a quad mesh gives its four edge neighbours, never diagonals) is the 3 x (n+1)
matrix of vectors

    w = [v1 - v0, ..., vn - v0, v_{n+1} - v0]

where the "tip" v_{n+1} = v0 + l * normal(v0) stands on the unit area-weighted
vertex normal. The tip length l is the mean length of the vertex's ring edges,
so the encoding scales with the mesh: scaling a mesh by s gives Q = s I exactly.

A deformation of the source S -> S' gives, per vertex, the 3 x 3 transform
(Eq. 2)

    Q_s = w' w^T (w w^T)^-1 .

On the target, Q_t = X D W_t with W_t = w_t^T (w_t w_t^T)^-1 fixed by the target
neutral and X the unknown deformed positions of the vertex, its ring and its
tip. Minimising sum ||Q_s - Q_t||_F^2 (Eq. 4) is the sparse least-squares
problem M x = b (Eq. 5-7) in the unknown positions of all vertices *and* all
tips. M depends only on the target neutral: we factor its normal equations once
(:class:`VTCSolver`) and each frame is a right-hand side and a
back-substitution, x, y and z together.

Caller's guarantee: source and target are in one coordinate frame (align them
first, see :mod:`stages.align`) and the source transforms are given per target
vertex (same topology, or after resampling and topology correction).

Translation is not determined by the system (moving every vertex and tip of a
connected part by the same vector leaves every Q_t unchanged). We pin it
explicitly, per connected part (a head with separate eyes and teeth has
several): the centroid of each part of the result is put where the caller
says, by default the target neutral part's centroid moved by the source's mean
displacement over that part. Self-mapping is then exact, and no frame drifts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from stages.core.mesh_io import Mesh

if TYPE_CHECKING:  # scipy.sparse costs a stage 0.25 s to start: imported where a system is built
    import scipy.sparse as sp

# Smallest eigenvalue of w w^T relative to the largest below which a vertex's
# tent cannot define a transform (its ring and normal span less than 3D).
DEGENERACY_RATIO = 1e-10


class DegenerateMeshError(ValueError):
    """The mesh cannot be encoded in VTCs; the message names the offending vertices."""


def _describe(indices: np.ndarray, limit: int = 10) -> str:
    shown = ", ".join(str(i) for i in indices[:limit].tolist())
    more = f" and {len(indices) - limit} more" if len(indices) > limit else ""
    return f"{len(indices)} vertices ({shown}{more})"


@dataclass(frozen=True)
class Tents:
    """The one-ring structure of a polygon mesh: the part of the VTCs that is topology.

    Rings are stored flat as directed polygon edges ``tail -> head`` sorted by
    tail, so vertices of any valence (a pole of 32 next to the usual 4) are
    handled in one batch. ``ring_sum`` (V x E, ones) adds per-edge values into
    their tail vertex. Isolated vertices (used by no face) have no ring and are
    not ``active``.
    """

    tail: np.ndarray  # (E,) directed edges, sorted by tail
    head: np.ndarray  # (E,)
    ring_sum: sp.csr_matrix  # (V, E)
    valence: np.ndarray  # (V,)
    active: np.ndarray  # (V,) bool: vertex has a ring
    part: np.ndarray  # (V,) connected part of each vertex (isolated vertices: -1)
    n_parts: int
    corner_face: np.ndarray  # (C,) face of each polygon corner
    corner_vertex: np.ndarray  # (C,) vertex of each corner
    next_corner_vertex: np.ndarray  # (C,) vertex of the next corner of the same polygon
    face_count: int

    @classmethod
    def of(cls, mesh: Mesh) -> Tents:
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        n_v = mesh.n_vertices
        indices = mesh.face_vertex_indices
        if len(indices) and (indices.min() < 0 or indices.max() >= n_v):
            raise DegenerateMeshError("a face refers to a vertex index outside the vertex list")
        corner_face, idx, following = polygon_corners(mesh)
        keep = idx != following
        a, b = idx[keep], following[keep]
        # polygon edges, both directions, once each, sorted by tail then head: the
        # pattern of the adjacency matrix in CSR form (5-10x faster than np.unique
        # on the edge keys, same order)
        graph = sp.csr_matrix(
            (np.ones(2 * len(a)), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(n_v, n_v)
        )
        graph.sum_duplicates()
        valence = np.diff(graph.indptr)
        tail, head = np.repeat(np.arange(n_v), valence), graph.indices.astype(np.int64)
        active = valence > 0
        ring_sum = sp.csr_matrix(
            (np.ones(len(tail)), np.arange(len(tail)), graph.indptr.copy()), shape=(n_v, len(tail))
        )
        _, labels = connected_components(graph, directed=False)
        part = np.full(n_v, -1, dtype=np.int64)
        _, part[active] = np.unique(labels[active], return_inverse=True)
        return cls(
            tail,
            head,
            ring_sum,
            valence,
            active,
            part,
            int(part.max()) + 1,
            corner_face,
            idx,
            following,
            mesh.n_faces,
        )

    def adjacency(self) -> sp.csr_matrix:
        """(V, V) ones where two vertices share a polygon edge: symmetric with no entry twice, since
        the rings hold every edge in both directions, once each."""
        import scipy.sparse as sp

        n = len(self.valence)
        return sp.csr_matrix((np.ones(len(self.tail)), (self.tail, self.head)), shape=(n, n))

    def graph_laplacian(self) -> sp.csr_matrix:
        """(V, V) the uniform graph Laplacian D - A of the polygon edges (``adjacency``)."""
        import scipy.sparse as sp

        adjacency = self.adjacency()
        return (sp.diags(np.asarray(adjacency.sum(1)).ravel()) - adjacency).tocsr()

    def part_means(self, values: np.ndarray) -> np.ndarray:
        """Mean of per-vertex ``values`` (V, C) over each connected part, (P, C)."""
        return (self._part_sum @ values) / self._part_size[:, None]

    # Per-frame sums as sparse products (x, y and z in one pass) rather than
    # per-coordinate bincounts: the same additions in the same order, so the same
    # numbers, at a fraction of the time and temporaries on large meshes.
    @cached_property
    def _part_sum(self) -> sp.csr_matrix:
        """(P, V) ones: adds the active vertices' values into their part, in vertex order."""
        import scipy.sparse as sp

        active = np.flatnonzero(self.active)
        return sp.csr_matrix(
            (np.ones(len(active)), (self.part[active], active)), shape=(self.n_parts, len(self.valence))
        )

    @cached_property
    def _part_size(self) -> np.ndarray:
        return np.bincount(self.part[self.active], minlength=self.n_parts)

    @cached_property
    def _normals(self) -> VertexNormals:
        return VertexNormals(self.corner_face, self.corner_vertex, self.next_corner_vertex, self.face_count,
                             len(self.valence))  # fmt: skip

    @cached_property
    def _vertex_face_sum(self) -> sp.csr_matrix:
        """(V, F): adds per-polygon values into each of its corners' vertices, in corner order.

        Built directly in CSR form so that a polygon repeating a vertex adds twice,
        one entry per corner, as a per-corner sum would.
        """
        import scipy.sparse as sp

        n_v = len(self.valence)
        order = np.argsort(self.corner_vertex, kind="stable")
        indptr = np.concatenate([[0], np.cumsum(np.bincount(self.corner_vertex, minlength=n_v))])
        return sp.csr_matrix(
            (np.ones(len(order)), self.corner_face[order], indptr), shape=(n_v, self.face_count)
        )

    def vertex_normals(self, vertices: np.ndarray) -> np.ndarray:
        """Unit area-weighted vertex normals (VertexNormals'), summed by a sparse product: 3-8 times
        faster than its bincounts (the VTCs take them every frame), the same numbers."""
        vertices = self._normals.checked(vertices)
        return _unit_rows(self._vertex_face_sum @ self._normals.area_vectors(vertices))

    def tent_vectors(self, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The VTC vectors: ring edge vectors (E, 3) and tip vectors (V, 3)."""
        ring = np.take(vertices, self.head, axis=0) - np.take(vertices, self.tail, axis=0)
        mean_edge = (self.ring_sum @ _row_norms(ring)) / np.maximum(self.valence, 1)
        return ring, self.vertex_normals(vertices) * mean_edge[:, None]

    def sum_outer(self, a_ring, b_ring, a_tip, b_tip) -> np.ndarray:
        """Per vertex sum_k a_k b_k^T over its ring and tip, (V, 3, 3): w' w^T-type products."""
        ring = (a_ring[:, :, None] * b_ring[:, None, :]).reshape(-1, 9)
        return (self.ring_sum @ ring).reshape(-1, 3, 3) + a_tip[:, :, None] * b_tip[:, None, :]


def polygon_corners(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per polygon corner: its face, its vertex and the vertex of the polygon's next corner."""
    counts = mesh.face_vertex_counts
    idx = mesh.face_vertex_indices.astype(np.int64)
    corner_face = np.repeat(np.arange(len(counts)), counts)
    starts = mesh.face_starts
    position = np.arange(len(idx)) - starts[corner_face]
    return corner_face, idx, idx[starts[corner_face] + (position + 1) % counts[corner_face]]


@dataclass(frozen=True)
class VertexNormals:
    """Unit area-weighted vertex normals of a polygon mesh (polygon area vectors, as Newell's), with
    numpy alone: the USD export writes them every frame and needs nothing else of scipy, whose import
    was 0.3 s of that stage's 1.0 s. Each vertex sums its polygons' vectors in corner order, one
    addition after another from zero (np.bincount), which is what Tents' sparse product does, so the
    two give the same bits (tests/test_vtc.py)."""

    corner_face: np.ndarray  # (C,) face of each polygon corner
    corner_vertex: np.ndarray  # (C,) vertex of each corner
    next_corner_vertex: np.ndarray  # (C,) vertex of the next corner of the same polygon
    face_count: int
    n_vertices: int

    @classmethod
    def of(cls, mesh: Mesh) -> VertexNormals:
        return cls(*polygon_corners(mesh), mesh.n_faces, mesh.n_vertices)

    @cached_property
    def _polygons(self) -> dict:
        """Corner vertices of the triangles (T, 3) and quads (Q, 4), with their face indices; the other
        polygons' corners, each with its polygon's first vertex and its polygon's place among them."""
        counts = np.bincount(self.corner_face, minlength=self.face_count)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        groups = {}
        for size in (3, 4):
            faces = np.flatnonzero(counts == size)
            groups[size] = (faces, self.corner_vertex[starts[faces][:, None] + np.arange(size)])
        other = np.flatnonzero((counts != 3) & (counts != 4))
        corners = np.flatnonzero(np.isin(self.corner_face, other))
        place = np.searchsorted(other, self.corner_face[corners])
        first = self.corner_vertex[starts[self.corner_face[corners]]]
        return {"groups": groups, "other": other, "corners": corners, "first": first, "place": place}

    def checked(self, vertices: np.ndarray) -> np.ndarray:
        vertices = np.asarray(vertices, dtype=np.float64)
        if len(vertices) != self.n_vertices:
            raise ValueError(f"need one position per vertex ({self.n_vertices}), got {len(vertices)}")
        return vertices

    def area_vectors(self, vertices: np.ndarray) -> np.ndarray:
        """(F, 3): twice each polygon's area vector."""

        def at(indices):  # np.take: faster than vertices[indices] for rows
            return np.take(vertices, indices, axis=0)

        # For a triangle and a quad it is one cross product (of two edges, of the diagonals): exactly
        # Newell's sum of corner products, in a quarter of the work, and relative to the polygon, so no
        # large products of coordinates cancel. Other polygons: Newell's sum about their first vertex,
        # for the same reason, added in corner order.
        polygons = self._polygons
        area = np.empty((self.face_count, 3))
        faces, corner = polygons["groups"][3]
        first = at(corner[:, 0])
        area[faces] = _cross(at(corner[:, 1]) - first, at(corner[:, 2]) - first)
        faces, corner = polygons["groups"][4]
        area[faces] = _cross(at(corner[:, 2]) - at(corner[:, 0]), at(corner[:, 3]) - at(corner[:, 1]))
        if len(polygons["other"]):
            corners, first = polygons["corners"], at(polygons["first"])
            products = _cross(
                at(self.corner_vertex[corners]) - first, at(self.next_corner_vertex[corners]) - first
            )
            area[polygons["other"]] = _sums(polygons["place"], products, len(polygons["other"]))
        return area

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) unit normals; a vertex of no polygon, or of polygons that cancel, gets zero."""
        area = self.area_vectors(self.checked(vertices))
        return _unit_rows(_sums(self.corner_vertex, np.take(area, self.corner_face, axis=0), self.n_vertices))


def _sums(into: np.ndarray, rows: np.ndarray, count: int) -> np.ndarray:
    """(count, 3): rows (N, 3) added into ``into`` (N,), in row order from zero."""
    return np.stack([np.bincount(into, weights=rows[:, k], minlength=count) for k in range(3)], axis=1)


def _unit_rows(rows: np.ndarray) -> np.ndarray:
    length = _row_norms(rows)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, rows / length, 0.0)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays, written out: np.cross's products and differences, faster."""
    out = np.empty_like(a)
    np.multiply(a[:, 1], b[:, 2], out=out[:, 0])
    out[:, 0] -= a[:, 2] * b[:, 1]
    np.multiply(a[:, 2], b[:, 0], out=out[:, 1])
    out[:, 1] -= a[:, 0] * b[:, 2]
    np.multiply(a[:, 0], b[:, 1], out=out[:, 2])
    out[:, 2] -= a[:, 1] * b[:, 0]
    return out


def project_off(coefficients: np.ndarray, eliminated: np.ndarray) -> np.ndarray:
    """Rows of (N, 3) ``coefficients`` projected orthogonally to the matching rows of ``eliminated``.

    How an unknown that appears in only one group of three rows, through the
    coefficient column ``eliminated``, is eliminated exactly: minimising over
    it leaves those rows' residual projected off that column (VTC's tips, the
    fourth vertices of deformation transfer). A zero column (normals that
    cancel, as on some non-manifold fans) constrains nothing: nothing to
    project out there.
    """
    squared = np.einsum("ec,ec->e", eliminated, eliminated)
    dots = np.einsum("ec,ec->e", coefficients, eliminated)
    along = np.divide(dots, squared, out=np.zeros(len(squared)), where=squared > 0)
    return coefficients - along[:, None] * eliminated


def _row_norms(rows: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of an (N, 3) array: np.linalg.norm(rows, axis=1), same sums, faster."""
    squared = rows * rows
    return np.sqrt(squared[:, 0] + squared[:, 1] + squared[:, 2])


def tent_inverse(tents: Tents, vertices: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows of W = w^T (w w^T)^-1 for every vertex: per ring edge (E, 3) and per tip (V, 3).

    Raises DegenerateMeshError where a vertex's tent spans less than 3D.
    """
    check_finite(vertices, what)
    ring, tip = tents.tent_vectors(vertices)
    gram = tents.sum_outer(ring, ring, tip, tip)
    active = np.flatnonzero(tents.active)
    g = gram[active]
    # The inverse by the adjugate, and the degeneracy test through a cheap bound:
    # lambda_min / lambda_max >= det / trace^3 for a positive semidefinite 3 x 3
    # matrix, so only the few tents that fail the bound need their eigenvalues.
    adjugate = np.stack([
        g[:, 1, 1] * g[:, 2, 2] - g[:, 1, 2] * g[:, 2, 1],
        g[:, 0, 2] * g[:, 2, 1] - g[:, 0, 1] * g[:, 2, 2],
        g[:, 0, 1] * g[:, 1, 2] - g[:, 0, 2] * g[:, 1, 1],
        g[:, 1, 2] * g[:, 2, 0] - g[:, 1, 0] * g[:, 2, 2],
        g[:, 0, 0] * g[:, 2, 2] - g[:, 0, 2] * g[:, 2, 0],
        g[:, 0, 2] * g[:, 1, 0] - g[:, 0, 0] * g[:, 1, 2],
        g[:, 1, 0] * g[:, 2, 1] - g[:, 1, 1] * g[:, 2, 0],
        g[:, 0, 1] * g[:, 2, 0] - g[:, 0, 0] * g[:, 2, 1],
        g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] * g[:, 1, 0],
    ], 1).reshape(-1, 3, 3)  # fmt: skip
    det = np.einsum("vj,vj->v", g[:, 0], adjugate[:, :, 0])
    trace = g[:, 0, 0] + g[:, 1, 1] + g[:, 2, 2]
    unsure = np.flatnonzero(~(det > DEGENERACY_RATIO * trace**3))
    eig = np.linalg.eigvalsh(g[unsure])
    bad = active[unsure[~(eig[:, 0] > DEGENERACY_RATIO * eig[:, 2])]]
    if len(bad):
        raise DegenerateMeshError(
            f"{what}: {_describe(bad)} have a one-ring and normal that span less than 3D "
            "(only zero-area faces around them, collinear neighbours, or coincident vertices); "
            "remove or repair those faces"
        )
    inverse = np.zeros_like(gram)
    inverse[active] = adjugate / det[:, None, None]
    # (w w^T)^-1 is symmetric, so row k of W is (inverse @ w_k)^T.
    return (
        np.einsum("eij,ej->ei", inverse[tents.tail], ring),
        np.einsum("vij,vj->vi", inverse, tip),
    )


def check_finite(vertices: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
    if len(bad):
        raise DegenerateMeshError(f"{what}: {_describe(bad)} have NaN or infinite coordinates")


class SourceNeutral:
    """The source neutral's tents, inverted once; :meth:`transforms` gives Eq. 2 per frame."""

    def __init__(self, tents: Tents, vertices: np.ndarray):
        import scipy.sparse as sp

        self.tents = tents
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self._ring_rows, self._tip_rows = tent_inverse(tents, self.vertices, "source neutral")
        # Q's ring part as one sparse product: row (v, c) holds W[k, c] of v's ring edges,
        # so (operator @ ring edge vectors)[(v, c), r] = sum_k w'_k[r] W[k, c] = Q[v][r, c],
        # the products and sums of sum_outer, in its order.
        n_v, n_e = len(tents.valence), len(tents.tail)
        entry_row = (3 * tents.tail[:, None] + np.arange(3)).ravel()
        order = np.lexsort((np.repeat(np.arange(n_e), 3), entry_row))
        indptr = np.concatenate([[0], np.cumsum(np.bincount(entry_row, minlength=3 * n_v))])
        columns = np.repeat(np.arange(n_e), 3)[order]
        self._ring_operator = sp.csr_matrix(
            (self._ring_rows.ravel()[order], columns, indptr), shape=(3 * n_v, n_e)
        )

    def transforms(self, deformed: np.ndarray) -> np.ndarray:
        """Q_s = w' w^T (w w^T)^-1 for every vertex (Eq. 2), (V, 3, 3); isolated vertices get I."""
        check_finite(deformed, "source frame")
        ring, tip = self.tents.tent_vectors(deformed)
        # by_column[v, c, r] = Q[v][r, c], the layout VTCSolver.solve reads
        by_column = (self._ring_operator @ ring).reshape(-1, 3, 3)
        by_column += self._tip_rows[:, :, None] * tip[:, None, :]
        transforms = by_column.transpose(0, 2, 1)
        transforms[~self.tents.active] = np.eye(3)
        return transforms

    def part_displacement(self, deformed: np.ndarray) -> np.ndarray:
        """The source's mean displacement over each connected part, (P, 3)."""
        return self.tents.part_means(deformed - self.vertices)

    def frames(self, deformed: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Several frames' transforms (F, V, 3, 3) and part displacements (F, P, 3), for one
        batched :meth:`VTCSolver.solve`."""
        return (
            np.stack([self.transforms(frame) for frame in deformed]),
            np.stack([self.part_displacement(frame) for frame in deformed]),
        )


class VTCSolver:
    """The target side of Eq. 5-7, built and factored once from the target neutral.

    Unknowns are the deformed positions of the V target vertices followed by
    their V tips. Row (v, c) of M says: column c of Q_t at vertex v, that is
    sum_k W_v[k, c] (x_{head_k} - x_v) + W_v[tip, c] (x_{tip_v} - x_v), equals
    column c of Q_s. The same M serves x, y and z, so a frame is one solve with
    three right-hand sides.

    The tips are eliminated exactly. Tip v appears only in vertex v's three
    rows, through one column t_v = W_v[tip, :]; minimising over it leaves
    those rows' residual projected orthogonally to t_v. So the system is
    R x = P b on the vertices alone, with R = P M_v (each tent's ring
    coefficients projected, P = I - t t^T / |t|^2 per tent), and its normal
    equations R^T R x = R^T b are factored. R's null directions are the
    translations of each connected part: one vertex per part is pinned by a
    diagonal term, and solve() then puts each part's centroid exactly where it
    belongs. Perfectly
    regular lattices (a symmetric sphere, a flat patch of identical quads) have
    further "checkerboard" null modes that the free tips absorb; such a target
    is refused with a clear error, since any choice there would be arbitrary
    (a Tikhonov term toward the neutral was tried: it costs ICT FaceKit's exact
    self-mapping 1e-10 per 1e-14 of weight and still misses the symmetric
    sphere's expression by 20 %).
    """

    def __init__(
        self,
        target_neutral: Mesh,
        tents: Tents | None = None,
        fixed: np.ndarray | None = None,
        solves: int | None = None,
        unknowns: np.ndarray | None = None,
        repeated: RepeatedFactor | None = None,
    ):
        """Assemble and factor; ``fixed`` (V,) marks vertices whose positions solve() is given.

        Fixed vertices are the boundary condition of the 2D appearance transfer
        (the picture outside the face stays as it is); a part that holds one
        has no free translation. ``solves``: how many frames the factor will
        serve, where known (it picks the sparse solver, see :func:`factorize_spd`).

        ``unknowns`` (V,) bool, a superset of the free vertices, and
        ``repeated``: solvers of several systems (the frames of a 2D video,
        each warping the target anew) that share one sparsity pattern and one
        :class:`RepeatedFactor`, which then analyses that pattern once. The
        factored system keeps every one of ``unknowns``; those that are fixed
        become rows of their own (an explicit zero wherever they coupled), so
        the free vertices' solution is the same as without them.
        """
        import scipy.sparse as sp

        self.tents = tents if tents is not None else Tents.of(target_neutral)
        self.neutral = np.asarray(target_neutral.vertices, dtype=np.float64)
        self.n_vertices = n_v = len(self.neutral)
        self.matrix = self._assemble(*tent_inverse(self.tents, self.neutral, "target neutral"))
        self.fixed = np.zeros(n_v, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
        self._free = np.flatnonzero(~self.fixed)
        by_column = self.matrix.tocsc()
        # R^T as a CSR matrix (the CSC form's transpose is one, without a copy): a
        # frame's R^T b is then a row-wise product, and R^T R a product of two CSRs
        if self.fixed.any():
            free_columns = by_column[:, self._free]
            self._fixed_columns = by_column[:, np.flatnonzero(self.fixed)].tocsr()
        else:
            free_columns = by_column
            self._fixed_columns = None
        self._free_columns_t = free_columns.T
        # the system's unknowns, by vertex: the free vertices, or all of ``unknowns``, whose fixed ones
        # are there only to keep the pattern
        if unknowns is not None and not np.asarray(unknowns, dtype=bool)[self._free].all():
            raise ValueError("unknowns must include every vertex that is not fixed")
        kept = self._free if unknowns is None else np.flatnonzero(unknowns)
        kept_columns = free_columns if unknowns is None else by_column[:, kept]
        normal = kept_columns.T @ kept_columns.tocsr()
        self._neutral_part_means = self.tents.part_means(self.neutral)
        # Pin one vertex per part that nothing else holds in place, and give
        # the unused rows of isolated vertices a unit diagonal: the system is
        # then definite.
        n = len(kept)
        part = self.tents.part
        active = self.tents.active
        held = np.zeros(self.tents.n_parts, dtype=bool)
        held[part[self.fixed & active]] = True
        self._floating = active & ~held[np.maximum(part, 0)]
        self._loose = np.flatnonzero(~active & ~self.fixed)  # isolated vertices: no tent
        anchors = np.flatnonzero(self._floating)[np.unique(part[self._floating], return_index=True)[1]]
        position = np.full(n_v, -1)
        position[kept] = np.arange(n)
        self._free_position = None if unknowns is None else position[self._free]
        self._n_unknowns = n
        scale = normal.diagonal().mean() if n else 1.0
        diagonal = np.zeros(n)
        diagonal[position[anchors]] = scale
        diagonal[position[self._loose]] = scale
        placeholders = self.fixed[kept]  # fixed vertices kept as unknowns: rows of their own
        diagonal[placeholders] = scale  # (their diagonal entry, even where nothing else is)
        system = normal + sp.diags(diagonal)
        if placeholders.any():
            # every entry that couples them becomes an explicit zero: the pattern stays. (An entry
            # of R^T R that cancels to zero is dropped by scipy, and that system's pattern is then
            # analysed anew: never on the 25 frames of a 720p video checked.)
            rows = np.repeat(np.arange(n), np.diff(system.indptr))
            system.data[placeholders[rows] | placeholders[system.indices]] = 0.0
            system.data[placeholders[rows] & (rows == system.indices)] = scale
        try:
            self._factor = factorize_spd(system, solves, repeated)
        except (ValueError, RuntimeError) as error:
            raise DegenerateMeshError(
                "target neutral: the VTC system is singular beyond translation "
                f"({error}); this happens on perfectly regular lattices, whose "
                "alternating modes the tips absorb. Real scans never are; a mesh "
                "built that way needs its symmetry broken (remesh, or jitter it by "
                "1e-4 of its size)"
            ) from None

    def _assemble(self, ring_rows: np.ndarray, tip_rows: np.ndarray) -> sp.csr_matrix:
        """R (3V, V): each tent's ring coefficients, projected orthogonally to its tip's."""
        import scipy.sparse as sp

        tents = self.tents
        projected = project_off(ring_rows, tip_rows[tents.tail])
        at_vertex = -(tents.ring_sum @ projected)  # the vertex's own coefficient: minus its ring's sum
        active = np.flatnonzero(tents.active)
        rows, cols, vals = [], [], []
        for c in range(3):
            # + W'[k, c] at the edge's head, - sum_k W'[k, c] at the vertex itself
            rows += [3 * tents.tail + c, 3 * active + c]
            cols += [tents.head, active]
            vals += [projected[:, c], at_vertex[active, c]]
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(3 * self.n_vertices, self.n_vertices),
        )

    def _solve_free(self, rhs: np.ndarray) -> np.ndarray:
        """The free vertices' solution for their right-hand sides (free, columns)."""
        if self._free_position is None:
            return self._factor(rhs)
        kept = np.zeros((self._n_unknowns, rhs.shape[1]))
        kept[self._free_position] = rhs
        return self._factor(kept)[self._free_position]

    def solve(
        self,
        transforms: np.ndarray,
        part_displacement: np.ndarray | None = None,
        fixed_positions: np.ndarray | None = None,
        coordinates: tuple[int, ...] = (0, 1, 2),
    ) -> np.ndarray:
        """Deformed target vertices (V, 3) for per-vertex transforms (V, 3, 3).

        The pinned translation: each floating connected part's centroid ends at
        the target neutral's centroid of that part plus ``part_displacement``
        (P, 3; default none). Fixed vertices go to ``fixed_positions`` (F, 3).
        Isolated vertices (no tent) keep their place, moved by the mean displacement.
        The energy is a sum over x, y and z, each with the same matrix:
        ``coordinates`` picks those to solve for (the 2D analogy solves only
        the height, its luminance), and the result has just those columns.

        Several frames at once: transforms (N, V, 3, 3), part displacements
        (N, P, 3) and fixed positions (N, F, 3) give (N, V, 3). They are one
        back-substitution with 3N right-hand sides, which both sparse solvers
        do faster per frame than N solves (:func:`frames_per_solve`).
        """
        tents = self.tents
        axes = list(coordinates)
        batch = transforms.ndim == 4
        if not batch:
            transforms = transforms[None]
            part_displacement = None if part_displacement is None else part_displacement[None]
            fixed_positions = None if fixed_positions is None else fixed_positions[None]
        n_frames, k = len(transforms), len(axes)
        if part_displacement is None:
            part_displacement = np.zeros((n_frames, tents.n_parts, 3))

        def by_vertex(values: np.ndarray) -> np.ndarray:
            """(N, V, 3) per-frame values as (V, N k): columns (frame, coordinate), frame-major."""
            return values[:, :, axes].transpose(1, 0, 2).reshape(-1, n_frames * k)

        # b[(v, c), (f, r)] = Q_f[v][r, c]: rows of M are columns of Q. (SourceNeutral's
        # transforms are a transposed view, so for one frame this reshape copies nothing.)
        if axes != [0, 1, 2]:
            transforms = transforms[:, :, axes, :]
        targets = transforms.transpose(1, 3, 0, 2).reshape(3 * self.n_vertices, n_frames * k)
        if self._fixed_columns is None:
            solution = self._solve_free(self._free_columns_t @ targets)
        else:
            if fixed_positions is None:
                raise ValueError("this solver has fixed vertices: pass their fixed_positions")
            fixed_positions = by_vertex(fixed_positions)
            targets = targets - self._fixed_columns @ fixed_positions
            solution = np.empty((self.n_vertices, n_frames * k))
            solution[self.fixed] = fixed_positions
            solution[self._free] = self._solve_free(self._free_columns_t @ targets)
        floating = self._floating
        if floating.any():
            goal = np.tile(self._neutral_part_means[:, axes], (1, n_frames)) + by_vertex(part_displacement)
            shift = (goal - tents.part_means(solution))[np.maximum(tents.part, 0)]
            np.add(solution, shift, out=solution, where=floating[:, None])
        loose = self._loose
        solution[loose] = np.tile(self.neutral[loose][:, axes], (1, n_frames)) + (
            part_displacement[:, :, axes].mean(axis=1).ravel()
        )
        solution = solution.reshape(self.n_vertices, n_frames, k).transpose(1, 0, 2)
        return solution if batch else solution[0]


# How many frames one back-substitution carries where a job has them (3 right-hand
# sides each). Per frame on ICT's face region and head, feral's block solve of 24
# right-hand sides costs 2.6-2.8x less than its column-by-column solves, and
# cholespy's 1.5-1.7x less than a frame at a time; neither gains much beyond
# (batches of 4-32 frames measured). A batch holds about 250 bytes per vertex
# and frame: on large meshes, where cholespy's solve gains only 1.2x (100k
# vertices), a batch of 8 frames added 200 MB to the peak, so batches hold at
# most BATCH_VERTEX_FRAMES vertices x frames (7 frames on ICT's 26.7k-vertex
# head, one at 100k).
FRAMES_PER_SOLVE = 8
BATCH_VERTEX_FRAMES = 200_000


def frames_per_solve(n_vertices: int) -> int:
    """How many frames of a mesh of ``n_vertices`` to solve together (1 to FRAMES_PER_SOLVE)."""
    return max(1, min(FRAMES_PER_SOLVE, BATCH_VERTEX_FRAMES // max(n_vertices, 1)))


# Up to this many solves (frames) per factor, feral's faster factorization
# outweighs its slower solves. ``python benchmarks/bench_vtc.py`` prints where
# they break even, with the frames solved in batches: after 35-88 and 31-62
# frames on ICT's face region and head (70-1735 on the face's triangulated twin;
# two runs), where one frame at a time gave 9-21. The threshold is the workflow's default job,
# ``frames_per_job: 25``: jobs factor with feral, and a whole capture solved in
# one process takes cholespy's faster solves.
FEW_SOLVES = 25


class RepeatedFactor:
    """Factors a sequence of sparse symmetric positive definite matrices, analysing each new sparsity
    pattern once (feral's multifrontal LDL^T keeps its symbolic analysis while the pattern stays).

    On the 62.5k unknowns of a 720p face, the analysis (the fill-reducing ordering, the elimination
    tree) is 0.13-0.25 s of a 0.39-0.51 s factorization; with it kept, a factor took 0.24-0.30 s."""

    def __init__(self):
        import feral

        self.solver = feral.Solver()
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None  # the last matrix's (indptr, indices)
        self._lower: np.ndarray | None = None  # its lower triangle's entries, in feral's (CSC) order
        self._matrix = None  # feral's CscMatrix of that pattern

    def matrix(self, matrix: sp.csr_matrix):
        """feral's matrix of ``matrix`` (a symmetric CSR with sorted indices), as
        ``feral.from_scipy(matrix, symmetric="full")`` makes it: where the pattern is the last one's, its
        values are set into the last CscMatrix, in the order found once, instead of sorting the
        triplets anew (0.015-0.025 s of a 720p frame's 62.5k unknowns). The same matrix, bit for bit."""
        import feral

        pattern = (matrix.indptr, matrix.indices)
        if self._pattern is not None and all(map(np.array_equal, pattern, self._pattern)):
            self._matrix.set_values(matrix.data[self._lower])
            return self._matrix
        built = feral.from_scipy(matrix, symmetric="full")
        rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
        lower = np.flatnonzero(rows >= matrix.indices)
        lower = lower[np.lexsort((rows[lower], matrix.indices[lower]))]  # by column, then row
        columns = np.bincount(matrix.indices[lower], minlength=matrix.shape[0])
        if (
            np.array_equal(built.indptr(), np.concatenate([[0], np.cumsum(columns)]))
            and np.array_equal(built.row_idx(), rows[lower])
            and np.array_equal(built.values(), matrix.data[lower])
        ):
            self._pattern = (matrix.indptr.copy(), matrix.indices.copy())
            self._lower, self._matrix = lower, built
        else:  # duplicate entries, which feral sums: no order to keep
            self._pattern = None
        return built


def factorize_spd(matrix: sp.spmatrix, solves: int | None = None, repeated: RepeatedFactor | None = None):
    """A solve function for a sparse symmetric positive definite matrix.

    ``solves`` is how many times the factor will be solved with, where known
    (None: many); a frame's x, y and z are one solve. Two sparse direct
    solvers, each where it is the faster one:

    - a factor that serves many frames (a 3D target factored once for a whole
      capture): cholespy's Cholesky (CHOLMOD, simplicial). On ICT's 26.7k-vertex
      head it factors in 0.38-0.44 s and solves a frame in 5.6 ms in batches
      (``frames_per_solve``).
    - up to FEW_SOLVES (a workflow job, a single pose; the 2D analogy, whose
      every frame warps the target anew and is solved once): feral's
      multifrontal LDL^T, which factors the same systems 1.3-4.3x faster
      (0.24-0.25 s on the head) but solves 1.0-1.8x slower in batches.

    ``repeated``: factor with its solver (feral's), which reuses its analysis
    of the last matrix's sparsity pattern where this one has the same; the
    returned solve then holds until the next factorization with it.

    A matrix that is not positive definite raises ValueError.
    """
    n = matrix.shape[0]
    if repeated is not None or (solves is not None and solves <= FEW_SOLVES):
        import feral

        solver = repeated.solver if repeated is not None else feral.Solver()
        factored = (
            repeated.matrix(matrix) if repeated is not None else feral.from_scipy(matrix, symmetric="full")
        )
        status, inertia = solver.factor(factored)
        if status != feral.FactorStatus.SUCCESS or inertia.n_pos != n:
            raise ValueError(f"the matrix is not positive definite ({inertia})")

        def solve_few(rhs: np.ndarray) -> np.ndarray:
            # Up to three right-hand sides column by column: feral solves three 1-D
            # ones in about 10 ms on the 18k-vertex face, one (n, 3) block in about
            # 15 ms. From four on, its block solve is the faster.
            rhs = np.asarray(rhs, dtype=np.float64)
            if rhs.ndim == 1 or rhs.shape[1] >= 4:
                return solver.solve(np.ascontiguousarray(rhs))
            return np.column_stack([solver.solve(np.ascontiguousarray(column)) for column in rhs.T])

        return solve_few
    from cholespy import CholeskySolverD, MatrixType

    coo = matrix.tocoo()
    solver = CholeskySolverD(
        n, coo.row.astype(np.int32), coo.col.astype(np.int32), coo.data.astype(np.float64), MatrixType.COO
    )

    def solve(rhs: np.ndarray) -> np.ndarray:
        rhs = np.ascontiguousarray(rhs, dtype=np.float64)
        out = np.zeros_like(rhs)
        solver.solve(rhs, out)
        return out

    return solve


def vtc_transfer(
    source_neutral: np.ndarray,
    source_deformed: np.ndarray,
    target: Mesh,
    solver: VTCSolver | None = None,
) -> np.ndarray:
    """Deform ``target`` like ``source_neutral`` -> ``source_deformed`` (one topology, aligned).

    Returns the new target vertices. Each connected part's centroid is the
    target's moved by the source's mean displacement over that part (the
    pinned translation).
    """
    solver = solver or VTCSolver(target)
    source = SourceNeutral(solver.tents, source_neutral)
    return solver.solve(source.transforms(source_deformed), source.part_displacement(source_deformed))
